"""GAE and the clipped surrogate against references computed independently; the running
observation statistics (`ppo.normalize_obs`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import envs
from ahpso_jax.algos import networks, ppo
from ahpso_jax.kernels import dots


def gae_reference(rewards, values, next_values, terminated, truncated, gamma, lam):
    """Plain loops over [T, N]: bootstrap from next_values unless terminated; cut at any episode end."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        running = 0.0
        for t in reversed(range(T)):
            done = terminated[t, n] or truncated[t, n]
            if done:
                running = 0.0
            bootstrap = 0.0 if terminated[t, n] else gamma * next_values[t, n]
            delta = rewards[t, n] + bootstrap - values[t, n]
            running = delta + gamma * lam * running
            adv[t, n] = running
    return adv, adv + values


def test_gae_matches_numpy_reference_with_terminations_and_truncations():
    rng = np.random.default_rng(0)
    T, N = 37, 5
    rewards = rng.normal(size=(T, N))
    values = rng.normal(size=(T, N))
    next_values = rng.normal(size=(T, N))
    terminated = rng.random((T, N)) < 0.1
    truncated = (rng.random((T, N)) < 0.1) & ~terminated
    assert terminated.any() and truncated.any()
    done = terminated | truncated
    adv, target = ppo.gae(jnp.asarray(rewards), jnp.asarray(values), jnp.asarray(next_values),
                          jnp.asarray(terminated, jnp.float32), jnp.asarray(done, jnp.float32), 0.97, 0.9)
    ref_adv, ref_target = gae_reference(rewards, values, next_values, terminated, truncated, 0.97, 0.9)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(target, ref_target, rtol=1e-5, atol=1e-5)


def test_gae_bootstraps_on_truncation_not_on_termination():
    ones = jnp.ones((1, 1))
    zeros = jnp.zeros((1, 1))
    # one step, reward 1, V(s) = 0, V(s') = 10, gamma = 0.5
    adv_trunc, _ = ppo.gae(ones, zeros, 10 * ones, zeros, ones, 0.5, 1.0)
    adv_term, _ = ppo.gae(ones, zeros, 10 * ones, ones, ones, 0.5, 1.0)
    assert float(adv_trunc[0, 0]) == 6.0
    assert float(adv_term[0, 0]) == 1.0


def test_clipped_surrogate_hand_computed_both_sides_of_the_clip():
    ratio = jnp.array([0.5, 0.9, 1.0, 1.1, 1.5, 0.5, 0.9, 1.1, 1.5])
    adv = jnp.array([2.0, 2.0, 2.0, 2.0, 2.0, -1.0, -1.0, -1.0, -1.0])
    got = ppo.clipped_surrogate(ratio, adv, 0.2)
    # A > 0: min(rA, clip(r)A): 0.5*2=1.0 (clip would give 1.6, min keeps 1.0); 1.8; 2.0; 2.2; clipped to 1.2*2=2.4
    # A < 0: 0.5 -> min(-0.5, -0.8) = -0.8 (clipped); -0.9; -1.1; 1.5 -> min(-1.5, -1.2) = -1.5
    want = [1.0, 1.8, 2.0, 2.2, 2.4, -0.8, -0.9, -1.1, -1.5]
    np.testing.assert_allclose(got, want, rtol=1e-6)


def test_distributions_log_prob_and_entropy():
    logits = jnp.log(jnp.array([[0.25, 0.75]]))
    np.testing.assert_allclose(networks.log_prob(logits, jnp.array([1]), True), [np.log(0.75)], rtol=1e-6)
    np.testing.assert_allclose(networks.entropy(logits, True), [-(0.25 * np.log(0.25) + 0.75 * np.log(0.75))],
                               rtol=1e-6)
    mean, log_std = jnp.array([[0.5]]), jnp.array([[np.log(2.0)]])
    x = 1.5
    ref = -0.5 * ((x - 0.5) / 2.0) ** 2 - np.log(2.0) - 0.5 * np.log(2 * np.pi)
    np.testing.assert_allclose(networks.log_prob((mean, log_std), jnp.array([[x]]), False), [ref], rtol=1e-6)
    np.testing.assert_allclose(networks.entropy((mean, log_std), False), [0.5 * np.log(2 * np.pi * np.e * 4.0)],
                               rtol=1e-6)


