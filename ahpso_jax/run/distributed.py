"""One run over several processes (and hosts): JAX's own multi-controller model.

Every process runs the same CLI command with its own `distributed.process_id`;
`initialize` calls `jax.distributed.initialize` before any JAX computation, and
from then on `jax.devices()` lists the devices of all processes. The seed (row)
axis is sharded over one global mesh of them (`training.seed_mesh`), so each
process computes its own shard of the one compiled program, and the progress
sums cross processes through XLA's collectives (gloo on CPU). What leaves the
program (each chunk's metrics, the params, the final returns, the carry for a
checkpoint) is gathered onto every process (`gather`), so all of them take the
same decisions (a NaN stops all; a Ctrl-C on process 0 stops all after the
chunk); process 0 alone writes the run directory and its checkpoints, and on
resume reads the checkpoint and hands it to the others (`broadcast`), so the
other hosts need no shared filesystem.

Launch (the coordinator is process 0's host and a free port; the same command
on every host, each with its own id):

    python -m ahpso_jax.train num_seeds=16 distributed.coordinator=host0:1234 \\
        distributed.num_processes=2 distributed.process_id=0      # on host0
    ... distributed.process_id=1                                  # on host1

Under Slurm or Open MPI `distributed.coordinator=auto` lets JAX find all three.
On one host, give each process its share of the cores, e.g.
`XLA_FLAGS=--xla_force_host_platform_device_count=1` for two processes on two
cores (otherwise each splits the whole CPU, `host_devices.py`).
"""

from __future__ import annotations

import jax
import numpy as np


def initialize(distributed_cfg) -> None:
    """Join the processes of a multi-process run (no-op for one process, or if already joined)."""
    d = distributed_cfg
    if jax.distributed.is_initialized() or (d.coordinator is None and d.num_processes == 1):
        return
    if d.coordinator == "auto":
        jax.distributed.initialize()
    else:
        jax.distributed.initialize(d.coordinator, d.num_processes, d.process_id)


def multi_process() -> bool:
    return jax.process_count() > 1


def is_main() -> bool:
    """Process 0: the one that writes files and prints the result."""
    return jax.process_index() == 0


def gather(tree):
    """The whole of each (sharded) array as NumPy, on every process."""
    if not multi_process():
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def broadcast(tree):
    """Process 0's NumPy values on every process (the other processes' inputs only give the shapes)."""
    if not multi_process():
        return tree
    from jax.experimental import multihost_utils

    return jax.tree.map(np.asarray, multihost_utils.broadcast_one_to_all(tree))
