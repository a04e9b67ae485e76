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

Fast: the IQM and the probability of improvement are computed here with NumPy
alone, the same operations as scipy's `trim_mean` and rliable's Mann-Whitney
count without scipy's per-call wrappers (~100x faster a call); and `interval`
draws rliable's resamples for a block of replicates at once and reduces them
together, where rliable calls the statistic once a replicate (a 16-seed IQM CI:
~4 ms against ~340 ms). `tests/test_stats.py` checks all three bit for bit
against scipy and rliable.

Reproducible: rliable 1.2.0 draws its resamples from NumPy's global RNG
(`StratifiedBootstrap.update_indices` calls `np.random.choice`) whatever
`random_state` says, so `iqm_ci` seeds that RNG for the call and restores its
state afterwards. rliable is a core dependency: a sweep's summary uses it.
"""

from __future__ import annotations

import numpy as np

REPS = 5000  # bootstrap replicates; the CI bounds move by < 1% of the IQM between seeds of the bootstrap


def iqm(scores) -> np.ndarray:
    """IQM over the leading (seed) axis; any trailing shape (e.g. [seeds, iterations] -> [iterations]).
    `scipy.stats.trim_mean(scores, 0.25, axis=0)` to the bit: without a NaN, its own partition and
    mean over the last axis; with one (rare: scipy then goes column by column), scipy itself."""
    x = np.asarray(scores, float)
    if x.shape[0] == 0 or np.isnan(x).any():
        from scipy.stats import trim_mean

        return trim_mean(x, proportiontocut=0.25, axis=0)
    x = np.moveaxis(x, 0, -1)
    low = int(0.25 * x.shape[-1])
    high = x.shape[-1] - low
    return np.mean(np.partition(x, (low, high - 1), axis=-1)[..., low:high], axis=-1)


def mean(scores) -> np.ndarray:
    return np.mean(np.asarray(scores, float), axis=0)


CONFIDENCE = 0.95
_BLOCK = 4_000_000  # resampled values a block of replicates holds at most (32 MB)


def interval(scores, aggregate=iqm, reps: int = REPS, seed: int = 0):
    """(aggregate, CI low, CI high) over the seed axis 0 of `scores` ([seeds] or [seeds, points]).

    rliable's `get_interval_estimates(..., method="percentile")` to the bit, with the replicates
    computed in blocks instead of one Python call each: rliable's `StratifiedBootstrap` draws each
    replicate's seed indices with `np.random.choice(n, (n, 1, points))`, which is
    `np.random.randint(0, n, (n, 1, points))` and takes the same stream drawn for many replicates at
    once; `aggregate` reduces each replicate over its seed axis as it does there; arch's percentile
    interval is `np.percentile` of each point's replicates at 100 (1 - size) / 2 and 100 (1 + size) / 2
    (`tests/test_stats.py` checks every value against rliable's own call).
    """
    x = np.asarray(scores, float)
    n = x.shape[0]
    flat = x.reshape(n, -1)  # rliable's (runs, tasks, points) with one task
    points = flat.shape[1]
    estimates = np.empty((reps, points))
    block = max(1, _BLOCK // max(1, n * points))
    with _seeded(seed):
        for start in range(0, reps, block):
            m = min(block, reps - start)
            rows = np.random.randint(0, n, size=(m, n, 1, points))[:, :, 0, :]  # [replicate, seed, point]
            estimates[start:start + m] = _of_replicates(aggregate, flat[rows, np.arange(points)])
    alpha = (1.0 - CONFIDENCE) / 2
    low, high = np.percentile(estimates, [100 * alpha, 100 * (1.0 - alpha)], axis=0)
    shape = x.shape[1:]
    return aggregate(flat).reshape(shape), low.reshape(shape), high.reshape(shape)


def _of_replicates(aggregate, resampled) -> np.ndarray:
    """`aggregate` of each replicate [replicate, seed, point] -> [replicate, point]. `iqm` and `mean`
    reduce the seed axis 0 of any trailing shape, so the replicates go through in one call: the
    same operations on each replicate, on the same memory layout as `aggregate(resampled[r])`. With
    a NaN (iqm then hands over to scipy) or another aggregate: one call a replicate."""
    if aggregate in (iqm, mean) and not np.isnan(resampled).any():
        return aggregate(np.moveaxis(resampled, 1, 0))
    return np.stack([aggregate(r) for r in resampled])


def iqm_ci(scores, reps: int = REPS, seed: int = 0):
    """(IQM, CI low, CI high) over the seed axis 0 of `scores` ([seeds] or [seeds, points])."""
    return interval(scores, iqm, reps, seed)


def probability_of_improvement(x, y, reps: int = REPS, seed: int = 0):
    """P(a seed of X scores higher than a seed of Y) (Mann-Whitney; ties count half), with its CI:
    (point, low, high) for per-seed scores `x` [n] and `y` [m]."""
    from rliable import library as rly

    x, y = (np.asarray(a, float).reshape(-1, 1) for a in (x, y))
    with _seeded(seed):
        point, ci = rly.get_interval_estimates({"x>y": [x, y]}, lambda a, b: np.array([_improvement(a, b)]), reps=reps)
    return float(point["x>y"][0]), float(ci["x>y"][0, 0]), float(ci["x>y"][1, 0])


def _improvement(x, y) -> float:
    """rliable's `metrics.probability_of_improvement` for one task (`x` [n, 1], `y` [m, 1]): the
    Mann-Whitney U of X over Y (pairs where x > y, ties counting half) over n * m, counted pair by
    pair instead of through scipy's ranks (the same half-integer, so the same float)."""
    x, y = x[:, 0], y[:, 0]
    if np.array_equal(x, y):
        return 0.5
    wins = np.count_nonzero(x[:, None] > y[None, :]) + 0.5 * np.count_nonzero(x[:, None] == y[None, :])
    return wins / (len(x) * len(y))


class _seeded:
    """NumPy's global RNG seeded for a block and restored after it (rliable draws from it)."""

    def __init__(self, seed: int):
        self.seed = seed

    def __enter__(self):
        self.saved = np.random.get_state()
        np.random.seed(self.seed)

    def __exit__(self, *exc):
        np.random.set_state(self.saved)


# Robust learning-speed metrics. Curves are [iterations, seeds] (a column per seed, NaN where an
# iteration ended no episode: forward-fill them first, `run_dir.forward_fill`), with the real env
# steps so far [iterations, seeds] beside them. A first noisy crossing of a threshold flatters a
# jumpy learner, so the time to a threshold counts only once the return *stays* there.


def first_sustained(curve, threshold: float, window: int) -> np.ndarray:
    """Per seed, the first iteration index i whose return is at or above `threshold` at every one
    of iterations i .. i + window - 1, all inside the run; -1 if there is none. `window=1` is the
    first crossing."""
    x = np.asarray(curve, float)
    if window < 1:
        raise ValueError(f"window={window} must be >= 1")
    above = np.nan_to_num(x, nan=-np.inf) >= threshold
    n = x.shape[0]
    out = np.full(x.shape[1], -1)
    if n < window:
        return out
    # run[i] = how many of iterations i .. i + window - 1 are above: a sliding sum
    counts = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), above]), axis=0)
    held = (counts[window:] - counts[:-window]) == window  # [n - window + 1, seeds]
    return np.where(held.any(axis=0), held.argmax(axis=0), -1)


