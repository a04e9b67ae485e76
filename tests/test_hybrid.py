"""AHPSO-PPO: the swarm switch, theta <- gbest, the critic update, verified acceptance, the
swarm method, and honest env-step accounting."""

import csv
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from ahpso_jax import config, envs, tracing, training
from ahpso_jax.algos import hybrid, networks, ppo
from ahpso_jax.algos.evaluation import Episodes, make_evaluate

TINY = ["env=cartpole", "total_timesteps=5120", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2",
        "swarm.interval=5", "swarm.num_particles=5", "swarm.iterations=3", "max_episode_steps=60"]


def run(overrides):
    cfg = config.load(TINY + overrides)
    trainer = training.make_train(cfg)
    return trainer, jax.tree.map(np.asarray, jax.jit(trainer.train)(training.seed_keys(cfg)))


# PPO's run that the swarm-off and swarm-on tests both compare against: two seeds, an episode limit
# with room for the first phase to improve; trained once on the worker that runs both
PPO_RUN = ("algo=ppo", "seed=1", "num_seeds=2", "max_episode_steps=200")


@functools.cache
def ppo_run():
    return run(list(PPO_RUN))[1]


@functools.cache
def hybrid_run():
    """The shipped hybrid on PPO_RUN's seeds and episodes: (trainer, (state, metrics, final))."""
    return run(["algo=ahpso_ppo", *PPO_RUN[1:]])


def make_phase(overrides):
    """(cfg, env, init, phase) for the TINY config with `overrides`, on the task with no declared
    maximum return: its phases run whole (at TINY's time limit the exact stop at the maximum,
    tested on its own, would end most of them at the start evaluation)."""
    import dataclasses

    cfg = config.load(TINY + ["algo=ahpso_ppo"] + overrides)
    env = dataclasses.replace(training.make_env(cfg), max_step_reward=None)
    init, _, phase = hybrid.make_hybrid(env, cfg, 10)
    return cfg, env, init, phase


def phase_keys(key):
    """(the search's start-evaluation key, the verification key, the critic episodes' key) of a
    phase called with `key` (hybrid.phase: split in 3; search: (k_first, k_rest), k_first ->
    (k_init, k_start))."""
    k_search, k_verify, k_critic = jax.random.split(key, 3)
    k_first = jax.random.split(k_search)[0]
    return jax.random.split(k_first)[1], k_verify, k_critic


def gbest_weights(result, params):
    """The phase's gbest in parameter units: its search positions are in units of each layer's scale
    (`swarm.scale=layer`, the default), those of the actor the phase started from; powers of two, so
    exact. The tests here run the TINY cartpole actor, whose weights are all swarmed."""
    return result.swarm.gbest * hybrid.layer_units(hybrid.split_fixed(params["actor"])[0])


LR = 1e-3  # the critic's learning rate handed to `phase` in these tests
# for the tests whose checks read no critic: its episodes and steps are ~40% of a tiny cycle's
# compile (the critic's own tests keep them)
NO_CRITIC_STEPS = "swarm.critic_update=false"


@pytest.mark.xdist_group("ppo_run")
@pytest.mark.slow
def test_swarm_off_is_bit_identical_to_ppo():
    ppo_state, ppo_metrics, ppo_final = ppo_run()
    _, (h_state, h_metrics, h_final) = run(["algo=ahpso_ppo", "swarm.iterations=0", *PPO_RUN[1:]])
    for k, v in ppo_metrics.items():
        np.testing.assert_array_equal(v, h_metrics[k], err_msg=k)
    chex.assert_trees_all_equal(ppo_state.params, h_state.ppo.params)  # structure and every bit
    np.testing.assert_array_equal(ppo_final, h_final)
    assert (h_metrics["env_steps_swarm_phase"] == 0).all()


@pytest.mark.xdist_group("ppo_run")
@pytest.mark.slow
def test_swarm_on_changes_the_run_and_is_traced_once_with_seeds_vmapped():
    _, ppo_metrics, _ = ppo_run()
    trainer, (state, metrics, final) = hybrid_run()
    assert len(trainer.traces) == 1
    assert metrics["return_mean"].shape == (10, 2) and final.shape == (2, 2)
    gain = metrics["swarm_gain"]
    np.testing.assert_array_equal(ppo_metrics["policy_loss"][:5], metrics["policy_loss"][:5])  # before any phase
    improved = gain[4] > 0
    assert improved.any()
    for s in np.flatnonzero(improved):  # a phase that moved the actor changes the PPO iterations after it
        assert not np.array_equal(ppo_metrics["policy_loss"][5:, s], metrics["policy_loss"][5:, s])
    assert np.isnan(gain[:4]).all() and np.isfinite(gain[4]).all() and np.isfinite(gain[9]).all()


@pytest.mark.xdist_group("ppo_run")
@pytest.mark.slow
def test_max_phases_runs_the_first_cycles_phases_only():
    """`swarm.max_phases=1`: the first cycle is the shipped hybrid's, bit for bit; the second plays
    no phase (its phase metrics NaN, no swarm step), on both vmapped seeds."""
    _, (_, full, _) = hybrid_run()
    _, (_, metrics, _) = run(["algo=ahpso_ppo", *PPO_RUN[1:], "swarm.max_phases=1"])
    for k, v in full.items():
        np.testing.assert_array_equal(v[:5], metrics[k][:5], err_msg=k)
    assert np.isfinite(metrics["swarm_gain"][4]).all() and np.isnan(metrics["swarm_gain"][9]).all()
    assert (metrics["env_steps_swarm_phase"][5:] == 0).all() and (full["env_steps_swarm_phase"][9] > 0).all()


def test_a_fresh_start_is_the_initialisers_draws_with_the_output_gain():
    """`swarm.start=fresh`: particle 0 is the PPO actor; particle i is the network initialiser's
    draw from key i of the split, its output layer times the gain, its hidden layers untouched."""
    cfg = config.load(["env=gymnax/MountainCarContinuous-v0", "ppo.normalize_obs=true", "network.actor_hidden=[8,8]"])
    env = training.make_env(cfg)
    actor = networks.make_actor(env, cfg.network, True)
    x0 = jnp.arange(2 * 8 + 8 + 8 * 8 + 8 + 8 + 1, dtype=jnp.float32)
    key = jax.random.PRNGKey(7)
    start = hybrid.fresh_start(actor, env.obs_size, x0, key, 6, 3.0)
    assert start.shape == (6, x0.shape[0])
    np.testing.assert_array_equal(start[0], x0)
    for i, k in enumerate(jax.random.split(key, 5)):
        drawn, fixed = hybrid.split_fixed(actor.init(k, jnp.zeros(env.obs_size)))
        assert set(fixed) == {"log_std", "obs_mean", "obs_var", "obs_count"}  # every particle's is the actor's
        drawn["params"]["Dense_2"] = jax.tree.map(lambda w: 3.0 * w, drawn["params"]["Dense_2"])
        np.testing.assert_array_equal(start[i + 1], ravel_pytree(drawn)[0])
    assert not np.array_equal(start[1], start[2])


