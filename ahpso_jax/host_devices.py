"""One XLA host device per CPU core, so that sharded seeds run in parallel.

XLA runs a CPU program on one thread here: one seed is as fast pinned to one
core as on two, and 8 vmapped seeds left the second core idle (5.8x one
seed's wall-clock). With one host device per core, `training.seed_keys`
shards the seed axis over them and the same single compiled program runs
each shard on its own core (2.7x; `experiments/bench_seed_sharding.py`).

The flag only takes effect before JAX creates its CPU backend, so the CLI,
the benchmarks and the tests call `split_cpu()` at import, before any array
exists. In a process where JAX is already running it changes nothing: there
is one CPU device and the seeds stay unsharded. A user's own
`--xla_force_host_platform_device_count` wins.
"""

from __future__ import annotations

import os

FLAG = "--xla_force_host_platform_device_count"


def cores() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def split_cpu() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {FLAG}={cores()}".strip()
