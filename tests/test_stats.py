"""IQM and its bootstrap CI (rliable)."""

import numpy as np
import pytest

from ahpso_jax import stats


def test_iqm_is_the_mean_of_the_middle_half():
    scores = np.array([0.0, 1, 2, 3, 4, 5, 6, 1000])  # one wild seed moves the mean, not the IQM
    assert stats.iqm(scores) == 3.5
    curves = np.stack([scores, 2 * scores], axis=1)  # [seeds, points]
    np.testing.assert_array_equal(stats.iqm(curves), [3.5, 7.0])


def test_iqm_and_the_improvement_are_scipys_and_rliables_to_the_bit():
    """The fast forms the bootstraps call: scipy's trim_mean and rliable's Mann-Whitney count, on
    ties, integer-valued returns and every seed count from 1 to 20 (with a NaN, iqm is scipy's)."""
    from rliable import metrics
    from scipy.stats import trim_mean

    rng = np.random.default_rng(0)
    for n in range(1, 21):
        for draw in (rng.normal(size=(n, 7)), rng.integers(0, 4, size=(n, 7)).astype(float)):
            assert stats.iqm(draw).tobytes() == trim_mean(draw, 0.25, axis=0).tobytes()
            assert stats.iqm(draw[:, 0]).tobytes() == np.float64(trim_mean(draw[:, 0], 0.25)).tobytes()
            x, y = draw[:, :1], draw[rng.permutation(n)][:, 1:2]
            for a, b in ((x, y), (x, x), (y, x)):
                assert stats._improvement(a, b) == metrics.probability_of_improvement(a, b)
    draw[0, 3] = np.nan
    assert stats.iqm(draw).tobytes() == trim_mean(draw, 0.25, axis=0).tobytes()


def test_the_blocked_bootstrap_is_rliables_own_call_to_the_bit():
    """`stats.interval` draws and reduces its replicates in blocks; rliable's
    `get_interval_estimates` (percentile) calls the statistic once a replicate: the same point,
    low and high, bit for bit, for the IQM and the mean, every seed count from 1 to 20, scalars
    and curves, ties and integer returns, and blocks cut mid-run."""
    from rliable import library as rly

    def rliables(scores, aggregate, reps, seed):
        x = np.asarray(scores, float)
        with stats._seeded(seed):
            point, ci = rly.get_interval_estimates({"x": x.reshape(x.shape[0], 1, -1)},
                                                   lambda s: aggregate(s.reshape(s.shape[0], -1)), reps=reps)
        return point["x"].reshape(x.shape[1:]), ci["x"][0].reshape(x.shape[1:]), ci["x"][1].reshape(x.shape[1:])

    rng = np.random.default_rng(0)
    for n in range(1, 21):
        for shape in ((n,), (n, 7)):
            for draw in (rng.normal(size=shape), rng.integers(0, 4, size=shape).astype(float)):
                for aggregate in (stats.iqm, stats.mean):
                    got, want = stats.interval(draw, aggregate, reps=101, seed=n), rliables(draw, aggregate, 101, n)
                    assert [np.asarray(v).tobytes() for v in got] == [np.asarray(v).tobytes() for v in want]
    draw = rng.normal(size=(16, 3))
    small = stats._BLOCK
    try:
        stats._BLOCK = 16 * 3 * 7  # blocks of 7 replicates: the stream continues across blocks
        assert [v.tobytes() for v in stats.iqm_ci(draw, reps=101)] == [v.tobytes() for v in rliables(draw, stats.iqm, 101, 0)]
    finally:
        stats._BLOCK = small


@pytest.mark.slow
def test_ci_brackets_the_iqm_and_is_reproducible():
    rng = np.random.default_rng(0)
    scores = rng.normal(100, 10, size=16)
    point, lo, hi = stats.iqm_ci(scores, reps=2000)
    assert lo < point < hi and point == stats.iqm(scores)
    assert hi - lo < 20  # about 2 x 1.96 x sd / sqrt(16) = 9.8 for a mean; an IQM is a little wider
    np.random.seed(7)
    before = np.random.get_state()[1].copy()
    assert stats.iqm_ci(scores, reps=2000) == (point, lo, hi)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # the caller's global RNG is left as it was
    assert stats.iqm_ci(scores, reps=2000, seed=1) != (point, lo, hi)
    # curves: a pointwise CI; a curve shifted by 10 for every seed has its IQM shifted by exactly 10
    curves = np.stack([scores, scores + 10], axis=1)
    p2, lo2, hi2 = stats.iqm_ci(curves, reps=2000)
    np.testing.assert_allclose(p2[1] - p2[0], 10.0, atol=1e-9)
    assert (lo2 < p2).all() and (p2 < hi2).all()
    # all seeds equal: a zero-width interval
    assert stats.iqm_ci(np.full(8, 500.0), reps=200) == (500.0, 500.0, 500.0)


def test_probability_of_improvement():
    low, high = np.arange(8.0), np.arange(8.0) + 100
    assert stats.probability_of_improvement(high, low, reps=200) == (1.0, 1.0, 1.0)
    assert stats.probability_of_improvement(low, high, reps=200) == (0.0, 0.0, 0.0)
    same = stats.probability_of_improvement(low, low, reps=500)
    assert same[0] == 0.5 and same[1] <= 0.5 <= same[2]