def after_first_solve(curve, solved: float, below: float) -> dict:
    """Does a seed hold a task once it has solved it? Per seed, over the iterations after its first
    one at or above `solved` (the task's maximum, say): `share_below`, the share of them whose
    return is below `below`; `longest_dip`, the most of them in a row below it; `lowest`, the
    lowest return among them. NaN for a seed that never solved (or solved on its last iteration);
    `fell` is 1 where any later iteration was below `below`, else 0 (NaN likewise)."""
    x = np.asarray(curve, float)
    seeds = x.shape[1]
    out = {k: np.full(seeds, np.nan) for k in ("share_below", "longest_dip", "lowest", "fell")}
    first = first_sustained(x, solved, 1)
    for s in range(seeds):
        if first[s] < 0 or first[s] == x.shape[0] - 1:
            continue
        later = x[first[s] + 1:, s]
        dip = np.nan_to_num(later, nan=np.inf) < below  # NaN (no episode ended) is not a fall
        runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], dip.astype(int), [0]]))))[::2]
        out["share_below"][s] = dip.mean()
        out["longest_dip"][s] = runs.max() if len(runs) else 0
        out["lowest"][s] = np.nanmin(later)
        out["fell"][s] = float(dip.any())
    return out


def evaluations(curve) -> np.ndarray:
    """The rows of an evaluation curve [iterations, seeds] (NaN between evaluations) at which every
    seed was evaluated (`eval_every`'s iterations and the last): [evaluations, seeds]."""
    x = np.asarray(curve, float)
    return x[np.isfinite(x).all(axis=1)]


def return_at_budget(curve, env_steps, budget: float, window: int = 5) -> np.ndarray:
    """Per seed, the mean return of the last `window` iterations that ended within `budget` real env
    steps; NaN for a seed whose run ended before the budget (it has no number there) or whose
    first iteration already spent more."""
    x, steps = np.asarray(curve, float), np.asarray(env_steps, float)
    out = np.full(x.shape[1], np.nan)
    for s in range(x.shape[1]):
        within = np.flatnonzero(steps[:, s] <= budget)
        if len(within) and steps[-1, s] >= budget:
            out[s] = np.nanmean(x[within[-window:], s]) if np.isfinite(x[within[-window:], s]).any() else np.nan
    return out


def mean_return_per_step(curve, env_steps, budget: float) -> np.ndarray:
    """Per seed, the area under the return curve over real env steps [0, budget], divided by the
    steps it covers: the return averaged over every env step spent (each iteration's return
    weighted by the steps it took). An iteration with no return (NaN: no episode has finished
    yet) is missing, not 0, so its steps are left out of both sums; a 0 would flatter a run on a
    task whose returns are negative. NaN for a seed whose run ended before the budget or that has
    no return within it."""
    x, steps = np.asarray(curve, float), np.asarray(env_steps, float)
    out = np.full(x.shape[1], np.nan)
    for s in range(x.shape[1]):
        if steps[-1, s] < budget:
            continue
        ends = np.minimum(steps[:, s], budget)
        spans = np.diff(np.concatenate([[0.0], ends]))
        known = np.isfinite(x[:, s]) & (spans > 0)
        if known.any():
            out[s] = float((spans[known] * x[known, s]).sum() / spans[known].sum())
    return out


def paired_improvement(x, y, reps: int = REPS, seed: int = 0):
    """Paired across shared seeds: the share of seeds where X scores higher than Y on the same
    seed (ties count half), with a 95% percentile-bootstrap CI over seeds (pairs resampled
    together). Seeds where either is NaN are dropped. Returns (point, low, high, pairs used)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape:
        raise ValueError(f"paired scores need the same seeds: shapes {x.shape} and {y.shape}")
    keep = np.isfinite(x) & np.isfinite(y)
    wins = (x[keep] > y[keep]) + 0.5 * (x[keep] == y[keep])
    if not len(wins):
        return np.nan, np.nan, np.nan, 0
    rng = np.random.default_rng(seed)
    boot = wins[rng.integers(0, len(wins), size=(reps, len(wins)))].mean(axis=1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return float(wins.mean()), float(low), float(high), int(len(wins))