@pytest.mark.slow
def test_a_layer_scaled_swarm_moves_each_layer_within_its_own_scale():
    """`swarm.scale=layer`: a layer's unit is its kernel's root-mean-square as a power of two (its
    bias shares it); the swarm starts and moves in those units, so no weight moves more than the
    phase's moves allow (T velocities and T mutation jumps, each clamped to v_max) times its layer's
    unit, where the absolute swarm moves the output layer's weights by many of theirs. Particle 0 is
    the PPO actor bit for bit (the same start return), and `swarm_move` is the adopted actor's
    root-mean-square distance from it in layer units, in both."""
    key = jax.random.PRNGKey(3)
    moved, start_return = {}, {}
    for scale in ("absolute", "layer"):
        cfg, env, init, phase = make_phase([f"swarm.scale={scale}", "swarm.critic_update=false"])
        state = init(jax.random.PRNGKey(0))
        swarmed, _ = hybrid.split_fixed(state.ppo.params["actor"])
        x0 = ravel_pytree(swarmed)[0]
        units = hybrid.layer_units(swarmed)
        for name, layer in swarmed["params"].items():
            rms = np.sqrt(np.mean(np.asarray(layer["kernel"], np.float64) ** 2))
            unit = ravel_pytree({"params": {n: jax.tree.map(jnp.ones_like, m) if n == name else
                                            jax.tree.map(jnp.zeros_like, m) for n, m in swarmed["params"].items()}})[0]
            assert set(np.asarray(units)[np.asarray(unit) == 1]) == {2.0 ** np.round(np.log2(rms))}, name
        result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, key, LR)
        to_units = units if scale == "layer" else 1.0  # the swarm's positions are weights / to_units
        k_init = jax.random.split(jax.random.split(jax.random.split(key, 3)[0])[0])[0]
        start = x0 / to_units + cfg.swarm.init_scale * jax.random.normal(k_init, (cfg.swarm.num_particles, x0.size))
        start = start.at[0].set(x0 / to_units)
        np.testing.assert_array_equal(start[0] * to_units, x0)
        moved[scale] = np.abs(np.asarray(result.swarm.positions - start) * to_units / units)  # in layer units
        start_return[scale] = float(result.metrics["swarm_start_return"])
        gbest_move = (result.swarm.gbest * to_units - x0) / units
        np.testing.assert_allclose(float(result.metrics["swarm_move"]), np.sqrt(np.mean(gbest_move ** 2)), rtol=1e-5)
    bound = 2 * cfg.swarm.iterations * cfg.swarm.v_max
    assert moved["layer"].max() <= bound * (1 + 1e-5)
    assert moved["absolute"].max() > 10 * bound
    assert start_return["layer"] == start_return["absolute"]


def fixed_length_returns(env, actor, params, key, num_episodes, deterministic):
    """The evaluation as it was before early stopping: one masked scan of max_episode_steps.
    Returns each episode's return, length, whether it ended by termination, and the observation
    its last step reached (before the reset)."""
    k_reset, k_run = jax.random.split(key)
    start = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
    size = env.num_actions if env.discrete else env.action_size
    noise = None if deterministic else networks.action_noise(k_run, (env.max_episode_steps, num_episodes), size,
                                                             env.discrete)

    def step(carry, noise):
        state, alive, total, length, terminated, final_obs = carry
        out = actor.apply(params, state.obs)
        action = networks.mode(out, env.discrete) if noise is None else networks.sample_with_noise(
            noise, out, env.discrete)
        state, so = jax.vmap(env.step_with_reset)(state, action, start)
        ends = alive & so.done
        terminated = jnp.where(ends, so.terminated, terminated)
        final_obs = jnp.where(ends[:, None], so.final_obs, final_obs)
        return (state, alive & ~so.done, total + jnp.where(alive, so.reward, 0.0), length + alive, terminated,
                final_obs), None

    init = (start, jnp.ones(num_episodes, bool), jnp.zeros(num_episodes), jnp.zeros(num_episodes, jnp.int32),
            jnp.zeros(num_episodes, bool), jnp.zeros((num_episodes, env.obs_size)))
    (_, _, total, length, terminated, final_obs), _ = jax.lax.scan(step, init, noise, length=env.max_episode_steps)
    return total, length, terminated, final_obs


@pytest.mark.parametrize("env_name, deterministic, limit, chunks", [
    ("cartpole", True, 10, (3, 7, 60)), ("cartpole", False, 20, (3, 7, 60)), ("inverted_pendulum", False, 7, (3,))])
@pytest.mark.slow
def test_early_stopping_evaluation_equals_the_fixed_length_one(env_name, deterministic, limit, chunks):
    """Stopping once every episode has ended changes no return, for any chunk size (7 does not
    divide the limits); `lengths` count each episode up to its end; `simulated_steps` whole chunks;
    the recorded episodes say how each ended (termination or the time limit) and where, as the
    fixed-length scan does, with episodes that end both ways (each limit cuts some of this fresh
    actor's episodes and not others)."""
    env = training.make_env(config.load([f"env={env_name}", f"max_episode_steps={limit}"]))
    actor = networks.make_actor(env, config.load([f"env={env_name}"]).network)
    params = actor.init(jax.random.PRNGKey(3), jnp.zeros(env.obs_size))
    key = jax.random.PRNGKey(5)
    ref_returns, ref_lengths, ref_terminated, ref_final = jax.jit(
        lambda p, k: fixed_length_returns(env, actor, p, k, 6, deterministic))(params, key)
    assert ref_terminated.any() and not ref_terminated.all(), ref_lengths  # both ways of ending occur
    for chunk in chunks:
        ev = jax.jit(lambda p, k: make_evaluate(env, actor, deterministic, record=True, chunk_steps=chunk)(p, k, 6))(
            params, key)
        np.testing.assert_array_equal(ev.returns, ref_returns)
        np.testing.assert_array_equal(ev.lengths, ref_lengths)
        np.testing.assert_array_equal(ev.episodes.terminated, ref_terminated)
        np.testing.assert_array_equal(ev.episodes.final_obs, ref_final)
        c = min(chunk, limit)  # a chunk never exceeds the episode limit
        assert int(ev.simulated_steps) == -(-int(ref_lengths.max()) // c) * c * 6
        np.testing.assert_array_equal(ev.episodes.valid.sum(axis=0), ref_lengths)
        np.testing.assert_array_equal((ev.episodes.reward * ev.episodes.valid).sum(axis=0), ref_returns)
        assert (ev.episodes.done * ev.episodes.valid).sum() == 6  # each episode ends once, at its last valid step


@pytest.mark.slow
def test_after_a_phase_the_actor_is_gbest_and_no_worse_than_particle_0():
    cfg, env, init, phase = make_phase(["swarm.critic_update=false"])
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1), LR)
    np.testing.assert_array_equal(ravel_pytree(result.params["actor"])[0], gbest_weights(result, state.ppo.params))
    assert float(result.swarm.gbest_fitness) <= float(result.history["particle0_fitness"][0])
    metrics = result.metrics
    assert float(metrics["swarm_best_return"]) >= float(metrics["swarm_start_return"])
    assert float(metrics["swarm_accepted"]) == 1.0 and np.isnan(metrics["swarm_verified_gain"])
    # swarm_start_return is the PPO actor's return on the phase's first episodes, replayed here
    k_start, _, _ = phase_keys(jax.random.PRNGKey(1))
    actor = networks.make_actor(env, cfg.network)
    replayed = make_evaluate(env, actor)(state.ppo.params["actor"], k_start, cfg.swarm.episodes).returns.mean()
    np.testing.assert_allclose(float(metrics["swarm_start_return"]), float(replayed), rtol=1e-6)
    # Algorithm 1's order: the start and every one of the T moves were evaluated
    assert result.history["gbest_fitness"].shape == (cfg.swarm.iterations + 1,)
    assert int(result.swarm.iteration) == cfg.swarm.iterations + 1


