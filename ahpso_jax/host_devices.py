"""How the CPU runs our one program: one XLA host device per core for sharded seeds, and one
worker thread when the program runs unsharded.

Sharded seeds. With one host device per core, `training.seed_keys` shards the seed axis over
them and the same single compiled program runs each shard on its own core (8 vmapped seeds on
one device left the second core idle: 5.8x one seed's wall-clock; sharded, 2.7x;
`experiments/lab/bench_seed_sharding.py`).

One thread when unsharded. XLA:CPU runs a program's independent operations (the actor's and
the critic's, say) side by side on its intra-op thread pool. At our sizes (matmuls of 128 x 64)
handing each one to another core costs more than it saves (`experiments/lab/bench_cpu_threads.py`,
its results in docs/performance.md). The pool's size is read from `PJRT_NPROC` when JAX creates its CPU
backend. So a run whose rows (seeds x sweep settings) no device count above one divides gets
one device and `PJRT_NPROC=1`; the sharded runs keep the whole pool, which measured no slower.

Both settings only take effect before JAX creates its CPU backend, so the CLI calls
`split_cpu(rows)` once it has read its config, and the benchmarks and the tests call
`split_cpu()` at import, before any array exists. In a process where JAX is already running
they change nothing. A user's own `--xla_force_host_platform_device_count` wins, and with it
the thread count is left alone; so does a user's own `PJRT_NPROC` or `NPROC`.
"""

from __future__ import annotations

import os

FLAG = "--xla_force_host_platform_device_count"
THREADS = ("PJRT_NPROC", "NPROC")  # XLA:CPU reads the first one set as its intra-op pool size


def cores() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def devices_for(rows: int) -> int:
    """The host devices `rows` seed rows are sharded over: the most, up to one per core, that divide
    them evenly (the rule `training.seed_mesh` applies to the devices it finds)."""
    return max(d for d in range(1, cores() + 1) if rows % d == 0)


def split_cpu(rows: int | None = None) -> None:
    """Set the host device count (and, for one device, the thread count) before JAX starts.

    `rows`: the seed rows of the run about to compile; None (unknown) gives one device per core.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG in flags:
        return
    devices = cores() if rows is None else devices_for(rows)
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}={devices}".strip()
    if devices == 1 and not any(name in os.environ for name in THREADS):
        os.environ["PJRT_NPROC"] = "1"
