"""The backend switch (`ahpso_jax.kernels`): the CPU forms only on CPU, one policy everywhere,
forward-mode autodiff through the networks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import config, envs, kernels, swarm, training
from ahpso_jax.algos import networks

BACKENDS = ["cpu", "gpu"]  # "gpu": traced as for a GPU (kernels.forced), run here on the CPU


def _plain(actor):
    return actor.clone(dot_general=lambda a, b, dn, precision=None, preferred_element_type=None:
                       jax.lax.dot_general(a, b, dn, precision=kernels.PRECISION))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow
def test_forward_mode_autodiff_through_the_networks(backend):
    """`jax.jvp` through the actor and critic, as for the plain dot (a custom VJP refused it)."""
    env = envs.make("inverted_pendulum")
    cfg = config.load(["env=inverted_pendulum"])
    with kernels.forced(backend):
        for module in (networks.make_actor(env, cfg.network), networks.make_critic(cfg.network)):
            for rows in (4, 64):  # a rollout's few rows (the pairwise form on CPU) and a minibatch's
                obs = jax.random.normal(jax.random.PRNGKey(rows), (rows, env.obs_size))
                params = jax.jit(module.init)(jax.random.PRNGKey(0), obs)  # jitted, as training runs them
                tangent = jax.tree.map(jnp.ones_like, params)
                got = jax.jit(lambda p, t: jax.jvp(lambda p: module.apply(p, obs), (p,), (t,)))(params, tangent)
                want = jax.jit(lambda p, t: jax.jvp(lambda p: _plain(module).apply(p, obs), (p,), (t,)))(params, tangent)
                for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
                    np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow
def test_one_policy_in_the_rollout_the_update_the_swarm_and_the_evaluation(backend):
    """The same params give the same actions in PPO's rollout (4 rows), its update (a 64-row
    minibatch), the swarm's per-particle actor and the final evaluation's batch, to float
    tolerance, and match `x @ kernel` at kernels.PRECISION."""
    env = envs.make("cartpole")
    cfg = config.load(["env=cartpole"])
    with kernels.forced(backend):
        actor = networks.make_actor(env, cfg.network)
        init = jax.jit(jax.vmap(lambda k: actor.init(k, jnp.zeros(env.obs_size))))  # jitted, as training runs them
        particles = init(jax.random.split(jax.random.PRNGKey(0), 5))
        obs = jax.random.normal(jax.random.PRNGKey(1), (5, 64, env.obs_size))
        reference = jax.jit(jax.vmap(_plain(actor).apply))(particles, obs)
        swarm_actor = actor.clone(dot_general=kernels.pairwise_dot)
        rollout = lambda p, o: jnp.concatenate([actor.apply(p, o[i:i + 4]) for i in range(0, 64, 4)])  # noqa: E731
        for name, logits in {
            "rollout": jax.jit(jax.vmap(rollout))(particles, obs),
            "update": jax.jit(jax.vmap(actor.apply))(particles, obs),
            "swarm": jax.jit(jax.vmap(swarm_actor.apply))(particles, obs),
            "evaluation": jax.jit(jax.vmap(actor.apply))(particles, obs),
        }.items():
            np.testing.assert_allclose(np.asarray(logits), np.asarray(reference), rtol=1e-6, atol=1e-6, err_msg=name)


def test_no_cpu_form_is_traced_for_another_backend():
    """Built for a GPU, the programs (PPO, AHPSO-PPO with its swarm, DDPG) trace none of the CPU
    forms; built for the CPU, they trace each of them."""
    def trace(algo):
        cfg = config.load([f"algo={algo}", "env=cartpole", "total_timesteps=4096", "swarm.iterations=2",
                           "swarm.num_particles=3", "ddpg.warmup_steps=512", "eval_episodes=1"])
        trainer = training.make_train(cfg)
        jax.make_jaxpr(trainer.train)(training.seed_keys(cfg))

    kernels.TRACED.clear()
    with kernels.forced("gpu"):
        for algo in ("ppo", "ahpso_ppo", "ddpg"):
            trace(algo)
    assert kernels.TRACED == set()
    trace("ahpso_ppo")
    assert kernels.TRACED == {"dense_dot", "pairwise_dot", "packed_scan", "philox", "polynomial_tan"}


@pytest.mark.slow
def test_the_swarm_optimises_with_the_plain_random_numbers():
    """Built for a GPU, the swarm draws with `jax.random` and `jnp.tan`: it still minimises (the
    median of 16 swarms, bounded as docs/swarm.md advises: measured 0.05 against a start of 8, its
    worst swarm 0.10; Philox's median 0.045), and its draws are other numbers than Philox's."""
    sphere = lambda x: jnp.sum((x - 1.0) ** 2)
    x0 = jnp.zeros(8)
    cfg = swarm.AHPSOConfig(iterations=60, v_max=0.5)
    with kernels.forced("gpu"):
        best = jax.jit(jax.vmap(lambda k: sphere(swarm.minimize(sphere, x0, k, cfg)[0])))(
            jax.random.split(jax.random.PRNGKey(0), 16))
        words = jax.jit(lambda k: kernels.random_words(k, (4,), stream=0))(jax.random.PRNGKey(0))
        u = jax.jit(kernels.standard_cauchy)(jnp.linspace(0.0, 1.0 - 2.0**-23, 101))
    assert float(np.median(np.asarray(best))) < 0.02 * float(sphere(x0))
    assert np.isfinite(np.asarray(u)).all() and abs(float(u[50])) < 1e-3
    philox = jax.jit(lambda k: kernels.random_words(k, (4,), stream=0))(jax.random.PRNGKey(0))
    assert not np.array_equal(np.asarray(words[0]), np.asarray(philox[0]))
