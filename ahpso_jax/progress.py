"""Progress display and per-iteration wall-clock, fed by a host callback."""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm.auto import tqdm


class Progress:
    """Callable for `make_train(progress=...)`: a tqdm bar and iteration timestamps.

    The bar refreshes at most once a second (so a log file gets a line every
    few seconds, not per iteration) and shows env steps/s and the mean return,
    across seeds, of the episodes that ended in the latest iteration.
    """

    def __init__(self, num_iterations: int, steps_per_iteration: int, num_seeds: int, enabled: bool = True):
        self.steps_per_iteration = steps_per_iteration * num_seeds
        self.num_iterations = num_iterations
        self.times = np.full(num_iterations, np.nan)
        self.start = None
        self.enabled = enabled
        self._bar = None
        self._last_return = np.nan

    def begin(self) -> None:
        self.start = time.perf_counter()
        if self.enabled:
            self._bar = tqdm(total=self.num_iterations, unit="it", file=sys.stderr, mininterval=1.0,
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
