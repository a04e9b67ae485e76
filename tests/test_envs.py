"""The environment API, and our MJX models against gymnax's and Brax's."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import envs
from ahpso_jax.envs.mjx_envs import PhysicsState


def test_unknown_env_names_the_valid_ones():
    with pytest.raises(ValueError, match="valid: cartpole, cartpole_mjx, inverted_pendulum"):
        envs.make("pendulum")


@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_reset_step_vmap_and_time_limit(name):
    env = envs.make(name, max_episode_steps=7)
    n = 3
    state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), n))
    assert state.obs.shape == (n, env.obs_size)
    # a policy that keeps the system near rest: alternate pushes / zero force
    step = jax.jit(jax.vmap(env.step))
    outs = []
    for t in range(7):
        action = jnp.full((n,), t % 2, jnp.int32) if env.discrete else jnp.zeros((n, 1))
        state, out = step(jax.random.split(jax.random.PRNGKey(t + 1), n), state, action)
        outs.append(out)
    assert not any(bool(o.terminated.any()) for o in outs)
    assert not any(bool(o.truncated.any()) for o in outs[:-1])
    last = outs[-1]
    assert bool(last.truncated.all()) and not bool(last.terminated.any())
    np.testing.assert_array_equal(last.episode_length, 7)
    np.testing.assert_allclose(last.episode_return, 7.0)
    # auto-reset: counters restart and the next observation is a fresh reset, not final_obs
    np.testing.assert_array_equal(state.episode_length, 0)
    assert not np.allclose(state.obs, last.final_obs)


@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_termination_is_not_truncation(name):
    env = envs.make(name)
    state = env.reset(jax.random.PRNGKey(0))
    action = jnp.int32(1) if env.discrete else jnp.array([3.0])
    step = jax.jit(env.step)
    for t in range(200):
        state, out = step(jax.random.PRNGKey(t), state, action)  # always push one way: the pole falls
        if bool(out.done):
            break
    assert bool(out.terminated) and not bool(out.truncated)
    assert int(out.episode_length) < 200
    expected = out.episode_length - (1 if name == "inverted_pendulum" else 0)  # Gymnasium v5 pays 0 at the end
    assert float(out.episode_return) == pytest.approx(float(expected))


@pytest.mark.parametrize("scales", [(1.0, 1.0), (2.0, 0.5)], ids=["nominal", "heavy-short-pole"])
def test_cartpole_mjx_matches_gymnax_dynamics(scales):
    """Same state and actions: identical accelerations, positions apart only by the integrator.
    Also with the pole perturbed (mass x 2, length x 0.5): gymnax's analytic rod and our MJCF's
    scaled inertial are two independent implementations of the same `envs.make` knobs.

    Gym (and gymnax) integrate explicit Euler (x += tau * v, then v += tau * a);
    MuJoCo integrates semi-implicit Euler (v += tau * a, then x += tau * v). The
    accelerations agree to float precision, so velocities agree after one step
    (measured 2e-8) and the states drift apart by O(tau * dv) a step: measured
    0.054 at most over 10 random steps, 0.23 over 20.
    """
    import gymnax
    from gymnax.environments.classic_control.cartpole import EnvState

    mass, length = scales
    gym_env, gym_params = gymnax.make("CartPole-v1")
    if scales != (1.0, 1.0):
        m, half = gym_params.masspole * mass, gym_params.length * length
        gym_params = gym_params.replace(masspole=m, length=half, total_mass=gym_params.masscart + m,
                                        polemass_length=m * half)
    mjx_env = envs.make("cartpole_mjx", pole_mass_scale=mass, pole_length_scale=length)
    rng = np.random.default_rng(0)
    s0 = rng.uniform(-0.05, 0.05, 4).astype(np.float32)
    gs = EnvState(x=jnp.float32(s0[0]), x_dot=jnp.float32(s0[1]), theta=jnp.float32(s0[2]),
                  theta_dot=jnp.float32(s0[3]), time=0)
    ms = PhysicsState(jnp.array([s0[0], s0[2]]), jnp.array([s0[1], s0[3]]), jnp.zeros(2))
    gym_step = jax.jit(lambda s, a: gym_env.step_env(jax.random.PRNGKey(0), s, a, gym_params)[:2])
    mjx_step = jax.jit(mjx_env.core_step)
    errors = []
    for t, a in enumerate(rng.integers(0, 2, 10)):
        g_obs, gs = gym_step(gs, int(a))
        ms, m_obs, _, _ = mjx_step(ms, jnp.int32(a))
        if t == 0:  # velocities after one step: same accelerations
            np.testing.assert_allclose(np.asarray(m_obs)[[1, 3]], np.asarray(g_obs)[[1, 3]], atol=1e-5)
        errors.append(np.abs(np.asarray(g_obs) - np.asarray(m_obs)).max())
    assert max(errors) < 0.1 / length, errors  # a shorter pole is a faster system: more drift a step (0.16)


def test_inverted_pendulum_matches_brax_model_step_for_step():
    """Our MJCF (1 solver iteration, contacts off) against Brax's `inverted_pendulum`
    (mjx backend, its default solver) within episodes, i.e. until |angle| > 0.2:
    from Brax's own resets under random forces, and from a state that drives the
    cart into its joint limit (x = 1), where the constraint solver is active.
    Measured: at most 1e-6 apart. (Past termination the pole can swing into its
    +-90 degree hinge limit, where 1 and 100 solver iterations do differ; no
    episode ever reaches that state.)"""
    import brax.envs

    brax_env = brax.envs.get_environment("inverted_pendulum", backend="mjx")
    ours = envs.make("inverted_pendulum")
    brax_reset, brax_step, our_step = jax.jit(brax_env.reset), jax.jit(brax_env.step), jax.jit(ours.core_step)
    brax_init = jax.jit(brax_env.pipeline_init)
    rng = np.random.default_rng(1)

    def compare(bs, force_fn):
        ps = PhysicsState(bs.pipeline_state.qpos, bs.pipeline_state.qvel, jnp.zeros(2))
        errors, max_x = [], 0.0
        for _ in range(ours.max_episode_steps):
            force = jnp.array([force_fn()], jnp.float32)
            bs = brax_step(bs, force / 3.0)  # Brax takes [-1, 1] and scales it to [-3, 3]
            ps, obs, _, terminated = our_step(ps, force)
            errors.append(float(np.abs(np.asarray(bs.obs) - np.asarray(obs)).max()))
            max_x = max(max_x, abs(float(obs[0])))
            if bool(terminated):
                break
        return max(errors), max_x, len(errors)

    for seed in range(3):
        err, _, steps = compare(brax_reset(jax.random.PRNGKey(seed)), lambda: rng.uniform(-0.6, 0.6))
        assert steps > 5 and err < 1e-4, (seed, steps, err)
    bs = brax_reset(jax.random.PRNGKey(0))
    bs = bs.replace(pipeline_state=brax_init(jnp.array([0.9, 0.0]), jnp.array([1.0, 0.0])))
    err, max_x, _ = compare(bs, lambda: 3.0)
    assert max_x > 1.0, "the cart should press into its joint limit"
    assert err < 1e-4, err


def _roll(env, key, actions):
    """(true core states, observations) of one episode under fixed `actions`, from reset(key)."""
    state = env.reset(key)
    step = jax.jit(env.step)
    cores, observations = [state.core], [state.obs]
    for t, a in enumerate(actions):
        state, out = step(jax.random.PRNGKey(100 + t), state, a)
        cores.append(state.core)
        observations.append(state.obs)
    return cores, np.array(observations)


def test_a_longer_pole_falls_later():
    """Always pushing right from the same start, the pole falls later when it is longer (a
    slower pendulum) and sooner when it is shorter; its mass barely matters (gymnax's
    cartpole: the MJX models take the same knobs and are checked against it above)."""
    def steps_to_fall(**kw):
        env = envs.make("cartpole", **kw)
        state, step = env.reset(jax.random.PRNGKey(3)), jax.jit(env.step)
        for t in range(500):
            state, out = step(jax.random.PRNGKey(t), state, jnp.int32(1))
            if bool(out.done):
                return t + 1

    assert steps_to_fall(pole_length_scale=2.0) > steps_to_fall() > steps_to_fall(pole_length_scale=0.5)


def test_observation_noise_is_on_what_the_agent_sees_only():
    """Same key: the noisy env's true states are the noiseless env's, step for step; its
    observations are those plus noise of the requested standard deviation."""
    clean, noisy = envs.make("cartpole"), envs.make("cartpole", obs_noise=0.1)
    actions = [jnp.int32(t % 2) for t in range(20)]
    clean_cores, clean_obs = _roll(clean, jax.random.PRNGKey(0), actions)
    noisy_cores, noisy_obs = _roll(noisy, jax.random.PRNGKey(0), actions)
    for c, n in zip(clean_cores, noisy_cores):
        jax.tree.map(np.testing.assert_array_equal, c, n[0])
    diff = noisy_obs - clean_obs
    assert 0.07 < diff.std() < 0.13 and np.abs(diff).min() > 0


def _echo_env(num_actions):
    """A stub env whose observation is the action it was given (to see the action noise)."""
    return envs.Env(name="echo", obs_size=1, action_size=1, num_actions=num_actions, action_low=-3.0,
                    action_high=3.0, max_episode_steps=1000, core_reset=lambda key: (jnp.zeros(()), jnp.zeros(1)),
                    core_step=lambda core, action: (core, jnp.reshape(action, (1,)).astype(jnp.float32), 0.0, False))


def test_action_noise():
    """Continuous: Gaussian, std = action_noise x half the range, clipped to the bounds.
    Discrete: with probability action_noise the action is uniformly random."""
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)

    def seen(env, action):
        state = jax.vmap(env.reset)(keys)
        return np.asarray(jax.vmap(env.step)(keys, state, action)[0].obs[:, 0])

    seen_actions = seen(envs.with_noise(_echo_env(None), action_noise=0.1), jnp.full((4000, 1), 1.0))
    assert abs(seen_actions.std() - 0.3) < 0.02 and abs(seen_actions.mean() - 1.0) < 0.02
    clipped = seen(envs.with_noise(_echo_env(None), action_noise=1.0), jnp.full((4000, 1), 3.0))
    assert clipped.max() == 3.0 and 0.45 < (clipped == 3.0).mean() < 0.55
    picked = seen(envs.with_noise(_echo_env(4), action_noise=0.4), jnp.zeros(4000, jnp.int32))
    assert abs((picked != 0).mean() - 0.4 * 3 / 4) < 0.03  # a random action is 0 a quarter of the time
    assert set(np.unique(picked)) == {0, 1, 2, 3}


@pytest.mark.parametrize("kw, match", [({"pole_mass_scale": 0.0}, "pole_mass_scale=0.0: must be > 0"),
                                       ({"pole_length_scale": -1.0}, "pole_length_scale=-1.0"),
                                       ({"obs_noise": -0.1}, "obs_noise=-0.1: must be >= 0"),
                                       ({"action_noise": 1.5}, "action_noise=1.5: on the discrete cartpole")])
def test_bad_perturbation_names_the_key(kw, match):
    with pytest.raises(ValueError, match=match):
        envs.make("cartpole", **kw)