@pytest.mark.parametrize("critic_update", [False, True])
@pytest.mark.xdist_group("tiny_cycle")
@pytest.mark.slow
def test_a_phase_changes_the_actor_and_with_the_update_the_critic_only(critic_update):
    """Optimiser state, env states and PPO's key after a cycle are those of the same cycle without the
    swarm; so is the critic, bit for bit, when `swarm.critic_update=false`. With the update, both
    cycles are test_skip_above's programs (compiled once: the cache)."""
    results = []
    for iterations in (3, 0):
        cfg = config.load(TINY + ["algo=ahpso_ppo", f"swarm.iterations={iterations}", "max_episode_steps=100",
                                  f"swarm.critic_update={str(critic_update).lower()}"])
        init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
        state, _, _ = jax.jit(cycle)(init(jax.random.PRNGKey(4)))
        results.append(state)
    on, off = results
    for name in ("opt_state", "env_state", "key"):
        chex.assert_trees_all_equal(getattr(on.ppo, name), getattr(off.ppo, name))
    critic_on, critic_off = (ravel_pytree(s.ppo.params["critic"])[0] for s in (on, off))
    assert np.array_equal(critic_on, critic_off) != critic_update
    assert not np.array_equal(ravel_pytree(on.ppo.params["actor"])[0], ravel_pytree(off.ppo.params["actor"])[0])


def hand_critic_update(critic, params, episodes, gamma, epochs, lr, max_norm):
    """The critic's phase update written out: numpy returns-to-go (V(final_obs) added at a truncation,
    nothing at a termination), the valid steps' mean squared error, and Adam (eps 1e-5, bias
    corrected) after global-norm clipping, `epochs` full-batch steps from a fresh Adam state."""
    obs, reward = np.asarray(episodes.obs), np.asarray(episodes.reward)
    length, terminated = np.asarray(episodes.length), np.asarray(episodes.terminated)
    steps, n = reward.shape
    v_final = np.asarray(critic.apply(params, episodes.final_obs))
    targets, mask = np.zeros((steps, n), np.float32), np.zeros((steps, n), np.float32)
    for e in range(n):
        g = 0.0 if terminated[e] else v_final[e]
        for t in reversed(range(length[e])):
            g = reward[t, e] + gamma * g
            targets[t, e], mask[t, e] = g, 1.0

    def loss(p):
        return (mask * (critic.apply(p, obs) - targets) ** 2).sum() / mask.sum()

    flat, unravel = ravel_pytree(params)
    flat = np.asarray(flat, np.float64)
    m, v = np.zeros_like(flat), np.zeros_like(flat)
    losses = []
    for k in range(1, epochs + 1):
        value, grad = jax.value_and_grad(loss)(unravel(jnp.asarray(flat, jnp.float32)))
        losses.append(float(value))
        grad = np.asarray(ravel_pytree(grad)[0], np.float64)
        grad = grad * min(1.0, max_norm / np.linalg.norm(grad))
        m, v = 0.9 * m + 0.1 * grad, 0.999 * v + 0.001 * grad ** 2
        flat = flat - lr * (m / (1 - 0.9 ** k)) / (np.sqrt(v / (1 - 0.999 ** k)) + 1e-5)
    return flat, losses[0]


@pytest.mark.parametrize("accept", ["always", "verified"])
@pytest.mark.slow
def test_the_critic_update_is_the_hand_computed_one_on_fresh_episodes_of_the_adopted_actor(accept):
    """The critic learns from `swarm.critic_episodes` fresh episodes of the actor the phase adopts,
    played with its sampling policy (replayed here from the phase's critic key), at the learning rate
    the phase is given; its Adam state is the phase's (`reset`: fresh each phase)."""
    cfg, env, init, phase = make_phase(["swarm.scale=absolute", "swarm.iterations=4", "swarm.episodes=2",
                                        "max_episode_steps=100", "swarm.critic_episodes=3", "swarm.critic_adam=reset",
                                        f"swarm.accept={accept}", "swarm.accept_episodes=2"])
    state = init(jax.random.PRNGKey(1))
    # logits 30x a fresh actor's: sampled actions then follow the weights, so the adopted actor's
    # episodes differ from the PPO actor's played with the same noise (checked below)
    actor_params = state.ppo.params["actor"]
    out = sorted(actor_params["params"])[-1]
    actor_params = {"params": {**actor_params["params"], out: jax.tree.map(lambda w: 30.0 * w,
                                                                         actor_params["params"][out])}}
    params = {**state.ppo.params, "actor": actor_params}
    # a phase whose gbest beats the PPO actor and (verified) is adopted: in parameter units (the
    # critic's data does not depend on the units; with layer units this key's phase keeps PPO's actor)
    key = jax.random.PRNGKey(0)
    result = jax.jit(phase)(params, state.critic_opt_state, key, LR)
    _, _, k_critic = phase_keys(key)
    actor = networks.make_actor(env, cfg.network).clone(dot_general=networks.pairwise_dot)
    play = make_evaluate(env, actor, deterministic=False, record=True)
    ev = play(result.params["actor"], k_critic, 3)
    assert (np.asarray(ev.episodes.length) < 100).any()  # some episodes terminate (and any left run to the limit)
    not_adopted = play(actor_params, k_critic, 3)  # the PPO actor, the same noise: other episodes
    assert not np.array_equal(ev.episodes.obs, not_adopted.episodes.obs), "the phase must adopt another actor"
    critic = networks.make_critic(cfg.network)
    expected, loss_before = hand_critic_update(critic, state.ppo.params["critic"], ev.episodes, cfg.ppo.gamma,
                                               cfg.ppo.update_epochs, LR, cfg.ppo.max_grad_norm)
    np.testing.assert_allclose(ravel_pytree(result.params["critic"])[0], expected, rtol=2e-4, atol=2e-6)
    np.testing.assert_allclose(float(result.metrics["swarm_value_loss"]), loss_before, rtol=1e-4)
    assert float(result.metrics["swarm_value_loss_after"]) < float(result.metrics["swarm_value_loss"])
    # the critic's episodes are real env steps: counted with the search's
    search_steps = int(result.history["env_steps"].sum())
    if accept == "always":
        assert int(result.metrics["env_steps_swarm_phase"]) == search_steps + int(ev.lengths.sum())


@pytest.mark.xdist_group("tiny_cycle")
@pytest.mark.slow
def test_the_critic_learns_at_ppos_learning_rate_of_the_moment():
    """In a run, the phase's critic steps take PPO's annealed learning rate at the end of the cycle
    (here: a critic learning rate of 0 at the last cycle leaves the critic as PPO left it). The
    plain cycle is test_skip_above's and test_reuse's program: compiled once (the cache)."""
    cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100"])
    init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)  # two cycles: the schedule ends at 0
    cycle = jax.jit(cycle)
    first, _, _ = cycle(init(jax.random.PRNGKey(4)))
    on, _, metrics = cycle(first)
    cfg_off = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.critic_update=false"])
    _, cycle_off, _ = hybrid.make_hybrid(training.make_env(cfg_off), cfg_off, 10)
    off, _, _ = jax.jit(cycle_off)(first)  # the last cycle from the same state, without the critic's steps
    assert np.isfinite(float(metrics["swarm_value_loss"]))
    # equal up to float noise (two programs compile PPO's part apart); a step at any learning rate the
    # run uses (1e-3 here) moves the weights by ~1e-4 or more
    np.testing.assert_allclose(ravel_pytree(on.ppo.params["critic"])[0], ravel_pytree(off.ppo.params["critic"])[0],
                               rtol=1e-5, atol=1e-8)
    assert not np.allclose(ravel_pytree(first.ppo.params["critic"])[0], ravel_pytree(on.ppo.params["critic"])[0])


