"""AHPSO-PPO: the swarm switch, theta <- gbest, the critic update, verified acceptance, the
swarm method, and honest env-step accounting."""

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from ahpso_jax import config, training
from ahpso_jax.algos import hybrid, networks
from ahpso_jax.algos.evaluation import Episodes, make_evaluate

TINY = ["env=cartpole", "total_timesteps=5120", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2",
        "swarm.interval=5", "swarm.num_particles=5", "swarm.iterations=3", "max_episode_steps=60"]


def run(overrides, keys=None):
    cfg = config.load(TINY + overrides)
    trainer = training.make_train(cfg)
    keys = training.seed_keys(cfg) if keys is None else keys
    return trainer, jax.tree.map(np.asarray, jax.jit(trainer.train)(keys))


def make_phase(overrides):
    """(cfg, env, init, phase) for the TINY config with `overrides`."""
    cfg = config.load(TINY + ["algo=ahpso_ppo"] + overrides)
    env = training.make_env(cfg)
    init, _, phase = hybrid.make_hybrid(env, cfg, 10)
    return cfg, env, init, phase


def test_swarm_off_is_bit_identical_to_ppo():
    _, (ppo_state, ppo_metrics, ppo_final) = run(["algo=ppo", "seed=1"])
    _, (h_state, h_metrics, h_final) = run(["algo=ahpso_ppo", "swarm.iterations=0", "seed=1"])
    for k, v in ppo_metrics.items():
        np.testing.assert_array_equal(v, h_metrics[k], err_msg=k)
    for a, b in zip(jax.tree.leaves(ppo_state.params), jax.tree.leaves(h_state.ppo.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ppo_final, h_final)
    assert (h_metrics["env_steps_swarm_phase"] == 0).all()


def test_swarm_on_changes_the_run_and_is_traced_once_with_seeds_vmapped():
    longer = ["max_episode_steps=200"]  # so that the first phase has room to improve
    _, (_, ppo_metrics, _) = run(["algo=ppo", "seed=1", "num_seeds=2"] + longer)
    trainer, (state, metrics, final) = run(["algo=ahpso_ppo", "seed=1", "num_seeds=2"] + longer)
    assert len(trainer.traces) == 1
    assert metrics["return_mean"].shape == (10, 2) and final.shape == (2, 2)
    gain = metrics["swarm_gain"]
    np.testing.assert_array_equal(ppo_metrics["policy_loss"][:5], metrics["policy_loss"][:5])  # before any phase
    improved = gain[4] > 0
    assert improved.any()
    for s in np.flatnonzero(improved):  # a phase that moved the actor changes the PPO iterations after it
        assert not np.array_equal(ppo_metrics["policy_loss"][5:, s], metrics["policy_loss"][5:, s])
    assert np.isnan(gain[:4]).all() and np.isfinite(gain[4]).all() and np.isfinite(gain[9]).all()
    assert (gain[np.isfinite(gain)] >= 0).all()  # particle 0 is a candidate


def fixed_length_returns(env, actor, params, key, num_episodes, deterministic):
    """The evaluation as it was before early stopping: one masked scan of max_episode_steps."""
    k_reset, k_run = jax.random.split(key)
    start = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
    size = env.num_actions if env.discrete else env.action_size
    noise = None if deterministic else networks.action_noise(k_run, (env.max_episode_steps, num_episodes), size,
                                                             env.discrete)

    def step(carry, noise):
        state, alive, total, length = carry
        out = actor.apply(params, state.obs)
        action = networks.mode(out, env.discrete) if noise is None else networks.sample_with_noise(
            noise, out, env.discrete)
        state, so = jax.vmap(env.step_with_reset)(state, action, start)
        return (state, alive & ~so.done, total + jnp.where(alive, so.reward, 0.0), length + alive), None

    init = (start, jnp.ones(num_episodes, bool), jnp.zeros(num_episodes), jnp.zeros(num_episodes, jnp.int32))
    (_, _, total, length), _ = jax.lax.scan(step, init, noise, length=env.max_episode_steps)
    return total, length


@pytest.mark.parametrize("env_name, deterministic, chunks", [
    ("cartpole", True, (7, 10, 60)), ("cartpole", False, (7, 10, 60)), ("inverted_pendulum", False, (7,))])
def test_early_stopping_evaluation_equals_the_fixed_length_one(env_name, deterministic, chunks):
    """Stopping once every episode has ended changes no return, for any chunk size (7 does not
    divide 60); `lengths` count each episode up to its end; `simulated_steps` whole chunks."""
    env = training.make_env(config.load([f"env={env_name}", "max_episode_steps=60"]))
    actor = networks.make_actor(env, config.load([f"env={env_name}"]).network)
    params = actor.init(jax.random.PRNGKey(3), jnp.zeros(env.obs_size))
    key = jax.random.PRNGKey(5)
    ref_returns, ref_lengths = jax.jit(lambda p, k: fixed_length_returns(env, actor, p, k, 6, deterministic))(
        params, key)
    for chunk in chunks:
        ev = jax.jit(lambda p, k: make_evaluate(env, actor, deterministic, record=True, chunk_steps=chunk)(p, k, 6))(
            params, key)
        np.testing.assert_array_equal(ev.returns, ref_returns)
        np.testing.assert_array_equal(ev.lengths, ref_lengths)
        assert int(ev.simulated_steps) == -(-int(ref_lengths.max()) // chunk) * chunk * 6
        np.testing.assert_array_equal(ev.episodes.valid.sum(axis=0), ref_lengths)
        np.testing.assert_array_equal((ev.episodes.reward * ev.episodes.valid).sum(axis=0), ref_returns)
        assert (ev.episodes.done * ev.episodes.valid).sum() == 6  # each episode ends once, at its last valid step


def test_after_a_phase_the_actor_is_gbest_and_no_worse_than_particle_0():
    cfg, env, init, phase = make_phase(["swarm.critic_update=false"])
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1))
    np.testing.assert_array_equal(ravel_pytree(result.params["actor"])[0], result.swarm.gbest)
    assert float(result.swarm.gbest_fitness) <= float(result.history["particle0_fitness"][0])
    metrics = result.metrics
    assert float(metrics["swarm_best_return"]) >= float(metrics["swarm_start_return"])
    assert float(metrics["swarm_accepted"]) == 1.0 and np.isnan(metrics["swarm_verified_gain"])
    # swarm_start_return is the PPO actor's return on the phase's first episodes, replayed here
    k_run = jax.random.split(jax.random.PRNGKey(1))[1]  # the search: (k_init, k_run)
    k_eval = jax.random.split(k_run, (cfg.swarm.iterations, 2))[0, 0]  # iteration 0's eval key
    actor = networks.make_actor(env, cfg.network)
    replayed = make_evaluate(env, actor)(state.ppo.params["actor"], k_eval, cfg.swarm.episodes).returns.mean()
    np.testing.assert_allclose(float(metrics["swarm_start_return"]), float(replayed), rtol=1e-6)


@pytest.mark.parametrize("critic_update", [False, True])
def test_a_phase_changes_the_actor_and_with_the_update_the_critic_only(critic_update):
    """Optimiser state, env states and PPO's key after a cycle are those of the same cycle without the
    swarm; so is the critic, bit for bit, when `swarm.critic_update=false`."""
    results = []
    for iterations in (3, 0):
        cfg = config.load(TINY + ["algo=ahpso_ppo", f"swarm.iterations={iterations}", "max_episode_steps=200",
                                  f"swarm.critic_update={str(critic_update).lower()}"])
        init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
        state, _, _ = jax.jit(cycle)(init(jax.random.PRNGKey(4)))
        results.append(state)
    on, off = results
    for name in ("opt_state", "env_state", "key"):
        for a, b in zip(jax.tree.leaves(getattr(on.ppo, name)), jax.tree.leaves(getattr(off.ppo, name))):
            np.testing.assert_array_equal(a, b, err_msg=name)
    critic_on, critic_off = (ravel_pytree(s.ppo.params["critic"])[0] for s in (on, off))
    assert np.array_equal(critic_on, critic_off) != critic_update
    assert not np.array_equal(ravel_pytree(on.ppo.params["actor"])[0], ravel_pytree(off.ppo.params["actor"])[0])


def test_the_critic_moves_toward_gbest_returns_on_its_start_states():
    """After the phase's value steps, V on the start states of gbest's episodes is closer to their
    discounted returns (the episodes are replayed here from gbest's evaluation key)."""
    cfg, env, init, phase = make_phase(["swarm.iterations=4", "swarm.episodes=3", "max_episode_steps=100"])
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(2))
    m = result.metrics
    assert float(m["swarm_value_loss_after"]) < float(m["swarm_value_loss"])
    # gbest's episodes: the iteration whose tell set gbest, replayed with that iteration's key
    gbest_it = int(np.flatnonzero(np.asarray(result.history["gbest_fitness"]) == float(result.swarm.gbest_fitness))[0])
    k_eval = jax.random.split(jax.random.split(jax.random.PRNGKey(2))[1], (4, 2))[gbest_it, 0]
    actor = networks.make_actor(env, cfg.network).clone(dot_general=networks.pairwise_dot)
    ev = make_evaluate(env, actor, record=True)(result.params["actor"], k_eval, 3)
    np.testing.assert_allclose(-ev.returns.mean(), float(result.swarm.gbest_fitness), rtol=1e-6)
    gamma, ep = cfg.ppo.gamma, ev.episodes
    t = np.arange(ep.reward.shape[0])[:, None]
    returns = (np.asarray(ep.reward * ep.valid) * gamma ** t).sum(axis=0)  # from step 0; cartpole terminates
    critic = networks.make_critic(cfg.network)
    start_obs = ep.obs[0]
    before = np.abs(critic.apply(state.ppo.params["critic"], start_obs) - returns)
    after = np.abs(critic.apply(result.params["critic"], start_obs) - returns)
    assert (after < before).all(), (before, after)


