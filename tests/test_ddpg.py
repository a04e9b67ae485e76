"""DDPG: replay buffer, Polyak averaging, the critic target, determinism (its learning test is in test_learning.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import config, training
from ahpso_jax.algos import ddpg


@pytest.mark.slow
def test_buffer_insertion_wraps_and_sampling_sees_only_filled_slots():
    buf = ddpg.buffer_init(5, obs_size=2, action_size=1)
    add = lambda buf, start, n: ddpg.buffer_add(
        buf, jnp.full((n, 2), 1.0) * jnp.arange(start, start + n)[:, None], jnp.zeros((n, 1)),
        jnp.arange(start, start + n, dtype=jnp.float32), jnp.zeros((n, 2)), jnp.zeros(n))
    buf = add(buf, 1, 3)  # rewards 1, 2, 3 in slots 0..2
    assert int(buf.size) == 3 and int(buf.pos) == 3
    u = jax.random.uniform(jax.random.PRNGKey(0), (1000,))
    rewards = ddpg.buffer_sample(buf, u)[2]
    assert set(np.unique(np.asarray(rewards))) == {1.0, 2.0, 3.0}  # never an empty slot (reward 0)
    top = ddpg.buffer_sample(buf, jnp.array([0.0, 0.9999999]))[2]
    np.testing.assert_array_equal(top, [1.0, 3.0])  # the ends of [0, 1) map to the first and last filled slot
    buf = add(buf, 4, 4)  # rewards 4..7: slots 3, 4, then wrap to 0, 1
    np.testing.assert_array_equal(buf.reward, [6.0, 7.0, 3.0, 4.0, 5.0])
    assert int(buf.size) == 5 and int(buf.pos) == 2
    batched = jax.vmap(lambda u: ddpg.buffer_sample(buf, u))(jax.random.uniform(jax.random.PRNGKey(1), (3, 7)))
    assert batched[0].shape == (3, 7, 2) and batched[2].shape == (3, 7)
    bufs = jax.vmap(lambda _: ddpg.buffer_init(5, 2, 1))(jnp.arange(4))
    assert bufs.obs.shape == (4, 5, 2)


def test_polyak_against_hand_values():
    target = {"w": jnp.array([1.0, 2.0])}
    online = {"w": jnp.array([3.0, -2.0])}
    np.testing.assert_allclose(ddpg.polyak(target, online, 0.25)["w"], [1.5, 1.0])


def test_critic_target_stops_at_termination_and_bootstraps_through_truncation():
    reward, next_q = jnp.array([1.0, 1.0]), jnp.array([10.0, 10.0])
    terminated = jnp.array([1.0, 0.0])  # the second transition was truncated (time limit), not terminated
    np.testing.assert_allclose(ddpg.critic_targets(reward, terminated, next_q, 0.9), [1.0, 10.0])


TINY = ["algo=ddpg", "env=inverted_pendulum", "total_timesteps=1024", "ppo.num_envs=8", "ppo.num_steps=64",
        "ddpg.warmup_steps=256", "ddpg.batch_size=32", "eval_episodes=2", "max_episode_steps=50"]


@pytest.mark.slow
def test_same_seed_same_metrics():
    cfg = config.load(TINY + ["num_seeds=2", "env=cartpole"])  # cartpole: compiles in a fifth of the pendulum's time
    trainer = training.make_train(cfg)
    train = jax.jit(trainer.train)
    a = jax.tree.map(np.asarray, train(training.seed_keys(cfg))[1])
    b = jax.tree.map(np.asarray, jax.jit(training.make_train(cfg).train)(training.seed_keys(cfg))[1])
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert len(trainer.traces) == 1
    assert np.isfinite(a["critic_loss"][-1]).all()
    assert not np.array_equal(a["critic_loss"][:, 0], a["critic_loss"][:, 1])


def test_critic_target_ignores_a_non_finite_next_state_at_termination():
    from ahpso_jax.algos import ddpg

    reward = jnp.array([1.0, 1.0, 0.5])
    terminated = jnp.array([1.0, 0.0, 1.0])
    next_q = jnp.array([jnp.nan, 2.0, jnp.inf])  # Q'(s') of a non-finite s' where the episode ended
    y = np.asarray(ddpg.critic_targets(reward, terminated, next_q, 0.9))
    np.testing.assert_allclose(y, [1.0, 1.0 + 0.9 * 2.0, 0.5])
    finite = jnp.array([3.0, 2.0, -1.5])  # the same as the product form wherever values are finite
    np.testing.assert_array_equal(ddpg.critic_targets(reward, terminated, finite, 0.9),
                                  reward + 0.9 * (1.0 - terminated) * finite)


def _marked_env():
    """A fake env whose steps can be read back from the buffer: obs = (t, last action), reward = t,
    terminated when the action > 0.9, truncated at 3 steps; reset observations are (-1000, -1000)."""
    from ahpso_jax.envs.core import Env

    def core_reset(key):
        return jnp.float32(0.0), jnp.array([-1000.0, -1000.0])

    def core_step(t, action):
        t = t + 1.0
        return t, jnp.stack([t, action[0]]), t, action[0] > 0.9

    return Env("marked", 2, 1, None, -1.0, 1.0, 3, core_reset, core_step)


@pytest.mark.slow
def test_buffer_rows_hold_the_step_before_reset_and_terminated_not_done():
    """Fails if the update were fed the reset observation instead of final_obs, or done instead of
    terminated, or if a row's obs, action, reward and next obs came from different steps."""
    cfg = config.load(["algo=ddpg", "env=inverted_pendulum", "total_timesteps=512", "ppo.num_envs=8",
                       "ppo.num_steps=64", "ddpg.num_envs=8", "ddpg.warmup_steps=511", "ddpg.batch_size=8"])
    init, iteration = ddpg.make_ddpg(_marked_env(), cfg, 1)
    state, _ = jax.jit(iteration)(init(jax.random.PRNGKey(0)))
    b = jax.tree.map(np.asarray, state.buffer)
    n = int(b.size)
    obs, action, reward, next_obs, terminated = b.obs[:n], b.action[:n, 0], b.reward[:n], b.next_obs[:n], b.terminated[:n]
    first = obs[:, 0] == -1000.0  # rows whose obs is a reset observation
    assert first.any() and (~first).any()
    np.testing.assert_array_equal(next_obs[:, 0], np.where(first, 0.0, obs[:, 0]) + 1.0)  # final obs, never a reset
    np.testing.assert_array_equal(next_obs[:, 1], action)  # the action taken in this row's step
    np.testing.assert_array_equal(reward, next_obs[:, 0])
    np.testing.assert_array_equal(terminated, (action > 0.9).astype(np.float32))
    truncated = (next_obs[:, 0] == 3.0) & (action <= 0.9)
    assert truncated.any() and (terminated[truncated] == 0).all()  # time limits are not terminations


def test_output_layer_starts_symmetric():
    actor = ddpg.DDPGActor((64, 64), 1, False)
    out = actor.init(jax.random.PRNGKey(0), jnp.zeros(4))["params"]["out"]
    w = np.asarray(out["kernel"])
    assert np.abs(w).max() <= 3e-3 and (w < 0).mean() > 0.3 and (w > 0).mean() > 0.3


@pytest.mark.slow
def test_discrete_ddpg_trains_and_its_policy_loads(trained, tmp_path):
    summary = trained("algo=ddpg", "env=cartpole", "total_timesteps=2048", "ppo.num_envs=16", "ppo.num_steps=32",
                      "ddpg.warmup_steps=512", "eval_episodes=2", "ddpg.random_action_prob=0.1")
    assert summary["algo"] == "ddpg" and len(summary["final_return"]) == 1
    import ahpso_jax

    policy = ahpso_jax.load_policy(tmp_path / "run")
    action = policy(np.zeros(4))
    assert isinstance(action, int) and action in (0, 1)
