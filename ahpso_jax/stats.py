"""Across-seed statistics: the interquartile mean (IQM) with a bootstrap confidence interval.

With a handful of seeds a mean is pulled around by one lucky or unlucky run
and a min-max band grows with the number of seeds. Following Agarwal et al.
(2021, "Deep RL at the edge of the statistical precipice"; their library
`rliable`), every claim across seeds in this project is the IQM (the mean of
the middle 50% of seeds, `scipy.stats.trim_mean(x, 0.25)`) with a 95%
percentile-bootstrap CI from rliable's stratified bootstrap over seeds.

Curves: the IQM and its CI at every point (PPO iteration). rliable's
bootstrap resamples the seeds of each point independently, so the band is a
pointwise (marginal) 95% CI, not a band for the whole curve.

Reproducible: rliable 1.2.0 draws its resamples from NumPy's global RNG
(`StratifiedBootstrap.update_indices` calls `np.random.choice`) whatever
`random_state` says, so `iqm_ci` seeds that RNG for the call and restores its
state afterwards. rliable is a core dependency: a sweep's summary uses it.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import trim_mean

REPS = 5000  # bootstrap replicates; the CI bounds move by < 1% of the IQM between seeds of the bootstrap


def iqm(scores) -> np.ndarray:
    """IQM over the leading (seed) axis; any trailing shape (e.g. [seeds, iterations] -> [iterations])."""
    return trim_mean(np.asarray(scores, float), proportiontocut=0.25, axis=0)


def mean(scores) -> np.ndarray:
    return np.mean(np.asarray(scores, float), axis=0)


def interval(scores, aggregate=iqm, reps: int = REPS, seed: int = 0):
    """(aggregate, CI low, CI high) over the seed axis 0 of `scores` ([seeds] or [seeds, points])."""
    from rliable import library as rly

    x = np.asarray(scores, float)
    runs = x.reshape(x.shape[0], 1, -1)  # rliable's (runs, tasks, points): one task
    with _seeded(seed):
        point, ci = rly.get_interval_estimates({"x": runs}, lambda s: aggregate(s.reshape(s.shape[0], -1)), reps=reps)
    shape = x.shape[1:]
    return point["x"].reshape(shape), ci["x"][0].reshape(shape), ci["x"][1].reshape(shape)


def iqm_ci(scores, reps: int = REPS, seed: int = 0):
    """(IQM, CI low, CI high) over the seed axis 0 of `scores` ([seeds] or [seeds, points])."""
    return interval(scores, iqm, reps, seed)


def probability_of_improvement(x, y, reps: int = REPS, seed: int = 0):
    """P(a seed of X scores higher than a seed of Y) (Mann-Whitney; ties count half), with its CI:
    (point, low, high) for per-seed scores `x` [n] and `y` [m]."""
    from rliable import library as rly
    from rliable import metrics

    x, y = (np.asarray(a, float).reshape(-1, 1) for a in (x, y))
    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x>y": [x, y]}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=reps)
    return float(point["x>y"][0]), float(ci["x>y"][0, 0]), float(ci["x>y"][1, 0])


class _seeded:
    """NumPy's global RNG seeded for a block and restored after it (rliable draws from it)."""

    def __init__(self, seed: int):
        self.seed = seed

    def __enter__(self):
        self.saved = np.random.get_state()
        np.random.seed(self.seed)

    def __exit__(self, *exc):
        np.random.set_state(self.saved)