@pytest.mark.slow
def test_mean_ci_covers_the_true_mean_about_95_percent_of_the_time():
    """Coverage on a known distribution: 16 seeds from N(0, 1), 200 experiments."""
    rng = np.random.default_rng(1)
    hits = [lo <= 0.0 <= hi for lo, hi in
            (stats.interval(rng.normal(size=16), stats.mean, reps=500, seed=i)[1:] for i in range(200))]
    assert 0.85 <= np.mean(hits) <= 0.99, np.mean(hits)


def test_first_sustained_waits_for_the_return_to_stay():
    # seed 0 touches 10 at iteration 1, falls, then holds from 4; seed 1 holds only at the very end
    curve = np.array([[0, 0], [10, 0], [3, 0], [np.nan, 0], [10, 0], [11, 0], [12, 10], [10, 10]], float)
    curve[3, 0] = 3.0  # a NaN counts as below (fill NaNs first where that is meant)
    np.testing.assert_array_equal(stats.first_sustained(curve, 10, 1), [1, 6])
    np.testing.assert_array_equal(stats.first_sustained(curve, 10, 3), [4, -1])  # 2 iterations left: not held
    np.testing.assert_array_equal(stats.first_sustained(curve, 10, 2), [4, 6])
    np.testing.assert_array_equal(stats.first_sustained(curve, 10, 9), [-1, -1])  # longer than the run


def test_return_at_budget_and_per_step_area():
    curve = np.array([[1.0, 1.0], [2.0, np.nan], [3.0, 5.0], [4.0, 5.0]])
    steps = np.array([[10, 100], [20, 200], [30, 300], [40, 400]], float)
    # budget 25: seed 0's iterations within it are the first two (mean 1.5 over window 2); seed 1's first
    # iteration spent 100 > 25 steps: no number
    np.testing.assert_array_equal(stats.return_at_budget(curve, steps, 25, window=2), [1.5, np.nan])
    np.testing.assert_array_equal(stats.return_at_budget(curve, steps, 40, window=1), [4.0, np.nan])  # seed 1 ended at 400 >= 40
    np.testing.assert_array_equal(stats.return_at_budget(curve, steps, 300, window=2), [np.nan, 5.0])  # seed 0 ended at 40
    # area per step over [0, 30]: (10 * 1 + 10 * 2 + 10 * 3) / 30 = 2; seed 1 [0, 300]: its NaN iteration
    # (no episode ended) is missing, not 0: (100 * 1 + 100 * 5) / 200
    np.testing.assert_allclose(stats.mean_return_per_step(curve, steps, 30)[0], 2.0)
    np.testing.assert_allclose(stats.mean_return_per_step(curve, steps, 300)[1], 3.0)
    assert np.isnan(stats.mean_return_per_step(curve, steps, 45)[0])  # seed 0's run ended at 40
    # negative returns: a run that has finished nothing yet is not credited with 0 (the mean would be -6.7)
    late = np.array([[np.nan], [-10.0], [-10.0]])
    np.testing.assert_allclose(stats.mean_return_per_step(late, np.array([[10.0], [20.0], [30.0]]), 30), [-10.0])
    assert np.isnan(stats.mean_return_per_step(np.full((2, 1), np.nan), np.array([[10.0], [20.0]]), 20)[0])


def test_paired_improvement_pairs_seeds():
    x = np.array([1.0, 2, 3, 4, 5, 6, 7, 8])
    y = x - 0.5  # every seed of X beats its own seed of Y, though the two sets overlap almost wholly
    point, lo, hi, n = stats.paired_improvement(x, y, reps=500)
    assert (point, lo, hi, n) == (1.0, 1.0, 1.0, 8)
    assert stats.probability_of_improvement(x, y, reps=200)[0] < 0.6  # unpaired, the same numbers look even
    tied = stats.paired_improvement(x, x, reps=200)
    assert tied[:3] == (0.5, 0.5, 0.5)
    half = stats.paired_improvement(x, np.where(np.arange(8) % 2 == 0, x + 1, x - 1), reps=2000)
    assert half[0] == 0.5 and half[1] < 0.5 < half[2]
    y_nan = y.copy()
    y_nan[0] = np.nan
    assert stats.paired_improvement(x, y_nan, reps=100)[3] == 7  # a seed without a number on either side drops out


def test_after_first_solve_counts_only_what_follows_each_seeds_first_solve():
    curve = np.array([[400, 100], [500, 200], [300, 300], [440, 500], [500, np.nan], [430, 500]], float)
    # seed 0: solved at iteration 1; after it 300, 440, 500, 430: three below 450, the longest run 2, lowest 300
    # seed 1: solved at iteration 3; after it NaN (no episode ended: not a fall) and 500
    out = stats.after_first_solve(curve, 500, 450)
    np.testing.assert_allclose(out["share_below"], [0.75, 0.0])
    np.testing.assert_array_equal(out["longest_dip"], [2, 0])
    np.testing.assert_array_equal(out["lowest"], [300, 500])
    np.testing.assert_array_equal(out["fell"], [1, 0])
    never = stats.after_first_solve(np.array([[100.0], [499.0]]), 500, 450)
    assert np.isnan(never["share_below"][0]) and np.isnan(never["fell"][0])


def test_evaluations_are_the_rows_every_seed_was_evaluated_at():
    nan = np.nan
    curve = np.array([[nan, nan], [1.0, 2.0], [nan, nan], [3.0, nan], [5.0, 6.0]])  # [iterations, seeds]
    np.testing.assert_array_equal(stats.evaluations(curve), [[1.0, 2.0], [5.0, 6.0]])
    assert stats.evaluations(np.full((3, 2), nan)).shape == (0, 2)
