"""A seed is a seed: with `deterministic_batching`, seed k of any run is seed k run alone, bit for
bit, whatever runs beside it and on however many devices (experiments/seed_invariance.py runs the
whole matrix: 1, 3, 4, 8, 16 seeds on 1, 2 and 4 devices)."""

import functools
import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from ahpso_jax import config, training
from conftest import OPT_LEVEL_FLAG

TINY = {"ppo": ["total_timesteps=4096"],
        "ahpso_ppo": ["total_timesteps=4096", "swarm.num_particles=4", "swarm.iterations=2"],
        "ddpg": ["total_timesteps=2048", "ddpg.warmup_steps=512"]}


def _trainer(algo, num_seeds, mode="true"):
    cfg = config.load([f"algo={algo}", "env=cartpole", f"num_seeds={num_seeds}", "progress=false",
                       f"deterministic_batching={mode}", "eval_episodes=2", "max_episode_steps=100"] + TINY[algo])
    return training.make_train(cfg), cfg


def _per_seed(trainer, out):
    """[seeds] of (metrics columns, params leaves, final returns) as numpy."""
    state, metrics, final = jax.tree.map(np.asarray, out)
    params = jax.tree.leaves(trainer.params_of(state))
    return [({k: v[:, s] for k, v in metrics.items()}, [p[s] for p in params], final[s]) for s in range(len(final))]


@functools.lru_cache(maxsize=None)
def _solo_runs(algo, seeds):
    """Seeds 0..seeds-1 each alone: one compiled program called with each seed's key (cached: the
    tests below share them)."""
    trainer, cfg = _trainer(algo, 1)
    train = jax.jit(trainer.train)
    keys = jax.vmap(jax.random.PRNGKey)(np.arange(seeds))  # as training.seed_keys draws them
    return [_per_seed(trainer, train(keys[s:s + 1]))[0] for s in range(seeds)]


def _assert_same(a, b, what):
    for k in a[0]:
        np.testing.assert_array_equal(a[0][k], b[0][k], err_msg=f"{what}: metric {k}")
    for x, y in zip(a[1], b[1]):
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: params")
    np.testing.assert_array_equal(a[2], b[2], err_msg=f"{what}: final return")


@pytest.mark.parametrize("algo, seed_counts", [("ppo", (3, 4)), ("ahpso_ppo", (4,)), ("ddpg", (4,))])
@pytest.mark.slow
def test_each_seed_of_a_batch_is_its_solo_run(algo, seed_counts):
    """3 seeds (one device: 3 do not split over 2) and 4 (two devices, 2 each) against each seed alone."""
    solo = _solo_runs(algo, 8)
    for num_seeds in seed_counts:
        trainer, cfg = _trainer(algo, num_seeds)
        for s, got in enumerate(_per_seed(trainer, jax.jit(trainer.train)(training.seed_keys(cfg)))):
            _assert_same(got, solo[s], f"{algo}, seed {s} of {num_seeds}")


WORKER = """
import json, sys, jax, numpy as np
sys.path.insert(0, {tests!r})
from test_seed_invariance import _trainer, _per_seed
from ahpso_jax import training
trainer, cfg = _trainer("ppo", 8)
runs = _per_seed(trainer, jax.jit(trainer.train)(training.seed_keys(cfg)))
print(json.dumps([len(jax.devices()), [[r[0]["policy_loss"].tolist(), r[2].tolist(), float(r[1][0].sum())]
                                      for r in runs]]))
"""


@pytest.mark.parametrize("devices", [1, 4])
@pytest.mark.slow
def test_eight_seeds_on_one_or_four_devices_are_their_solo_runs(devices):
    solo = _solo_runs("ppo", 8)
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices} {OPT_LEVEL_FLAG}"}
    result = subprocess.run([sys.executable, "-c", WORKER.format(tests=os.path.dirname(__file__))], env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    n, runs = json.loads(result.stdout.strip().splitlines()[-1])
    assert n == devices
    for s, (loss, final, param_sum) in enumerate(runs):
        np.testing.assert_array_equal(np.float32(loss), solo[s][0]["policy_loss"], err_msg=f"seed {s}")
        np.testing.assert_array_equal(np.float32(final), solo[s][2], err_msg=f"seed {s}")
        assert np.float32(param_sum) == solo[s][1][0].sum(), s
