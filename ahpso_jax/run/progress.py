"""Progress display and per-iteration wall-clock: fed between the chunk program's calls (the CLI) or by `train`'s host callback."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from tqdm.auto import tqdm


class Progress:
    """Callable for `make_train(progress=...)`: a tqdm bar and iteration timestamps.

    The bar counts the trainer's segments (PPO iterations, or AHPSO-PPO cycles),
    refreshes at most once a second (so a log file gets a line every few
    seconds, not per iteration) and shows env steps/s (all of them, the swarm's
    real ones included) and the mean return, across seeds, of the training episodes that
    ended in the latest iteration.

    A watchdog thread (host side only: the compiled loop is untouched) prints
    one line on stderr when no report has come for `stall_after_s` seconds, or
    for 10x the longest gap between reports so far if that is longer, and
    again each time the silence doubles. A run that stops reporting is then
    visible as such, whether the bar is on or off.
    """

    def __init__(self, enabled: bool = True, stall_after_s: float = 120.0, stream=None):
        self.enabled = enabled
        self.stall_after_s = stall_after_s
        self.stream = stream
        self.num_iterations = 0
        self.times = np.zeros(0)
        self.start = None
        self._bar = None
        self._last_return = np.nan
        self._last_report = None  # (perf_counter time, segment) of the latest report
        self._longest_gap = 0.0
        self._stop = threading.Event()
        self._watchdog = None

    def begin(self, num_segments: int, unit: str = "it", done: int = 0, elapsed: float = 0.0) -> None:
        """Start the clock; a resumed run starts at segment `done`, `elapsed` seconds in."""
        self.num_iterations = num_segments
        self.times = np.full(num_segments, np.nan)
        self.start = time.perf_counter() - elapsed
        self._last_report = (time.perf_counter(), done - 1)
        if self.enabled:
            self._bar = tqdm(total=num_segments, initial=done, unit=unit, file=self._stream(), mininterval=1.0,
                             dynamic_ncols=True, desc="train")
        self._stop.clear()
        self._watchdog = threading.Thread(target=self._watch, name="progress-watchdog", daemon=True)
        self._watchdog.start()

    def _stream(self):
        return self.stream if self.stream is not None else sys.stderr

    def _watch(self) -> None:
        warned_at = 0.0
        while not self._stop.wait(min(5.0, max(self.stall_after_s / 4, 0.01))):
            since, segment = self._last_report
            silent = time.perf_counter() - since
            limit = max(self.stall_after_s, 10.0 * self._longest_gap, 2.0 * warned_at)
            if silent >= limit:
                warned_at = silent
                print(f"warning: no training progress for {silent:.0f} s (last report: segment {segment + 1} of "
                      f"{self.num_iterations}). If the process uses no CPU, it is stuck; please report it with "
                      f"the command line.", file=self._stream(), flush=True)
            elif silent < warned_at:  # a report came: start over
                warned_at = 0.0

    def __call__(self, iteration, return_mean, env_steps=np.nan) -> None:
        """A report from the compiled loop: segment index, mean return, real env steps so far (all seeds)."""
        i = int(iteration)
        now = time.perf_counter()
        self.times[i] = now - self.start
        self._longest_gap = max(self._longest_gap, now - self._last_report[0])
        self._last_report = (now, i)
        returns = np.asarray(return_mean)
        if np.isfinite(returns).any():
            self._last_return = float(np.nanmean(returns))
        if self._bar is not None:
            self._bar.n = i + 1
            elapsed = max(now - self.start, 1e-9)
            self._bar.set_postfix_str(
                f"steps/s={float(env_steps) / elapsed:,.0f} return={self._last_return:.1f}",
                refresh=False)
            self._bar.update(0)

    def end(self) -> None:
        self._stop.set()
        if self._watchdog is not None:
            self._watchdog.join()
        if self._bar is not None:
            self._bar.n = self.num_iterations
            self._bar.refresh()
            self._bar.close()

    def wall_times(self) -> np.ndarray:
        """Seconds since `begin` at which each iteration finished.

        Measured at the iterations that reported; linearly interpolated between
        them (a run reports 16 to 256 times: `training.make_train`).
        """
        seen = np.flatnonzero(np.isfinite(self.times))
        if len(seen) == 0:
            return self.times
        x = np.concatenate([[-1], seen])
        y = np.concatenate([[0.0], self.times[seen]])
        return np.interp(np.arange(self.num_iterations), x, y)
