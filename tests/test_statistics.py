"""redopt.paper.statistics: Holm's correction, the t interval of a mean, the paired tests."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from redopt.paper.statistics import holm, mean_interval, paired_tests


def _holm_rejects(p: np.ndarray, alpha: float) -> np.ndarray:
    """Holm's procedure as a loop (the textbook statement): reject in ascending order while
    p_(k) <= alpha / (m - k + 1), stop at the first that is not."""
    reject = np.zeros(len(p), bool)
    for k, i in enumerate(np.argsort(p, kind="stable")):
        if p[i] > alpha / (len(p) - k):
            break
        reject[i] = True
    return reject


def test_holm_on_a_hand_worked_family():
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> max so far 0.06
    assert np.allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])


def test_holm_rejects_what_the_sequential_procedure_rejects():
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = rng.uniform(0, 0.2, size=int(rng.integers(1, 30))) ** 2
        adj = holm(p)
        assert (adj >= p - 1e-15).all() and (adj <= 1).all()
        order = np.argsort(p, kind="stable")
        assert (np.diff(adj[order]) >= 0).all()  # monotone in p
        for alpha in (0.01, 0.05):
            assert np.array_equal(adj <= alpha, _holm_rejects(p, alpha))


def test_holm_keeps_nan_out_of_the_family():
    adj = holm([0.02, np.nan, 0.04])
    assert np.isnan(adj[1]) and np.allclose(adj[[0, 2]], [0.04, 0.04])  # m = 2, not 3
    assert np.isnan(holm([np.nan])).all() and holm([]).shape == (0,)


def test_mean_interval_is_scipys_t_interval():
    x = np.array([0.3, -0.1, 0.7, 0.2, 0.45, 0.05])
    lo, hi = mean_interval(x, 0.95)
    want = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert np.allclose((lo, hi), want)
    assert lo < x.mean() < hi
    narrow = mean_interval(x, 0.5)
    assert lo < narrow[0] < narrow[1] < hi
    assert all(np.isnan(mean_interval([1.0])))


def test_mean_interval_covers_the_mean_at_its_level():
    """Coverage over many normal samples of 15 (the reproduction's seed count): 95 % within
    the binomial spread of 4000 trials (3 sd is 1.0 %)."""
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(4000):
        lo, hi = mean_interval(rng.normal(2.0, 3.0, size=15))
        hits += lo <= 2.0 <= hi
    assert hits / 4000 == pytest.approx(0.95, abs=0.011)


def test_paired_tests_say_nan_where_there_is_nothing_to_test():
    a = np.array([1.0, 2.0, 3.0])
    assert all(np.isnan(paired_tests(a, a)))  # no difference at all
    wil, tp = paired_tests(a, a + 1.0)  # a constant difference: no spread for t
    assert np.isnan(tp) and wil == pytest.approx(stats.wilcoxon([1.0, 1.0, 1.0]).pvalue)
    assert all(np.isnan(paired_tests(a[:1], a[:1] + 1)))
    wil, tp = paired_tests(a, a + np.array([1.0, 1.2, 0.9]))
    assert 0 < tp < 0.05 and wil > tp  # three pairs: the signed-rank test cannot go below 0.25