def test_critic_targets_bootstrap_on_truncation_only():
    """Returns-to-go with V(final_obs) added at a truncation, nothing at a termination (PPO's GAE,
    lambda 1), with a V that depends on the observation, so that V(final_obs) and V of the row
    after the episode's last step differ."""
    cfg = config.load(TINY + ["network.critic_hidden=[]"])
    critic = networks.make_critic(cfg.network)
    params = critic.init(jax.random.PRNGKey(0), jnp.zeros(4))
    params = jax.tree.map(jnp.zeros_like, params)
    layer = sorted(params["params"])[-1]
    params["params"][layer]["kernel"] = jnp.array([[1.0], [0.0], [0.0], [0.0]])  # V(obs) = obs[0]
    optimizer, update = hybrid.make_critic_update(critic, cfg.ppo)
    # two episodes of 3 steps, rewards 1: the first truncated, the second terminated; one padding row
    obs = jnp.zeros((4, 2, 4)).at[:, :, 0].set(jnp.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [7.0, 7.0]]))
    final_obs = jnp.zeros((2, 4)).at[:, 0].set(jnp.array([5.0, 5.0]))  # V(final) = 5, V(padding row) = 7
    ep = Episodes(obs=obs, reward=jnp.ones((4, 2)).at[3].set(0.0), length=jnp.array([3, 3]),
                  terminated=jnp.array([False, True]), final_obs=final_obs)
    _, _, loss_before, _ = update(params, optimizer.init(params), ep, 0.0)
    g = cfg.ppo.gamma
    truncated = [1 + g + g * g + g ** 3 * 5, 1 + g + g * g * 5, 1 + g * 5]
    terminated = [1 + g + g * g, 1 + g, 1]
    values = [1.0, 2.0, 3.0]
    expected = np.mean([(v - x) ** 2 for v, x in zip(values * 2, truncated + terminated)])
    np.testing.assert_allclose(float(loss_before), expected, rtol=1e-5)


@pytest.mark.slow
def test_verified_acceptance_adopts_gbest_only_if_better_on_fresh_episodes():
    cfg, env, init, phase = make_phase(["swarm.accept=verified", "swarm.accept_episodes=4",
                                        "swarm.critic_update=false"])
    actor = networks.make_actor(env, cfg.network).clone(dot_general=networks.pairwise_dot)
    outcomes = set()
    for seed in range(6):
        state = init(jax.random.PRNGKey(seed))
        key = jax.random.PRNGKey(100 + seed)
        result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, key, LR)
        _, k_verify, _ = phase_keys(key)
        unravel = ravel_pytree(state.ppo.params["actor"])[1]
        gbest = gbest_weights(result, state.ppo.params)
        r_gbest = make_evaluate(env, actor)(unravel(gbest), k_verify, 4).returns.mean()
        r_actor = make_evaluate(env, actor)(state.ppo.params["actor"], k_verify, 4).returns.mean()
        accepted = bool(r_gbest > r_actor)
        outcomes.add(accepted)
        assert float(result.metrics["swarm_accepted"]) == float(accepted)
        np.testing.assert_allclose(float(result.metrics["swarm_verified_gain"]), float(r_gbest - r_actor), atol=1e-4)
        expected = gbest if accepted else ravel_pytree(state.ppo.params["actor"])[0]
        np.testing.assert_array_equal(ravel_pytree(result.params["actor"])[0], expected)
        # the verification's episodes are counted: more than the search's alone
        assert int(result.metrics["env_steps_swarm_phase"]) > int(result.history["env_steps"].sum())
    assert outcomes == {True, False}, outcomes  # both branches were exercised


@pytest.mark.slow
def test_plain_pso_method_runs_under_the_same_schedule():
    cfg, env, init, phase = make_phase(["swarm.method=pso", "swarm.critic_update=false"])
    assert isinstance(hybrid.swarm_config(cfg.swarm), hybrid.swarm.PSOConfig)
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1), LR)
    assert result.history["gbest_fitness"].shape == (cfg.swarm.iterations + 1,)
    assert int(result.metrics["swarm_mutations"]) == 0  # plain PSO has no mutation
    _, _, _, ahpso_phase = make_phase(["swarm.critic_update=false"])
    other = jax.jit(ahpso_phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1), LR)
    assert not np.array_equal(result.swarm.positions, other.swarm.positions)


@pytest.mark.slow
def test_env_step_accounting(trained, tmp_path):
    """Real swarm steps: each episode up to its end (<= the masked bound); simulated: whole chunks."""
    summary = trained(*TINY, "algo=ahpso_ppo", "swarm.episodes=2", "num_seeds=2")
    phases = 2  # 10 PPO iterations / interval 5
    # particles x episodes x episode length x evaluations (the start and 3 moves), and the critic's 4
    # episodes: the fixed-length cost of a phase
    bound = 5 * 2 * 60 * (3 + 1) + 4 * 60
    assert summary["swarm_phases"] == phases
    assert summary["env_steps_ppo_total"] == 2 * 10 * 512
    assert summary["env_steps_total"] == summary["env_steps_swarm_total"] + summary["env_steps_ppo_total"]
    assert 0 < summary["env_steps_swarm_total"] <= summary["env_steps_simulated_total"] - summary["env_steps_ppo_total"]
    assert summary["env_steps_simulated_total"] - summary["env_steps_ppo_total"] <= 2 * phases * bound
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    for seed in ("0", "1"):
        mine = [r for r in rows if r["seed"] == seed]
        swarm = [int(r["env_steps_swarm"]) for r in mine]
        simulated = [int(r["env_steps_swarm_simulated"]) for r in mine]
        assert swarm[:4] == [0] * 4 and swarm[4] == swarm[8] > 0 and swarm[9] > swarm[8]  # phases at 4 and 9
        assert all(0 < a <= b <= bound * 2 for a, b in zip(swarm[4:], simulated[4:]))
        assert all(int(r["env_steps"]) == int(r["env_steps_ppo"]) + int(r["env_steps_swarm"]) for r in mine)
        assert mine[4]["swarm_gain"] != "" and mine[3]["swarm_gain"] == ""
    assert summary["env_steps_per_seed"] == [int(r["env_steps"]) for r in rows if r["iteration"] == "9"]


