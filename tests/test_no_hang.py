"""Regression: 4+ vmapped seeds with a 64x64 layer hung for good (jaxlib 0.10's batched QR; see
`networks.orthogonal`). AHPSO-PPO (its init holds PPO's) and DDPG x an actor of one and two hidden layers x 1, 3, 4 and 8 seeds,
each algo's runs in subprocesses under a timeout, so a hang fails instead of stalling CI.

The CPU is set up as the CLI sets it for the seed count (`host_devices.split_cpu(rows)`): 1 and 3
seeds run on one device with a one-thread XLA pool (where a batched LAPACK call that blocked the
only pool thread would hang for good), 4 and 8 seeds sharded over one device per core.

The hang was in the program's initialisation (the seeds' orthogonal QRs): every combination runs
the trainer's `init` program (params, optimiser, envs, for all seeds at once, sharded as the CLI
shards them). (Training all 24 as whole programs cost 24 compiles, ~7 minutes of CPU a suite, for
the same init code; 8 seeds sharded training as a whole program is test_seed_invariance's.)
"""

import os
import subprocess
import sys
import textwrap

import pytest

from ahpso_jax import host_devices
from conftest import ROOT

SEEDS = (1, 3, 4, 8)
ACTORS = ("[64]", "[64,64]")
# one AHPSO-PPO cycle of 1 iteration and a 2-iteration swarm phase: its init holds all of
# PPO's (the same actor, critic and optimiser), so PPO needs no run of its own; DDPG's networks differ
BUDGET = {
    "ahpso_ppo": ["total_timesteps=512", "swarm.interval=1", "swarm.iterations=2", "swarm.num_particles=4"],
    "ddpg": ["total_timesteps=1024", "ddpg.warmup_steps=512", "ddpg.num_envs=16", "ddpg.batch_size=16"],
}


@pytest.mark.parametrize("algo", sorted(BUDGET))
@pytest.mark.slow
def test_no_hang_across_seeds_and_depths(algo, tmp_path):
    runs = [[f"algo={algo}", "env=cartpole", f"num_seeds={n}", f"network.actor_hidden={actor}",
             f"network.critic_hidden={actor}", f"ddpg.actor_hidden={actor}", "ppo.num_envs=16", "ppo.num_steps=32",
             "eval_episodes=1", "max_episode_steps=50", "progress=false", *BUDGET[algo]]
            for actor in ACTORS for n in SEEDS]
    for rows, group in ((1, [r for r in runs if r[2] in ("num_seeds=1", "num_seeds=3")]),
                        (8, [r for r in runs if r[2] in ("num_seeds=4", "num_seeds=8")])):
        out = _run_driver(algo, rows, group)
        assert out.count("init done") == len(group), out


def _run_driver(algo, rows, runs):
    """The init programs of `runs` in one subprocess whose CPU is set up as the CLI's would be for
    `rows` seed rows; its stdout."""
    driver = textwrap.dedent(f"""
        from ahpso_jax import host_devices
        host_devices.split_cpu({rows})
        import jax, numpy as np
        from ahpso_jax import config, training
        assert len(jax.devices()) == host_devices.devices_for({rows}), jax.devices()
        for args in {runs!r}:
            cfg = config.load(args)
            trainer = training.make_train(cfg)
            carry = jax.block_until_ready(jax.jit(trainer.init)(training.seed_keys(cfg)))
            assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(trainer.params_of(carry.state)))
            print("init done", args[2], args[3], flush=True)
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",) + host_devices.THREADS}
    try:
        result = subprocess.run([sys.executable, "-c", driver], cwd=ROOT, capture_output=True, text=True,
                                timeout=480, env=env)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"{algo}, {rows} rows: hung; finished before the hang:\n{err.stdout}")
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout
