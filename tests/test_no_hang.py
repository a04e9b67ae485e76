"""Regression: 4+ vmapped seeds with a 64x64 layer hung for good (jaxlib 0.10's batched QR; see
`networks.orthogonal`).

The cause is checked where it lives, with no compile: no algorithm's `init` program (params,
optimiser, envs, for 8 seeds at once) makes a LAPACK call on a batch of matrices, for an actor of
one and two hidden layers. Each call there takes one matrix (`sequential_vmap`), which jaxlib runs
inline on the calling thread.

The symptom is checked once where it showed, in subprocesses under a timeout (so a hang fails
instead of stalling CI), with the CPU set up as the CLI sets it for the seed count
(`host_devices.split_cpu(rows)`): 3 seeds on one device with a one-thread XLA pool (where a
batched LAPACK call that blocked the only pool thread would hang for good), and 8 seeds sharded
over one device per core, each with the 64x64 layer, on AHPSO-PPO (its init holds PPO's: the
same actor, critic and optimiser). 8 seeds training as a whole program is test_seed_invariance's.
"""

import os
import re
import subprocess
import sys
import textwrap

import jax
import pytest

from ahpso_jax import config, host_devices, training
from conftest import OPT_LEVEL_FLAG, ROOT

ACTORS = ("[64]", "[64,64]")
BUDGET = {  # the smallest run of each algorithm: the init program does not depend on the budget
    "ppo": ["total_timesteps=512"],
    "ahpso_ppo": ["total_timesteps=512", "swarm.interval=1", "swarm.iterations=2", "swarm.num_particles=4"],
    "ddpg": ["total_timesteps=1024", "ddpg.warmup_steps=512", "ddpg.num_envs=16", "ddpg.batch_size=16"],
}


def overrides(algo: str, seeds: int, actor: str) -> list[str]:
    return [f"algo={algo}", "env=cartpole", f"num_seeds={seeds}", f"network.actor_hidden={actor}",
            f"network.critic_hidden={actor}", f"ddpg.actor_hidden={actor}", "ppo.num_envs=16", "ppo.num_steps=32",
            "eval_episodes=1", "max_episode_steps=50", "progress=false", *BUDGET[algo]]


# a LAPACK custom call in StableHLO text, and the operand types it takes
LAPACK_CALL = re.compile(r"stablehlo\.custom_call @(lapack_\w+)\([^)]*\)[^\n]*?: \(([^)]*)\)")


@pytest.mark.parametrize("actor", ACTORS)
@pytest.mark.parametrize("algo", sorted(BUDGET))
def test_no_init_program_makes_a_batched_lapack_call(algo, actor):
    cfg = config.load(overrides(algo, 8, actor))
    trainer = training.make_train(cfg)
    text = jax.jit(trainer.init).lower(training.seed_keys(cfg)).as_text()
    calls = LAPACK_CALL.findall(text)
    batched = [(name, types) for name, types in calls
               for t in re.findall(r"tensor<([^>]*)>", types) if t.count("x") > 2]  # rank 3+: a batch of matrices
    assert not batched, batched
    if algo != "ddpg":  # PPO's orthogonal init QRs each matrix: the check above looked at real calls
        assert any(name.startswith("lapack_sgeqrf") for name, _ in calls), sorted({name for name, _ in calls})


@pytest.mark.parametrize("rows, seeds", [(1, 3), (8, 8)])
@pytest.mark.slow
def test_no_hang_where_it_hung(rows, seeds):
    args = overrides("ahpso_ppo", seeds, "[64,64]")
    driver = textwrap.dedent(f"""
        from ahpso_jax import host_devices
        host_devices.split_cpu({rows})
        import jax, numpy as np
        from ahpso_jax import config, training
        assert len(jax.devices()) == host_devices.devices_for({rows}), jax.devices()
        cfg = config.load({args!r})
        trainer = training.make_train(cfg)
        carry = jax.block_until_ready(jax.jit(trainer.init)(training.seed_keys(cfg)))
        assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(trainer.params_of(carry.state)))
        print("init done", flush=True)
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",) + host_devices.THREADS}
    env["XLA_FLAGS"] = OPT_LEVEL_FLAG  # the driver sets the device count for its rows, as the CLI does
    try:
        result = subprocess.run([sys.executable, "-c", driver], cwd=ROOT, capture_output=True, text=True,
                                timeout=300, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{seeds} seeds on the CPU set up for {rows} rows: hung")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "init done" in result.stdout