def test_critic_targets_bootstrap_on_truncation_only():
    """Returns-to-go with V(final_obs) added at a truncation, nothing at a termination (PPO's GAE, lambda 1)."""
    cfg = config.load(TINY)
    critic = networks.make_critic(cfg.network)
    params = critic.init(jax.random.PRNGKey(0), jnp.zeros(4))
    params = jax.tree.map(jnp.zeros_like, params)
    out_layer = sorted(params["params"])[-1]
    params["params"][out_layer]["bias"] = jnp.array([2.0])  # V = 2 everywhere
    optimizer, update = hybrid.make_critic_update(critic, cfg.ppo)
    # two episodes of 3 steps, rewards 1: the first truncated, the second terminated; one padding row
    ep = Episodes(obs=jnp.ones((4, 2, 4)), reward=jnp.ones((4, 2)).at[3].set(0.0), length=jnp.array([3, 3]),
                  terminated=jnp.array([False, True]), final_obs=jnp.ones((2, 4)))
    _, _, loss_before, _ = update(params, optimizer.init(params), ep)
    g = cfg.ppo.gamma
    truncated = [1 + g + g * g + g ** 3 * 2, 1 + g + g * g * 2, 1 + g * 2]
    terminated = [1 + g + g * g, 1 + g, 1]
    expected = np.mean([(2 - x) ** 2 for x in truncated + terminated])
    np.testing.assert_allclose(float(loss_before), expected, rtol=1e-5)


def test_verified_acceptance_adopts_gbest_only_if_better_on_fresh_episodes():
    cfg, env, init, phase = make_phase(["swarm.accept=verified", "swarm.accept_episodes=4",
                                        "swarm.critic_update=false"])
    actor = networks.make_actor(env, cfg.network).clone(dot_general=networks.pairwise_dot)
    outcomes = set()
    for seed in range(6):
        state = init(jax.random.PRNGKey(seed))
        key = jax.random.PRNGKey(100 + seed)
        result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, key)
        k_verify = jax.random.split(key)[1]
        unravel = ravel_pytree(state.ppo.params["actor"])[1]
        r_gbest = make_evaluate(env, actor)(unravel(result.swarm.gbest), k_verify, 4).returns.mean()
        r_actor = make_evaluate(env, actor)(state.ppo.params["actor"], k_verify, 4).returns.mean()
        accepted = bool(r_gbest > r_actor)
        outcomes.add(accepted)
        assert float(result.metrics["swarm_accepted"]) == float(accepted)
        np.testing.assert_allclose(float(result.metrics["swarm_verified_gain"]), float(r_gbest - r_actor), atol=1e-4)
        expected = result.swarm.gbest if accepted else ravel_pytree(state.ppo.params["actor"])[0]
        np.testing.assert_array_equal(ravel_pytree(result.params["actor"])[0], expected)
        # the verification's episodes are counted: more than the search's alone
        assert int(result.metrics["env_steps_swarm_phase"]) > int(result.history["env_steps"].sum())
    assert outcomes == {True, False}, outcomes  # both branches were exercised


def test_plain_pso_method_runs_under_the_same_schedule():
    cfg, env, init, phase = make_phase(["swarm.method=pso"])
    assert isinstance(hybrid.swarm_config(cfg.swarm), hybrid.swarm.PSOConfig)
    state = init(jax.random.PRNGKey(0))
    result = jax.jit(phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1))
    assert result.history["gbest_fitness"].shape == (cfg.swarm.iterations,)
    assert float(result.metrics["swarm_gain"]) >= 0 and int(result.metrics["swarm_mutations"]) == 0
    _, _, _, ahpso_phase = make_phase([])
    other = jax.jit(ahpso_phase)(state.ppo.params, state.critic_opt_state, jax.random.PRNGKey(1))
    assert not np.array_equal(result.swarm.positions, other.swarm.positions)


def test_gaussian_actor_log_std_is_left_out_of_the_particle():
    cfg, env, init, phase = make_phase(["env=inverted_pendulum", "max_episode_steps=20"])
    state = init(jax.random.PRNGKey(0))
    actor_params = state.ppo.params["actor"]
    actor_params = {"params": {**actor_params["params"], "log_std": jnp.array([-0.7])}}
    params = {**state.ppo.params, "actor": actor_params}
    result = jax.jit(phase)(params, state.critic_opt_state, jax.random.PRNGKey(1))
    np.testing.assert_array_equal(result.params["actor"]["params"]["log_std"], np.float32([-0.7]))
    assert result.swarm.gbest.shape[0] == ravel_pytree(actor_params)[0].shape[0] - 1


def test_env_step_accounting(trained, tmp_path):
    """Real swarm steps: each episode up to its end (<= the masked bound); simulated: whole chunks."""
    summary = trained(*TINY, "algo=ahpso_ppo", "swarm.episodes=2", "num_seeds=2")
    phases = 2  # 10 PPO iterations / interval 5
    bound = 5 * 2 * 60 * 3  # particles x episodes x episode length x iterations: the fixed-length cost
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
