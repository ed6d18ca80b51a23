"""The statistics of the reproduction's verdicts: paired tests, the interval of a paired mean
difference, and Holm's correction across a family of verdicts.

A verdict compares two controllers' runs paired by seed. Its effect is the mean paired difference
(reported relative to the first controller's mean) with a two-sided t interval; its test the paired
t-test (the Wilcoxon signed-rank p beside it). Across the family of every verdict a reproduction
states, the p-values are adjusted by Holm's step-down method, which keeps the probability of any
false verdict in the family below the level without assuming the tests independent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

__all__ = ["paired_tests", "mean_interval", "holm"]

Array = NDArray[np.float64]


def paired_tests(a: Array, b: Array) -> tuple[float, float]:
    """(Wilcoxon signed-rank p, paired-t p) of ``b`` against ``a`` (two-sided); NaN where the test
    has nothing to test (fewer than two pairs, no difference, a constant difference)."""
    d = np.asarray(b, float) - np.asarray(a, float)
    wil = stats.wilcoxon(d).pvalue if len(d) > 1 and np.any(d != 0) else float("nan")
    tp = stats.ttest_rel(b, a).pvalue if len(d) > 1 and np.any(d != d[0]) else float("nan")
    return float(wil), float(tp)


def mean_interval(d: ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """The two-sided ``level`` t interval of the mean of ``d`` (mean ± t_{(1+level)/2, n-1} s/sqrt(n));
    (NaN, NaN) for fewer than two values."""
    x = np.asarray(d, float)
    if len(x) < 2:
        return float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + level / 2, len(x) - 1)) * float(x.std(ddof=1)) / np.sqrt(len(x))
    return float(x.mean() - half), float(x.mean() + half)


def holm(p: ArrayLike) -> Array:
    """Holm's step-down adjusted p-values of a family: with the m finite p sorted ascending,
    p_(j) becomes max over k <= j of min(1, (m - k + 1) p_(k)); NaN entries stay NaN and do not
    count in m. A verdict is kept where its adjusted p is below the level."""
    x = np.asarray(p, float)
    out = np.full(x.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(x))
    m = len(finite)
    if not m:
        return out
    order = finite[np.argsort(x[finite], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * x[order])
    out[order] = np.maximum.accumulate(scaled)
    return out