@pytest.mark.slow
def test_pairwise_dot_actor_equals_the_matmul_actor_per_particle():
    """The swarm's evaluation actor (`pairwise_dot`) computes what the PPO actor computes, vmapped over weights."""
    import jax

    for num_actions, obs_dim in ((2, 4), (None, 5)):  # discrete and Gaussian heads; an odd width pads
        actor = networks.Actor(hidden=(64,), num_actions=num_actions)
        keys = jax.random.split(jax.random.PRNGKey(0), 6)
        params = jax.jit(jax.vmap(lambda k: actor.init(k, jnp.zeros(obs_dim))))(keys)
        obs = jax.random.normal(jax.random.PRNGKey(1), (6, 3, obs_dim))
        pairwise = actor.clone(dot_general=networks.pairwise_dot)
        want = jax.jit(jax.vmap(actor.apply))(params, obs)
        got = jax.jit(jax.vmap(pairwise.apply))(params, obs)
        for w, g in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
            np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_dense_dot_gradients_equal_the_plain_dots():
    """`dense_dot`'s custom weight gradient (x^T copied out, then a plain matmul) and its input gradient
    are autodiff's of the plain dot: for rows, for [T, envs] batches, and vmapped over seeds; and so
    are its few-rows pass (`pairwise_dot` for <= FEW_ROWS rows, a rollout's) and that pass's gradients."""
    import jax

    plain = networks.Actor(hidden=(64, 64), num_actions=2, dot_general=jax.lax.dot_general)
    ours = plain.clone(dot_general=networks.dense_dot)
    params = plain.init(jax.random.PRNGKey(0), jnp.zeros(4))
    assert dots.FEW_ROWS == 16
    for shape in ((128, 4), (8, 16, 4), (4, 4), (1, 16, 4)):  # jitted, as training runs them (and op by op is slow)
        obs = jax.random.normal(jax.random.PRNGKey(1), shape)
        np.testing.assert_allclose(np.asarray(jax.jit(ours.apply)(params, obs)),
                                   np.asarray(jax.jit(plain.apply)(params, obs)), rtol=1e-5, atol=1e-6)
        weights = jax.random.normal(jax.random.PRNGKey(2), shape[:-1] + (2,))

        def loss(actor, params, obs):
            return jnp.sum(jnp.tanh(actor.apply(params, obs)) * weights)

        for argnum in (0, 1):  # the params' gradient, then the input's
            want = jax.jit(jax.grad(lambda *a: loss(plain, *a), argnum))(params, obs)
            got = jax.jit(jax.grad(lambda *a: loss(ours, *a), argnum))(params, obs)
            for w, g in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
                np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-5)
    seeds = jax.vmap(lambda k: plain.init(k, jnp.zeros(4)))(jax.random.split(jax.random.PRNGKey(3), 3))
    obs = jax.random.normal(jax.random.PRNGKey(4), (3, 32, 4))
    per_seed = lambda actor: jax.jit(jax.vmap(jax.grad(lambda p, o: jnp.sum(actor.apply(p, o) ** 2))))(seeds, obs)
    for w, g in zip(jax.tree.leaves(per_seed(plain)), jax.tree.leaves(per_seed(ours))):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-5)
    assert any(np.abs(np.asarray(g)).max() > 1e-3 for g in jax.tree.leaves(per_seed(ours)))  # not all zeros


def test_value_loss_unclipped_is_eq5_and_clipped_is_purejaxrls():
    value, old, target = jnp.array([1.0, 0.0, 2.0]), jnp.array([0.5, 0.5, 0.5]), jnp.array([0.0, 1.0, 3.0])
    assert float(ppo.value_loss(value, old, target, 0.2, False)) == (1 + 1 + 1) / 3
    # clipped: V_clip = old + clip(V - old, +-0.2) = [0.7, 0.3, 0.7]; squared errors [0.49, 0.49, 5.29]
    # unclipped [1, 1, 1]; max -> [1, 1, 5.29]; times 1/2
    np.testing.assert_allclose(float(ppo.value_loss(value, old, target, 0.2, True)), 0.5 * (1 + 1 + 5.29) / 3, rtol=1e-6)


class _P:  # the ppo config keys `loss` reads
    clip_eps, vf_coef, ent_coef, clip_value = 0.2, 0.5, 0.01, False


