"""The host's copy of a run's per-iteration metrics, filled chunk by chunk.

The compiled chunks return metrics `[iterations of the chunk, seeds]`; `History`
keeps them in arrays for the whole run (NaN where not yet run), with the
wall-clock of each segment, and derives what the files show: cumulative real
env steps per seed (PPO's and the swarm's), the wall-clock of each iteration,
and the summary's totals. It is what a checkpoint stores besides the learner
state, so a resumed run's files equal an uninterrupted run's.
"""

from __future__ import annotations

import numpy as np

SWARM_STEPS = ("env_steps_swarm_phase", "env_steps_swarm_simulated_phase")  # per phase; summed to columns


class History:
    def __init__(self, num_iterations: int, num_segments: int, num_seeds: int, steps_per_iteration: int):
        self.num_iterations, self.num_segments, self.num_seeds = num_iterations, num_segments, num_seeds
        self.per_segment = num_iterations // num_segments
        self.steps_per_iteration = steps_per_iteration
        self.metrics: dict[str, np.ndarray] = {}
        self.segment_times = np.full(num_segments, np.nan)  # seconds of training when each segment ended
        self.segments_done = 0

    @property
    def iterations_done(self) -> int:
        return self.segments_done * self.per_segment

    def add(self, metrics: dict, segments: int) -> tuple[int, int]:
        """Store the next `segments` segments' metrics (`[>= their iterations, seeds]`; a padded
        chunk's extra rows are dropped); return the range of iterations they fill."""
        first, last = self.iterations_done, self.iterations_done + segments * self.per_segment
        for name, value in metrics.items():
            if name not in self.metrics:  # NaN (floats) or 0 (counts) where not yet run
                floating = np.issubdtype(value.dtype, np.floating)
                self.metrics[name] = np.full((self.num_iterations, self.num_seeds), np.nan if floating else 0,
                                             np.float64 if floating else np.int64)
            self.metrics[name][first:last] = value[: last - first]
        self.segments_done += segments
        return first, last

    def state(self) -> dict:
        """What a checkpoint stores (arrays only): copies, as orbax writes them in the background
        while the next chunk's rows are filled in."""
        return {"metrics": {k: v.copy() for k, v in self.metrics.items()}, "segment_times": self.segment_times.copy()}

    def load(self, state: dict, segments_done: int) -> None:
        self.metrics = {k: np.asarray(v) for k, v in state["metrics"].items()}
        self.segment_times = np.asarray(state["segment_times"], np.float64)
        self.segments_done = segments_done

    def record_times(self, times: np.ndarray) -> None:
        """Segment end times measured by the progress reports (NaN where none came)."""
        seen = np.isfinite(times)
        self.segment_times[seen] = times[seen]

    def elapsed(self) -> float:
        done = self.segment_times[: self.segments_done]
        return float(done[-1]) if len(done) and np.isfinite(done[-1]) else 0.0

    def columns(self) -> tuple[dict, dict]:
        """(metrics without the per-phase step counts, the shared cumulative columns), every
        array `[iterations done, seeds]` (wall-clock `[iterations done]`)."""
        n = self.iterations_done
        metrics = {k: v[:n] for k, v in self.metrics.items() if k not in SWARM_STEPS}
        steps_ppo = np.broadcast_to((np.arange(n)[:, None] + 1) * self.steps_per_iteration, (n, self.num_seeds))
        none = np.zeros((n, self.num_seeds), np.int64)
        # the swarm's steps differ by seed: episodes end when they end
        swarm, simulated = (np.cumsum(self.metrics[k][:n] if k in self.metrics else none, axis=0, dtype=np.int64)
                            for k in SWARM_STEPS)
        done = self.segments_done
        seen = np.flatnonzero(np.isfinite(self.segment_times[:done]))
        segment_times = np.interp(np.arange(done), np.concatenate([[-1], seen]),
                                  np.concatenate([[0.0], self.segment_times[seen]]))
        wall = np.interp((np.arange(n) + 1) / self.per_segment - 1, np.arange(-1, done),
                         np.concatenate([[0.0], segment_times]))  # linear within a segment
        shared = {"env_steps": steps_ppo + swarm, "env_steps_ppo": steps_ppo, "env_steps_swarm": swarm,
                  "env_steps_swarm_simulated": simulated, "wall_time_s": wall}
        return metrics, shared

    def first_non_finite(self, first: int, last: int, names) -> tuple[str, int, int] | None:
        """(metric, iteration, seed index) of the first NaN or inf among `names` in iterations
        [first, last); the returns count only where episodes ended (NaN means none did)."""
        for i in range(first, last):
            for name in names:
                if name not in self.metrics:
                    continue
                row = self.metrics[name][i]
                bad = ~np.isfinite(row)
                if name == "return_mean" and "episodes" in self.metrics:
                    bad &= self.metrics["episodes"][i] > 0
                if bad.any():
                    return name, i, int(np.flatnonzero(bad)[0])
        return None

    def first_divergence(self, first: int, last: int, names, factor: float):
        """(metric, iteration, seed index, value, scale) of the first loss among `names` in
        iterations [first, last) above `factor` times its seed's return scale squared: the largest
        |training return| so far (at least 1). A value loss is a squared error of targets no larger
        than the returns, so it stays within a few times that scale while the run learns."""
        if "return_mean" not in self.metrics:
            return None
        returns = np.abs(self.metrics["return_mean"][:last])
        scale = np.maximum(np.where(np.isfinite(returns), returns, 0.0).max(axis=0), 1.0) ** 2  # none ended: 1
        for i in range(first, last):
            for name in names:
                if name in self.metrics:
                    over = self.metrics[name][i] > factor * scale  # NaN compares False
                    if over.any():
                        s = int(np.flatnonzero(over)[0])
                        return name, i, s, float(self.metrics[name][i, s]), float(scale[s])
        return None
