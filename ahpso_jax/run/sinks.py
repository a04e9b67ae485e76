"""Where each call of the chunk program reports: the sinks `train._train` hands every call's new
rows to, as Brax's trainers hand their metrics to a `progress_fn`.

A sink has `write(chunk)` and `close()`. The loop in `train._train` runs the calls, checkpoints
and checks; everything a user watches or reads while the run goes (the progress bar,
metrics.csv, TensorBoard's event files) is a sink, so a new one is a class here and a line there.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run.progress import Progress


class Chunk(NamedTuple):
    """One call's report: `metrics` / `shared` ([iterations, rows] arrays, the run so far), of
    which iterations [first, last) are new; `segments_done` after the call; `seconds` it took."""

    metrics: dict
    shared: dict
    first: int
    last: int
    segments_done: int
    seconds: float

    def env_steps(self) -> float:
        """Real env steps of all rows in this call."""
        before = self.shared["env_steps"][self.first - 1] if self.first else 0
        return float(np.sum(self.shared["env_steps"][self.last - 1] - before))


class ProgressSink:
    """The progress bar (and its stall watchdog): the latest return and the env steps so far."""

    def __init__(self, progress: Progress):
        self.progress = progress

    def write(self, c: Chunk) -> None:
        self.progress(c.segments_done - 1, c.metrics["return_mean"][c.last - 1],
                      float(c.shared["env_steps"][c.last - 1].sum()))

    def close(self) -> None:
        self.progress.end()  # stops the watchdog thread too


class CsvSink:
    """metrics.csv: the new rows appended (one per iteration and row)."""

    def __init__(self, path: Path, seeds: list[int], swept: dict):
        self.path, self.seeds, self.swept = path, seeds, swept

    def write(self, c: Chunk) -> None:
        run_dir_lib.write_metrics_csv(self.path, c.metrics, self.seeds, c.shared, c.first, c.last, swept=self.swept)

    def close(self) -> None:
        pass


class TensorBoardSink:
    """TensorBoard's event files (`logger=tensorboard`), written and flushed at each call."""

    def __init__(self, run_dir: Path, first_iteration: int):
        from ahpso_jax.run.live_log import TensorBoardLog

        self.log = TensorBoardLog(run_dir, first_iteration)

    def write(self, c: Chunk) -> None:
        self.log.write(c.metrics, c.shared, c.first, c.last, c.env_steps() / max(c.seconds, 1e-9))

    def close(self) -> None:
        self.log.close()