def _loss_setup():
    import jax

    from ahpso_jax import config, envs

    cfg = config.load(["env=cartpole"])
    env = envs.make("cartpole")
    actor, critic = networks.make_actor(env, cfg.network), networks.make_critic(cfg.network)
    key = jax.random.PRNGKey(0)
    params = {"actor": actor.init(key, jnp.zeros(4)), "critic": critic.init(key, jnp.zeros(4))}
    obs = jax.random.normal(key, (32, 4))
    action = jnp.arange(32) % 2
    old_logp = networks.log_prob(actor.apply(params["actor"], obs), action, True)
    return params, obs, action, old_logp, actor, critic


@pytest.mark.slow
def test_loss_as_a_whole_signs_and_advantage_normalisation():
    params, obs, action, old_logp, actor, critic = _loss_setup()
    values = critic.apply(params["critic"], obs)
    adv = jnp.linspace(-3.0, 5.0, 32)
    mb = (obs, action, old_logp, adv, values, values)  # target = V: zero value loss
    total, stats = ppo.loss(params, mb, actor, critic, True, _P)
    # at the sampling policy ratio = 1, so the surrogate is the mean normalised advantage, 0
    assert abs(float(stats["policy_loss"])) < 1e-6 and float(stats["value_loss"]) == 0.0
    assert float(stats["approx_kl"]) == 0.0 and float(stats["clip_frac"]) == 0.0
    np.testing.assert_allclose(float(total), -_P.ent_coef * float(stats["entropy"]), rtol=1e-5)
    # normalised per minibatch: scaling and shifting the advantages changes nothing
    _, stats2 = ppo.loss(params, (obs, action, old_logp, 10 * adv + 7, values, values), actor, critic, True, _P)
    np.testing.assert_allclose(float(stats2["policy_loss"]), float(stats["policy_loss"]), atol=1e-6)
    # raising the log-prob of actions with positive advantage lowers the loss (it is minimised)
    tilted = old_logp - 0.05 * jnp.sign(adv - adv.mean())  # as if the policy already favoured them
    _, stats3 = ppo.loss(params, (obs, action, tilted, adv, values, values), actor, critic, True, _P)
    assert float(stats3["policy_loss"]) < float(stats["policy_loss"])
    # a value target above V gives a positive value loss, weighted by vf_coef in the total
    total4, stats4 = ppo.loss(params, (obs, action, old_logp, adv, values + 2.0, values), actor, critic, True, _P)
    np.testing.assert_allclose(float(stats4["value_loss"]), 4.0, rtol=1e-5)
    np.testing.assert_allclose(float(total4) - float(total), _P.vf_coef * 4.0, rtol=1e-4)


@pytest.mark.slow
def test_shuffle_is_a_uniform_permutation():
    import jax

    for n in (1, 2, 5, 512, 2048, 70_000):  # 70,000 > 2^16: jax.random.permutation
        perm = np.asarray(ppo.shuffle(jax.random.PRNGKey(n), n))
        assert perm.dtype == np.int32 and np.array_equal(np.sort(perm), np.arange(n)), n
    n, draws = 8, 4000
    perms = np.asarray(jax.vmap(lambda k: ppo.shuffle(k, n))(jax.random.split(jax.random.PRNGKey(0), draws)))
    counts = np.stack([(perms == i).sum(axis=0) for i in range(n)])  # [element, position]
    expected = draws / n
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 110, chi2  # 49 degrees of freedom: p ~ 1e-6 at 110
    assert abs((perms[:, 0] < perms[:, 1]).mean() - 0.5) < 0.05
    assert len({tuple(p) for p in perms}) > 3700  # 8! = 40320: 3806 distinct expected among 4000 uniform draws
    assert np.array_equal(perms[0], np.asarray(ppo.shuffle(jax.random.split(jax.random.PRNGKey(0), draws)[0], n)))


