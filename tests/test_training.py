"""One program per run: determinism, tracing once, seeds as a vmapped axis."""

import jax
import numpy as np
import pytest

from ahpso_jax import config, training

TINY = ["algo=ppo", "env=cartpole", "total_timesteps=2048", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2"]


def run_tiny(*overrides):
    cfg = config.load(TINY + list(overrides))
    trainer = training.make_train(cfg)
    train = jax.jit(trainer.train)
    keys = training.seed_keys(cfg)
    out = jax.tree.map(np.asarray, train(keys))
    out2 = jax.tree.map(np.asarray, train(keys))  # a second call must not retrace
    return trainer, out, out2


def test_same_seed_same_metrics_different_seed_different():
    _, (_, m_a, r_a), again = run_tiny("seed=3")
    _, (_, m_b, r_b), _ = run_tiny("seed=3")
    _, (_, m_c, _), _ = run_tiny("seed=4")
    for k in m_a:
        np.testing.assert_array_equal(m_a[k], m_b[k], err_msg=k)
        np.testing.assert_array_equal(m_a[k], again[1][k], err_msg=k)
    np.testing.assert_array_equal(r_a, r_b)
    assert not np.allclose(m_a["policy_loss"], m_c["policy_loss"])


def test_traced_once_and_four_seeds_are_one_program():
    trainer, (state, metrics, final), _ = run_tiny("num_seeds=4", "seed=0")
    assert len(trainer.traces) == 1
    keys = training.seed_keys(config.load(TINY + ["num_seeds=4"]))
    if len(jax.devices()) > 1:  # conftest gives one host device per core, as the CLI does
        assert len(keys.sharding.device_set) > 1  # the 4 seeds are spread over devices
    assert metrics["return_mean"].shape == (trainer.num_iterations, 4)
    assert final.shape == (4, 2)
    # seed 2 of the batch is the same run as seed 2 alone (up to float reassociation in batched matmuls)
    _, (_, alone, _), _ = run_tiny("num_seeds=1", "seed=2")
    np.testing.assert_allclose(metrics["policy_loss"][:, 2], alone["policy_loss"][:, 0], rtol=1e-4, atol=1e-6)
    # and the seeds differ from one another
    assert not np.allclose(metrics["policy_loss"][:, 0], metrics["policy_loss"][:, 1])


@pytest.mark.parametrize("name", ["cartpole_mjx", "inverted_pendulum"])
def test_mjx_envs_train_as_one_program(name):
    cfg = config.load(["algo=ppo", f"env={name}", "total_timesteps=1024", "ppo.num_envs=8", "ppo.num_steps=16",
                       "eval_episodes=2", "max_episode_steps=50", "num_seeds=2"])
    trainer = training.make_train(cfg)
    _, metrics, final = jax.jit(trainer.train)(training.seed_keys(cfg))
    assert len(trainer.traces) == 1
    assert np.isfinite(np.asarray(metrics["policy_loss"])).all()
    assert ((np.asarray(final) >= 0) & (np.asarray(final) <= 50)).all()