@pytest.mark.parametrize("rule", ["stop_at_return", "patience"])
@pytest.mark.slow
def test_a_stopped_phase_is_the_full_phase_cut_short(rule):
    """`swarm.stop_at_return` / `swarm.patience`: once the rule fires the phase's remaining iterations
    are skipped: the evaluations before are the full phase's, bit for bit, the ones after play no
    episode and cost no step, and gbest stays what it was when the phase stopped."""
    base = ["swarm.iterations=6", "swarm.critic_update=false", "max_episode_steps=100"]
    cfg, env, init, phase = make_phase(base)
    state = init(jax.random.PRNGKey(1))
    key = jax.random.PRNGKey(7)
    full = jax.jit(phase)(state.ppo.params, state.critic_opt_state, key, LR)
    g = np.asarray(full.history["gbest_fitness"])
    improved = np.concatenate([[True], g[1:] < g[:-1]])
    if rule == "stop_at_return":  # the first improvement after the start: stop once gbest reaches it
        k = int(np.flatnonzero(improved[1:])[0]) + 1
        extra = [f"swarm.stop_at_return={-g[k]}"]
    else:  # patience 1: stop after the first evaluation that did not improve gbest
        k = int(np.flatnonzero(~improved)[0])
        extra = ["swarm.patience=1"]
    assert k < cfg.swarm.iterations  # the rule fires inside the phase
    _, _, _, stopped_phase = make_phase(base + extra)
    stopped = jax.jit(stopped_phase)(state.ppo.params, state.critic_opt_state, key, LR)
    for name in ("gbest_fitness", "particle0_fitness", "env_steps", "env_steps_simulated", "mutated"):
        np.testing.assert_array_equal(stopped.history[name][: k + 1], full.history[name][: k + 1], err_msg=name)
    assert (np.asarray(stopped.history["env_steps"][k + 1:]) == 0).all()
    assert (np.asarray(stopped.history["gbest_fitness"][k + 1:]) == g[k]).all()
    assert int(stopped.metrics["env_steps_swarm_phase"]) == int(np.asarray(full.history["env_steps"][: k + 1]).sum())
    assert int(stopped.metrics["env_steps_swarm_phase"]) < int(full.metrics["env_steps_swarm_phase"])
    assert float(stopped.swarm.gbest_fitness) == g[k]


@pytest.mark.slow
def test_the_stop_at_the_tasks_maximum_return_changes_nothing_but_the_steps():
    """A phase stops once gbest scores the task's maximum return (`Env.max_return`): the whole run's
    metrics are the full phases' bit for bit (the same task with no declared maximum), but the
    swarm's step counts (fewer) and its mutation count (the skipped moves draw none). Four seeds,
    vmapped two to a device on a 2-core machine (the test process has a device a core): a move is computed while either row of a
    device still makes it (`tracing.cond_rows`), each row's own branch inside; one seed alone (a
    plain `lax.cond`) is `test_a_stopped_phase_is_the_full_phase_cut_short`'s. The argument holds on
    any task whose declared maximum bounds its returns (each built-in task's is checked in
    test_envs.py)."""
    import dataclasses

    cfg = config.load(TINY + ["algo=ahpso_ppo", "num_seeds=4", "max_episode_steps=100",
                              "swarm.iterations=4", "total_timesteps=10240"])
    env = training.make_env(cfg)
    assert env.max_return == 100.0
    runs = {}
    for name, e in (("stopped", env), ("full", dataclasses.replace(env, max_step_reward=None))):
        trainer = training.make_train(cfg, env=e)
        runs[name] = jax.tree.map(np.asarray, jax.jit(trainer.train)(training.seed_keys(cfg)))
    (s_state, stopped, s_final), (f_state, full, f_final) = runs["stopped"], runs["full"]
    steps = ("env_steps_swarm_phase", "env_steps_swarm_simulated_phase", "swarm_mutations")
    for k in full:
        if k not in steps:
            np.testing.assert_array_equal(stopped[k], full[k], err_msg=k)
    chex.assert_trees_all_equal(s_state.ppo.params, f_state.ppo.params)
    np.testing.assert_array_equal(s_final, f_final)
    assert (stopped["env_steps_swarm_phase"] <= full["env_steps_swarm_phase"]).all()
    assert stopped["env_steps_swarm_phase"].sum() < full["env_steps_swarm_phase"].sum()  # some phase stopped


@pytest.mark.xdist_group("tiny_cycle")  # the plain cycle compiled once for the three tests
@pytest.mark.slow
def test_skip_above_runs_no_phase_while_ppos_return_is_above_it():
    """`swarm.skip_above`: a cycle whose mean training return is at or above it runs no phase (the
    actor, the critic and the steps as with the swarm off, the phase's metrics NaN); below it, the
    phase runs as without the key."""
    def cycle_with(*extra):
        cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", *extra])
        init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
        return jax.jit(cycle)(init(jax.random.PRNGKey(4)))

    off, _, _ = cycle_with("swarm.iterations=0")
    on, _, on_phase = cycle_with()
    skipped, ppo_metrics, skipped_phase = cycle_with("swarm.skip_above=0.0")  # every return is >= 0: skip
    ran, _, ran_phase = cycle_with("swarm.skip_above=1000.0")  # above any return here: run
    assert np.isfinite(np.asarray(ppo_metrics["return_mean"])).any()
    chex.assert_trees_all_equal(skipped.ppo.params, off.ppo.params)
    assert np.isnan(float(skipped_phase["swarm_gain"])) and int(skipped_phase["env_steps_swarm_phase"]) == 0
    chex.assert_trees_all_close(ran.ppo.params, on.ppo.params, rtol=1e-6, atol=1e-7)
    assert int(ran_phase["env_steps_swarm_phase"]) == int(on_phase["env_steps_swarm_phase"]) > 0


def stuck_rule(returns, margin, best=-np.inf, since=0):
    """The stuck detector's rule in plain Python: a return above best + margin is the new best and
    restarts the count; any other return counts one more; NaN (no episode ended) counts nothing."""
    for r in returns:
        best, since = (r, 0) if r > best + margin else (best, since + (not np.isnan(r)))
    return best, since


def test_the_stuck_detector_counts_the_iterations_since_the_return_last_rose_by_the_margin():
    """`hybrid.stuck_count` on a hand-made sequence of training returns: with margin 1 the creep from
    -5 to -4.25 is no rise and NaN (no episode ended) is not counted; with margin 0 every new best
    is one. Two cycles of four iterations carry the count as one cycle of eight does."""
    returns = np.array([np.nan, -5.0, -4.5, -4.25, -3.0, np.nan, -3.5, -2.75], np.float32)
    start = (jnp.float32(-jnp.inf), jnp.int32(0))
    for margin, want in ((1.0, (-3.0, 2)), (0.0, (-2.75, 0)), (10.0, (-5.0, 5))):
        assert stuck_rule(returns, margin) == want
        best, since = hybrid.stuck_count(*start, jnp.asarray(returns), margin)
        assert (float(best), int(since)) == want, margin
        carried = hybrid.stuck_count(*hybrid.stuck_count(*start, jnp.asarray(returns[:4]), margin),
                                     jnp.asarray(returns[4:]), margin)
        assert (float(carried[0]), int(carried[1])) == want, margin
    assert [int(hybrid.stuck_count(*start, jnp.asarray(returns[:n]), 1.0)[1]) for n in range(1, 9)] == \
        [0, 0, 1, 2, 0, 0, 1, 2]


@pytest.mark.slow
def test_a_phase_runs_only_once_ppos_return_has_been_stuck_for_stuck_after_returns():
    """`swarm.stuck_after=K`: a cycle runs its phase exactly where the count since the training
    return last rose by `swarm.stuck_margin` (the rule above, recomputed from the cycle's returns)
    reaches K, and a phase that runs starts the count again. Five PPO iterations a cycle; margin
    1000 (no rise after the first return): K=6 runs in the second cycle only (the first counts at
    most 4 returns after its first, the third at most 5 since the phase)."""
    for k, want in ((6, [False, True, False]),):
        cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.stuck_margin=1000",
                                  f"swarm.stuck_after={k}", NO_CRITIC_STEPS])
        init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 15)
        cycle = jax.jit(cycle)
        state, best, since, ran = init(jax.random.PRNGKey(4)), -np.inf, 0, []
        for index in range(3):
            state, ppo_metrics, phase_metrics = cycle(state, index)
            best, since = stuck_rule(np.asarray(ppo_metrics["return_mean"]), 1000.0, best, since)
            ran.append(int(phase_metrics["env_steps_swarm_phase"]) > 0)
            assert ran[-1] == (since >= k) and np.isnan(float(phase_metrics["swarm_gain"])) != ran[-1]
            since = 0 if ran[-1] else since
            assert (float(state.stuck[0]), int(state.stuck[1])) == (np.float32(best), since)
        assert ran == want, k


