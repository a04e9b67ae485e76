"""Seeds sharded over host CPU devices against the same seeds on one device.

    python experiments/lab/bench_seed_sharding.py

XLA runs one CPU program on one thread here (one seed on one core is as fast
as on two), so 8 vmapped seeds on one device use one of the cores. The CLI
splits the CPU into one host device per core (`ahpso_jax/host_devices.py`)
and `training.seed_keys` shards the seed axis over them: still one compiled
SPMD program, each shard on its own core. Measures, in one run, PureJaxRL's
CartPole config: 1 seed, 8 seeds placed on one device, 8 seeds as the CLI
shards them. Saves experiments/results/bench_seed_sharding.md.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_md  # noqa: E402

import time

from ahpso_jax import host_devices

host_devices.split_cpu()  # before JAX starts: one host device per core, for the sharded seeds

from ahpso_jax.training import compiler_options  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from ahpso_jax import config, training  # noqa: E402
from bench_ppo import PUREJAXRL_CARTPOLE  # noqa: E402


def timed(num_seeds: int, shard: bool) -> tuple[float, np.ndarray]:
    cfg = config.load(["algo=ppo", "env=cartpole", f"num_seeds={num_seeds}", "progress=false"] + PUREJAXRL_CARTPOLE)
    trainer = training.make_train(cfg)
    keys = training.seed_keys(cfg)  # sharded over the devices, as the CLI runs them
    if not shard:
        keys = jax.device_put(keys, jax.devices()[0])
    compiled = jax.jit(trainer.train).lower(keys).compile(compiler_options())
    jax.block_until_ready(compiled(keys))
    t0 = time.perf_counter()
    final = jax.block_until_ready(compiled(keys))[2]
    return time.perf_counter() - t0, np.asarray(final).mean(axis=1)


def main():
    s = stamp()  # the code as it is when the run starts
    one, _ = timed(1, False)
    eight, final_one_device = timed(8, False)
    sharded, final_sharded = timed(8, True)
    n = len(jax.devices())
    lines = [f"# 8 seeds of PureJaxRL's CartPole config (5e5 steps each), {n} host devices", "",
             "| run | train s | / 1 seed | final return per seed |", "|---|---|---|---|",
             f"| 1 seed | {one:.2f} | 1.00 | |",
             f"| 8 seeds, one device | {eight:.2f} | {eight / one:.2f} | {', '.join(f'{x:.0f}' for x in final_one_device)} |",
             f"| 8 seeds, sharded over {n} devices | {sharded:.2f} | {sharded / one:.2f} | "
             f"{', '.join(f'{x:.0f}' for x in final_sharded)} |"]
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "bench_seed_sharding.md", md, s)


if __name__ == "__main__":
    main()
