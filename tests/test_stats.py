"""IQM and its bootstrap CI (rliable)."""

import numpy as np

from ahpso_jax import stats


def test_iqm_is_the_mean_of_the_middle_half():
    scores = np.array([0.0, 1, 2, 3, 4, 5, 6, 1000])  # one wild seed moves the mean, not the IQM
    assert stats.iqm(scores) == 3.5
    curves = np.stack([scores, 2 * scores], axis=1)  # [seeds, points]
    np.testing.assert_array_equal(stats.iqm(curves), [3.5, 7.0])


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


def test_mean_ci_covers_the_true_mean_about_95_percent_of_the_time():
    """Coverage on a known distribution: 16 seeds from N(0, 1), 200 experiments."""
    rng = np.random.default_rng(1)
    hits = [lo <= 0.0 <= hi for lo, hi in
            (stats.interval(rng.normal(size=16), stats.mean, reps=500, seed=i)[1:] for i in range(200))]
    assert 0.85 <= np.mean(hits) <= 0.99, np.mean(hits)