@pytest.mark.slow
def test_skip_once_reached_runs_no_phase_from_the_first_return_at_it_on():
    """`swarm.skip_once_reached=R`: a cycle runs its phase exactly while no PPO iteration of the run so
    far (this cycle's included) has had a mean training return of R or more, recomputed from the
    returns; and the flag sticks: a state that has reached R skips the phase of a cycle whose own
    return is far below R (the first cycle's), where a fresh state runs it. One PPO iteration a cycle."""
    cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.interval=1",
                              "swarm.skip_once_reached=35", NO_CRITIC_STEPS])
    init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
    cycle = jax.jit(cycle)
    state, best, ran = init(jax.random.PRNGKey(4)), -np.inf, []
    for index in range(9):
        state, ppo_metrics, phase_metrics = cycle(state, index)
        best = max(best, float(np.nanmax(np.asarray(ppo_metrics["return_mean"]))))
        ran.append(int(phase_metrics["env_steps_swarm_phase"]) > 0)
        assert ran[-1] == (best < 35) == (not bool(state.reached)), (index, best)
        assert np.isnan(float(phase_metrics["swarm_gain"])) != ran[-1]
    assert ran[0] and not ran[-1]  # the run reached 35 (a phase before, none after)
    fresh = init(jax.random.PRNGKey(4))
    _, first_metrics, ran_fresh = cycle(fresh, 0)
    assert float(first_metrics["return_mean"][0]) < 35 and int(ran_fresh["env_steps_swarm_phase"]) > 0
    _, _, sticky = cycle(fresh.replace(reached=jnp.bool_(True)), 0)
    assert int(sticky["env_steps_swarm_phase"]) == 0 and np.isnan(float(sticky["swarm_gain"]))


@pytest.mark.slow
def test_the_stuck_detector_does_not_count_the_returns_of_held_iterations():
    """With `swarm.actor_hold=2` the two iterations after an adopted actor do not move it, so their
    returns are no evidence that PPO is stuck: the count stays where the phase left it (0) through
    them, so no phase runs there, and counts again after. One PPO iteration a cycle, K=1 and margin
    1000: a phase runs in the second cycle (the first return only sets the best), adopts an actor
    other than PPO's, and the next runs in the fifth (counted, each of cycles 3 and 4 would run one)."""
    cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.interval=1", "swarm.actor_hold=2",
                              "swarm.stuck_after=1", "swarm.stuck_margin=1000", NO_CRITIC_STEPS])
    init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
    cycle = jax.jit(cycle)
    state, ran, holds, returns = init(jax.random.PRNGKey(4)), [], [], []
    for index in range(5):
        state, ppo_metrics, phase_metrics = cycle(state, index)
        ran.append(int(phase_metrics["env_steps_swarm_phase"]) > 0)
        holds.append(int(state.hold))
        returns.append(float(ppo_metrics["return_mean"][0]))
    assert np.isfinite(returns).all()  # every iteration ends episodes here: each would count
    assert holds[:4] == [0, 2, 1, 0]  # the second cycle's phase adopted an actor other than PPO's
    assert ran == [False, True, False, False, True]

def test_any_row_is_one_flag_for_the_trainers_batch_and_each_rows_own_elsewhere():
    """`tracing.any_row`: under the trainer's vmap (axis ROWS) one value for every row, so a cond on
    it is a real branch (one `cond` in the program, no select); without the axis, the row's own flag."""
    flags = jnp.array([False, True, False])
    named = jax.vmap(tracing.any_row, axis_name=tracing.ROWS)
    np.testing.assert_array_equal(named(flags), [True, True, True])
    np.testing.assert_array_equal(named(jnp.zeros(3, bool)), [False, False, False])
    np.testing.assert_array_equal(jax.vmap(tracing.any_row)(flags), flags)
    assert bool(tracing.any_row(jnp.bool_(True))) and not bool(tracing.any_row(jnp.bool_(False)))
    branch = lambda x, f: jax.lax.cond(tracing.any_row(f), jnp.sin, jnp.cos, x)  # noqa: E731
    text = str(jax.make_jaxpr(jax.vmap(branch, axis_name=tracing.ROWS))(jnp.ones(3), flags))
    assert "cond[" in text and "select_n" not in text


@pytest.mark.slow
def test_vmapped_rows_computing_a_phase_only_where_one_runs_it_get_each_their_own_numbers():
    """The hybrid's skip under the trainer's vmap (the phase computed where any row runs it, then
    each row's own branch) gives every row bit for bit what the plain vmap (both branches for every
    row, selected) gives: three cycles of two seeds whose stuck detectors fire on their own returns."""
    cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.stuck_after=3", NO_CRITIC_STEPS])
    init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 15)
    keys = jax.random.split(jax.random.PRNGKey(7), 2)

    def three_cycles(keys):  # scanned as the trainer scans them: one cycle in the program, not three
        def body(state, index):
            state, _, phase_metrics = cycle(state, index)
            return state, phase_metrics

        return jax.lax.scan(body, init(keys), jnp.arange(3))

    named = jax.jit(jax.vmap(three_cycles, axis_name=tracing.ROWS))(keys)
    plain = jax.jit(jax.vmap(three_cycles))(keys)
    chex.assert_trees_all_equal(named, plain)
    ran = np.asarray(named[1]["env_steps_swarm_phase"]) > 0  # [rows, cycles]
    assert (ran[0] != ran[1]).any()  # a cycle where one row runs its phase and the other skips it


def test_the_swarms_random_streams_differ_between_seeds_and_from_ppos():
    """Each seed's swarm draws from its own stream: two seeds' swarm keys differ, and neither is
    PPO's key; so do the first swarm perturbations drawn from them for the same actor."""
    cfg, env, init, _ = make_phase([])
    states = [init(jax.random.PRNGKey(s)) for s in (0, 1)]
    keys = [np.asarray(s.swarm_key) for s in states]  # raw uint32 keys (jax.random.PRNGKey)
    assert not np.array_equal(keys[0], keys[1])
    assert all(not np.array_equal(k, np.asarray(s.ppo.key)) for k, s in zip(keys, states))
    x0 = ravel_pytree(states[0].ppo.params["actor"])[0]
    swarm_cfg = hybrid.swarm_config(cfg.swarm)
    first = [hybrid.swarm.algorithm(swarm_cfg).init(jax.random.split(s.swarm_key)[1], x0, swarm_cfg).positions
             for s in states]
    assert not np.allclose(first[0][1:], first[1][1:])