def test_running_observation_statistics_are_the_batches_mean_and_variance():
    """`update_obs_norm` over several batches against numpy over all of them (its start count of
    1e-4 at mean 0, variance 1 weighs almost nothing)."""
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (n, 5)).astype(np.float32) for n in (7, 64, 1, 30)]
    params = networks.Critic((8,), normalize_obs=True).init(jax.random.PRNGKey(0), jnp.zeros(5))
    for b in batches:
        params = networks.update_obs_norm(params, jnp.asarray(b))
    seen = np.concatenate(batches)
    inner = params["params"]
    np.testing.assert_allclose(inner["obs_mean"], seen.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(inner["obs_var"], seen.var(0), rtol=1e-3)
    assert float(inner["obs_count"]) == pytest.approx(len(seen) + networks.OBS_COUNT_INIT)
    obs = jnp.asarray(seen[:3])
    expect = networks.Critic((8,)).apply({"params": {k: v for k, v in inner.items() if not k.startswith("obs_")}},
                                         (obs - inner["obs_mean"]) / jnp.sqrt(inner["obs_var"] + 1e-8))
    np.testing.assert_allclose(networks.Critic((8,), normalize_obs=True).apply(params, obs), expect, rtol=1e-5)


def test_preserve_keeps_each_networks_function_of_the_raw_observation():
    """`ppo.normalize_obs_preserve`: after a statistics update the actor and the critic compute what
    they computed before on any raw observation (to float rounding), the statistics are the plain
    update's, and without it the same update changes both outputs."""
    rng = np.random.default_rng(1)
    obs = jnp.asarray(rng.normal([-0.5, 0.0, 3.0], [0.1, 0.01, 2.0], (64, 3)), jnp.float32)  # a narrow start
    later = jnp.asarray(rng.normal([0.2, 0.0, -1.0], [0.5, 0.05, 4.0], (256, 3)), jnp.float32)
    probe = jnp.asarray(rng.normal(0.0, 1.0, (32, 3)), jnp.float32)
    actor = networks.Actor(hidden=(8, 8), num_actions=None, action_size=1, normalize_obs=True)
    critic = networks.Critic((8,), normalize_obs=True)
    for module, out in ((actor, lambda p: module.apply(p, probe)[0]), (critic, lambda p: module.apply(p, probe))):
        params = networks.update_obs_norm(module.init(jax.random.PRNGKey(0), jnp.zeros(3)), obs)
        params = jax.tree.map(lambda w: 30.0 * w if w.ndim == 2 else w, params)  # outputs that depend on the input
        kept, plain = (networks.update_obs_norm(params, later, preserve) for preserve in (True, False))
        for name in networks.OBS_NORM_PARAMS:
            np.testing.assert_array_equal(kept["params"][name], plain["params"][name])
        np.testing.assert_allclose(out(kept), out(params), rtol=1e-4, atol=1e-5)
        assert np.abs(np.asarray(out(plain)) - np.asarray(out(params))).max() > 1e-2


@pytest.mark.slow
def test_normalize_obs_statistics_follow_the_rollouts_and_travel_with_the_policy(tmp_path):
    """A run with ppo.normalize_obs: the statistics count every rollout step, move away from the
    identity, are the same in the actor and the critic, and load_policy applies them."""
    from ahpso_jax import config, load_policy, train
    from ahpso_jax.run import run_dir as run_dir_lib

    args = ["env=cartpole", "algo=ppo", "ppo.normalize_obs=true", "total_timesteps=2048", "ppo.num_envs=8",
            "ppo.num_steps=64", "eval_episodes=2", "progress=false", f"run_dir={tmp_path / 'run'}"]
    assert train.main(args) == 0
    params = run_dir_lib.load_params(tmp_path / "run" / run_dir_lib.PARAMS_FILE)
    actor, critic = params["actor"]["params"], params["critic"]["params"]
    assert float(actor["obs_count"][0]) == pytest.approx(2048 + networks.OBS_COUNT_INIT)
    for name in networks.OBS_NORM_PARAMS:
        np.testing.assert_array_equal(actor[name], critic[name])
    assert not np.allclose(actor["obs_var"][0], 1.0, atol=0.05)
    cfg = config.load(args[:-1])
    env = envs.make("cartpole")
    obs = np.random.default_rng(1).normal(0, 0.3, (64, 4)).astype(np.float32)
    logits = networks.make_actor(env, cfg.network, True).apply(jax.tree.map(lambda x: x[0], params["actor"]), obs)
    np.testing.assert_array_equal(load_policy(tmp_path / "run")(obs), np.argmax(logits, -1))
    bare = jax.tree.map(lambda x: x[0], {"params": {k: v for k, v in actor.items() if not k.startswith("obs_")}})
    assert not np.allclose(networks.make_actor(env, cfg.network).apply(bare, obs), logits)
