"""Progress display and per-iteration wall-clock, fed by a host callback."""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm.auto import tqdm


class Progress:
    """Callable for `make_train(progress=...)`: a tqdm bar and iteration timestamps.

    The bar counts the trainer's segments (PPO iterations, or AHPSO-PPO cycles),
    refreshes at most once a second (so a log file gets a line every few
    seconds, not per iteration) and shows env steps/s (all of them, the swarm's
    included) and the mean return, across seeds, of the training episodes that
    ended in the latest iteration.
    """

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.num_iterations = 0
        self.times = np.zeros(0)
        self.start = None
        self._bar = None
        self._last_return = np.nan

    def begin(self, num_segments: int, env_steps_per_segment: int, unit: str = "it") -> None:
        """Start the clock; `env_steps_per_segment` counts every seed's steps (PPO's and the swarm's)."""
        self.num_iterations = num_segments
        self.steps_per_iteration = env_steps_per_segment
        self.times = np.full(num_segments, np.nan)
        self.start = time.perf_counter()
        if self.enabled:
            self._bar = tqdm(total=num_segments, unit=unit, file=sys.stderr, mininterval=1.0,
                             dynamic_ncols=True, desc="train")

    def __call__(self, iteration, return_mean) -> None:
        i = int(iteration)
        now = time.perf_counter()
        self.times[i] = now - self.start
        returns = np.asarray(return_mean)
        if np.isfinite(returns).any():
            self._last_return = float(np.nanmean(returns))
        if self._bar is not None:
            self._bar.n = i + 1
            elapsed = max(now - self.start, 1e-9)
            self._bar.set_postfix_str(
                f"steps/s={(i + 1) * self.steps_per_iteration / elapsed:,.0f} return={self._last_return:.1f}",
                refresh=False)
            self._bar.update(0)

    def end(self) -> None:
        if self._bar is not None:
            self._bar.n = self.num_iterations
            self._bar.refresh()
            self._bar.close()

    def wall_times(self) -> np.ndarray:
        """Seconds since `begin` at which each iteration finished.

        Measured at the iterations that reported; linearly interpolated between
        them (reports come every `iterations // 256` iterations at most).
        """
        seen = np.flatnonzero(np.isfinite(self.times))
        if len(seen) == 0:
            return self.times
        x = np.concatenate([[-1], seen])
        y = np.concatenate([[0.0], self.times[seen]])
        return np.interp(np.arange(self.num_iterations), x, y)