@pytest.mark.slow
def test_log_std_and_observation_statistics_are_left_out_of_the_particle_and_seen_by_it():
    """The swarm moves the weights only: the Gaussian's log-std and `ppo.normalize_obs`'s statistics
    stay PPO's, and its fitness episodes normalise the observations with the PPO actor's statistics
    (a particle 0 that ignored them would score differently from the PPO actor on the same starts)."""
    cfg, env, init, phase = make_phase(["env=gymnax/Pendulum-v1", "max_episode_steps=150", "ppo.normalize_obs=true",
                                        "ppo.num_minibatches=4", NO_CRITIC_STEPS])
    state = init(jax.random.PRNGKey(0))
    inner = dict(state.ppo.params["actor"]["params"])
    inner.update(obs_mean=jnp.full_like(inner["obs_mean"], 0.5), obs_var=jnp.full_like(inner["obs_var"], 0.01),
                 obs_count=jnp.float32(50.0), log_std=jnp.array([-0.7]))
    params = {**state.ppo.params, "actor": {"params": inner}}
    result = jax.jit(phase)(params, state.critic_opt_state, jax.random.PRNGKey(1), LR)
    for name in ("log_std",) + networks.OBS_NORM_PARAMS:
        np.testing.assert_array_equal(result.params["actor"]["params"][name], inner[name])
    assert result.swarm.gbest.shape[0] == ravel_pytree(params["actor"])[0].shape[0] - 1 - 2 * env.obs_size - 1
    # particle 0's first fitness is the PPO actor's own deterministic return, normalised as it is
    evaluate = make_evaluate(env, training.make_policy_actor(env, cfg))
    k_start = phase_keys(jax.random.PRNGKey(1))[0]
    own = float(evaluate(params["actor"], k_start, cfg.swarm.episodes).returns.mean())
    np.testing.assert_allclose(-float(result.history["particle0_fitness"][0]), own, rtol=1e-5)
    plain = {"params": {k: v for k, v in inner.items() if k not in networks.OBS_NORM_PARAMS}}
    unnormalised = make_evaluate(env, networks.make_actor(env, cfg.network))(plain, k_start, cfg.swarm.episodes)
    assert float(unnormalised.returns.mean()) != own  # the statistics matter on these start states


@pytest.mark.xdist_group("tiny_cycle")  # the plain cycle compiled once for the three tests
@pytest.mark.slow
def test_reuse_hands_the_adopted_actors_fresh_episodes_to_the_next_iteration():
    """`swarm.reuse=ppo_batch`: with nothing to reuse yet, the first cycle is the plain hybrid's bit
    for bit; its phase's fresh episodes of the adopted actor (replayed here from the phase's critic
    key) are what the state carries to the next cycle, whose first PPO iteration then trains on them
    too (so the run moves apart), at PPO's own step count."""
    extra = ["max_episode_steps=100"]  # the plain cycle as test_skip_above's: compiled once (the cache)
    cfg = config.load(TINY + ["algo=ahpso_ppo"] + extra)
    cfg_reuse = config.load(TINY + ["algo=ahpso_ppo", "swarm.reuse=ppo_batch"] + extra)
    env = training.make_env(cfg)
    (init, cycle, _), (init_r, cycle_r, _) = (hybrid.make_hybrid(env, c, 10) for c in (cfg, cfg_reuse))
    key = jax.random.PRNGKey(4)
    cycle, cycle_r = jax.jit(cycle), jax.jit(cycle_r)
    plain1, plain_m1, plain_p1 = cycle(init(key))
    reuse1, reuse_m1, reuse_p1 = cycle_r(init_r(key))
    chex.assert_trees_all_equal(plain1.ppo.params, reuse1.ppo.params)
    chex.assert_trees_all_equal((plain_m1, plain_p1), (reuse_m1, reuse_p1))

    _, k_phase = jax.random.split(init(key).swarm_key)
    _, _, k_critic = phase_keys(k_phase)
    actor = networks.make_actor(env, cfg.network).clone(dot_general=networks.pairwise_dot)
    replay = make_evaluate(env, actor, deterministic=False, record=True)(reuse1.ppo.params["actor"], k_critic,
                                                                         cfg.swarm.critic_episodes)
    carried = reuse1.reused
    np.testing.assert_array_equal(carried.length, replay.lengths)
    np.testing.assert_array_equal(carried.action, replay.episodes.action)
    np.testing.assert_array_equal(carried.obs, replay.episodes.obs)
    assert int(reuse_p1["env_steps_swarm_phase"]) >= int(carried.length.sum()) > 0  # counted once, as the swarm's

    _, plain_m2, _ = cycle(plain1)
    _, reuse_m2, _ = cycle_r(reuse1)
    assert not np.allclose(plain_m2["policy_loss"][0], reuse_m2["policy_loss"][0])  # the episodes are trained on
    # the rollout before that update is PPO's own, from the same state: the same steps and episodes
    np.testing.assert_array_equal(plain_m2["episodes"][0], reuse_m2["episodes"][0])


@pytest.mark.slow
def test_the_weighted_ppo_loss_is_the_loss_of_the_samples_with_weight_one():
    """A padded batch (`ppo.loss` with weights): every mean, the advantage normalisation included,
    is over the weighted samples, and the padding's values do not matter."""
    cfg = config.load(TINY)
    env = training.make_env(cfg)
    actor, critic = networks.make_actor(env, cfg.network), networks.make_critic(cfg.network)
    k = jax.random.split(jax.random.PRNGKey(0), 6)
    params = {"actor": actor.init(k[0], jnp.zeros(4)), "critic": critic.init(k[1], jnp.zeros(4))}
    n, keep = 12, 8
    batch = (jax.random.normal(k[2], (n, 4)), jax.random.randint(k[3], (n,), 0, 2),
             -0.7 + 0.1 * jax.random.normal(k[4], (n,)), jax.random.normal(k[5], (n,)),
             jnp.linspace(-1, 1, n), jnp.linspace(0.5, -0.5, n))
    for clip_value in (False, True):
        p = config.load(TINY + [f"ppo.clip_value={str(clip_value).lower()}"]).ppo
        subset = jax.tree.map(lambda x: x[:keep], batch)
        scramble = lambda x: 1 - x if x.dtype == jnp.int32 else x * 7 + 3  # noqa: E731  (actions stay valid)
        garbage = jax.tree.map(lambda x: x.at[keep:].set(scramble(x[keep:])), batch)
        weight = (jnp.arange(n) < keep).astype(jnp.float32)
        loss = jax.jit(lambda params, batch: ppo.loss(params, batch, actor, critic, True, p))
        want, want_stats = loss(params, subset)
        got, got_stats = loss(params, garbage + (weight,))
        np.testing.assert_allclose(got, want, rtol=1e-5)
        for name in want_stats:
            np.testing.assert_allclose(got_stats[name], want_stats[name], rtol=1e-5, atol=1e-7, err_msg=name)
        np.testing.assert_allclose(loss(params, batch + (jnp.ones(n),))[0], loss(params, batch)[0], rtol=1e-5)


