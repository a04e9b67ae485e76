"""The run machinery around the compiled program: what the CLI writes and watches.

- `run_dir`: claiming the run directory, the INCOMPLETE marker, metrics.csv,
  summary.json, the plot, params.msgpack;
- `history`: the host's copy of the per-iteration metrics, chunk by chunk;
- `checkpoint`: orbax checkpoints of the whole training state, checked on resume;
- `live_log`: TensorBoard event files;
- `progress`: the progress bar and the stall watchdog.

Nothing here imports the algorithms.
"""