@pytest.mark.slow
def test_actor_hold_leaves_the_adopted_actor_to_the_critic_for_that_many_iterations():
    """`swarm.actor_hold=2`: after a phase adopts an actor other than PPO's, PPO's next two iterations
    leave the actor's weights bit for bit as adopted and move the critic; the third moves both. With
    one PPO iteration a cycle and a phase in the first cycle only (`max_phases=1`), the cycles after
    the first are PPO iterations."""
    cfg = config.load(TINY + ["algo=ahpso_ppo", "max_episode_steps=100", "swarm.interval=1", "swarm.max_phases=1",
                              "swarm.actor_hold=2"])
    init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
    cycle = jax.jit(cycle)
    states, phases = [init(jax.random.PRNGKey(4))], []
    for index in range(4):
        state, _, phase_metrics = cycle(states[-1], index)
        states.append(state)
        phases.append(phase_metrics)
    assert float(phases[0]["swarm_gain"]) > 0 and int(states[1].hold) == 2  # an actor other than PPO's
    flat = lambda params: np.asarray(ravel_pytree(params)[0])  # noqa: E731
    actors = [flat(s.ppo.params["actor"]) for s in states]
    critics = [flat(s.ppo.params["critic"]) for s in states]
    np.testing.assert_array_equal(actors[2], actors[1])
    np.testing.assert_array_equal(actors[3], actors[1])
    assert not np.array_equal(actors[4], actors[3])
    assert all(not np.array_equal(critics[i + 1], critics[i]) for i in range(1, 4))
    assert [int(s.hold) for s in states[1:]] == [2, 1, 0, 0]


class _TableActor:
    """A discrete actor whose logits are a lookup table of the one-hot observation's cell
    (params [cells, actions]): a policy that can be written down by hand."""

    @staticmethod
    def apply(params, obs):
        return params[jnp.argmax(obs, axis=-1)]


def test_progress_is_the_furthest_column_reached_and_sees_the_path_to_deepseas_treasure():
    """`Env.progress` on DeepSea is the column over size - 1, and an evaluation with progress=True
    returns each episode's furthest progress over the states it acted from: the policy that moves
    right in every cell (gymnax's action mapping) reaches the treasure (return 0.99) and progress 1;
    one that moves right on the first 3 rows only gets 3 / 5; moving left, 0."""
    from ahpso_jax.algos.evaluation import make_evaluate

    size = 6
    env = envs.make("gymnax/DeepSea-bsuite", env_kwargs={"size": size})
    import gymnax

    mapping = np.asarray(gymnax.make("DeepSea-bsuite", size=size)[0].action_mapping)  # the action that is right
    evaluate = make_evaluate(env, _TableActor, deterministic=True, progress=True)

    def table(right_rows):
        logits = np.zeros((size * size, 2), np.float32)
        for row in range(size):
            for col in range(size):
                go = mapping[row, col] if row < right_rows else 1 - mapping[row, col]
                logits[row * size + col, go] = 1.0
        return jnp.asarray(logits)

    for right_rows, progress, ret in ((size, 1.0, 0.99), (3, 3 / 5, None), (0, 0.0, 0.0)):
        ev = evaluate(table(right_rows), jax.random.PRNGKey(0), 2)
        np.testing.assert_allclose(ev.progress, progress, rtol=1e-6)
        if ret is not None:
            np.testing.assert_allclose(ev.returns, ret, rtol=1e-5)
    assert make_evaluate(env, _TableActor).__call__(table(0), jax.random.PRNGKey(0), 2).progress is None
    with pytest.raises(ValueError, match="declares no progress"):
        make_evaluate(envs.make("cartpole"), _TableActor, progress=True)


def test_mountain_car_progress_is_the_position_from_the_left_wall_to_the_flag():
    env = envs.make("gymnax/MountainCar-v0")
    state = env.reset(jax.random.PRNGKey(0))
    position = float(state.core[0].position)
    assert float(env.progress(state.core)) == pytest.approx((position + 1.2) / 1.7)
    noisy = envs.make("gymnax/MountainCar-v0", obs_noise=0.1)  # the noise wrapper keeps it, on its own state
    assert float(noisy.progress(noisy.reset(jax.random.PRNGKey(0)).core)) == pytest.approx((position + 1.2) / 1.7)


def test_the_behaviour_term_adds_progress_weight_times_progress_to_the_fitness():
    """`swarm.progress_weight=w`: each particle's fitness is -(mean return + w x mean progress) of
    its episodes (progress from the evaluation itself), and the exact stop moves to the maximum
    return + w."""
    from ahpso_jax.algos.evaluation import make_evaluate

    env = envs.make("gymnax/DeepSea-bsuite", env_kwargs={"size": 6})
    cfg = config.load(["env=gymnax/DeepSea-bsuite", "env_kwargs.size=6", "swarm.num_particles=4",
                       "swarm.iterations=2", "network.actor_hidden=[8]", "network.critic_hidden=[8]"])
    actor = networks.make_actor(env, cfg.network)
    params = actor.init(jax.random.PRNGKey(1), jnp.zeros(env.obs_size))
    swarmed, fixed = hybrid.split_fixed(params)
    x0, unravel = ravel_pytree(swarmed)
    start = hybrid.fresh_start(actor, env.obs_size, x0, jax.random.PRNGKey(2), 4, 300.0)
    evaluate = make_evaluate(env, actor, progress=True)
    key = jax.random.PRNGKey(3)
    final, history = {}, {}
    for w in (0.0, 2.0):
        final[w], history[w] = hybrid.search(evaluate, x0, unravel, fixed, key, hybrid.swarm_config(cfg.swarm), 2,
                                             None, start, w)
    ev, _, _ = hybrid.play(evaluate, start, unravel, fixed, jax.random.split(jax.random.split(key)[0])[1], 2)
    assert (ev.progress > 0).any()  # some fresh actor moves right: the term is seen
    for w in (0.0, 2.0):  # the start evaluation's row: every particle's fitness, its mean and its best
        f = -(ev.returns.mean(1) + w * ev.progress.mean(1))
        np.testing.assert_allclose(history[w]["mean_fitness"][0], f.mean(), rtol=1e-6)
        np.testing.assert_allclose(history[w]["gbest_fitness"][0], f.min(), rtol=1e-6)
    assert history[2.0]["gbest_fitness"][0] < history[0.0]["gbest_fitness"][0]


def test_adopt_gain_sharpens_a_discrete_adopted_actors_logits_and_keeps_its_greedy_actions():
    """`swarm.adopt_gain=g`: the adopted actor (not PPO's own) is the phase's gbest with its output
    layer's kernel and bias times g, so its logits are g times gbest's: the same argmax in every
    cell; the reported move is gbest's own."""
    cfg, env, init, phase = make_phase(["swarm.adopt_gain=30", "env=gymnax/DeepSea-bsuite", "env_kwargs.size=4",
                                        "swarm.scale=absolute", "swarm.start=fresh", "swarm.start_gain=100", "max_episode_steps=4",
                                        "swarm.critic_update=false", "swarm.progress_weight=1", "network.actor_hidden=[8]",
                                        "network.critic_hidden=[8]"])
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(lambda p, o, k: phase(p, o, k, LR))(state.ppo.params, state.critic_opt_state,
                                                          jax.random.PRNGKey(4))
    swarmed, fixed = hybrid.split_fixed(state.ppo.params["actor"])
    x0, unravel = ravel_pytree(swarmed)
    gbest = result.swarm.gbest
    assert float(jnp.abs(gbest - x0).max()) > 0  # the phase adopted an actor other than PPO's
    assert float(result.metrics["swarm_move"]) == pytest.approx(
        float(jnp.sqrt(jnp.mean(((gbest - x0) / hybrid.layer_units(swarmed)) ** 2))), rel=1e-6)
    actor = networks.make_actor(env, cfg.network, cfg.ppo.normalize_obs)
    cells = jnp.eye(env.obs_size)
    logits = actor.apply(result.params["actor"], cells)
    found = actor.apply(hybrid.join_fixed(unravel(gbest), fixed), cells)
    np.testing.assert_allclose(logits, 30 * found, rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(jnp.argmax(logits, -1), jnp.argmax(found, -1))
