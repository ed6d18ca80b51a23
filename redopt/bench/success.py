"""Success over families of problems (e.g. MotionBenchMaker's): the rate at which each resolver
setting succeeds (the ``success`` score, redopt.metrics) per scene family, with 95 % Wilson score
intervals, its failure causes, exact McNemar tests of success paired by problem against the
setting that succeeds most often, AMSIP and step time on the problems both solved, and a figure of
success rate against step time. The report (redopt.bench.report) adds it for results whose
scenarios have a family."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pandas as pd
from scipy import stats

from ..plot import pyplot, save_figure

__all__ = ["wilson", "mcnemar", "success_table", "paired_success", "success_lines", "success_figure"]

Z95 = 1.959963984540054
"""The standard normal quantile of a two-sided 95 % interval."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (low, high) of a proportion of ``k`` successes in ``n`` trials
    (``(nan, nan)`` for n = 0)."""
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value of paired binary outcomes: ``only_a`` pairs where only A
    succeeded, ``only_b`` where only B did (1.0 when no pair differs)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    return float(stats.binomtest(min(only_a, only_b), n, 0.5).pvalue)


def _rows(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (family, scenario, label, seed) with a family, and its success (0/1)."""
    d = df[df["family"].fillna("") != ""].copy() if "family" in df else df.iloc[0:0]
    d["success"] = pd.to_numeric(d.get("success"), errors="coerce").fillna(0).astype(int)
    return d


def success_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per family (and "all") and label: problems, successes, rate with its Wilson interval, the
    failure causes (count each) and the median step time [us] of the runs."""
    d = _rows(df)
    out = []
    groups = [(f, g) for f, g in d.groupby("family", sort=True)] + ([("all", d)] if d["family"].nunique() > 1 else [])
    for family, g in groups:
        for label, x in g.groupby("label", sort=True):
            n, k = len(x), int(x["success"].sum())
            low, high = wilson(k, n)
            causes = x.loc[x["success"] == 0, "failure_cause"].fillna("").replace("", "unknown").value_counts()
            out.append(
                {
                    "family": family,
                    "label": label,
                    "problems": n,
                    "succeeded": k,
                    "success [%]": f"{100 * k / n:.1f} ({100 * low:.1f}-{100 * high:.1f})",
                    "failures": ", ".join(f"{c} {v}" for c, v in causes.sort_index().items()) or "-",
                    "step median [us]": float(x["step_time_median_s"].median() * 1e6)
                    if "step_time_median_s" in x
                    else float("nan"),
                }
            )
    return pd.DataFrame(out)


def paired_success(df: pd.DataFrame) -> pd.DataFrame:
    """Over all families: the label that succeeds most often against each other label, paired by
    problem (scenario and seed): pairs where only one succeeded, the exact McNemar p-value, and on
    the problems both solved the median AMSIP and step time of each."""
    d = _rows(df)
    if d.empty:
        return pd.DataFrame()
    key = ["scenario", "seed"]
    rates = d.groupby("label")["success"].mean().sort_values(ascending=False)
    best = str(rates.index[0])
    b = d[d["label"] == best].set_index(key)
    out = []
    for label in rates.index[1:]:
        o = d[d["label"] == label].set_index(key)
        both = b.index.intersection(o.index)
        if not len(both):
            continue
        sb, so = b.loc[both, "success"], o.loc[both, "success"]
        only_best, only_other = int(((sb == 1) & (so == 0)).sum()), int(((sb == 0) & (so == 1)).sum())
        solved = both[(sb == 1).to_numpy() & (so == 1).to_numpy()]
        row = {
            "best": best,
            "other": label,
            "problems": len(both),
            f"only {best}": only_best,
            "only other": only_other,
            "McNemar p": mcnemar(only_best, only_other),
            "both solved": len(solved),
        }
        for name, col, scale in (("AMSIP", "amsip_mean", 1.0), ("step [us]", "step_time_median_s", 1e6)):
            if len(solved) and col in b:
                row[f"{name} best / other"] = (
                    f"{b.loc[solved, col].median() * scale:.4g} / {o.loc[solved, col].median() * scale:.4g}"
                )
        out.append(row)
    return pd.DataFrame(out)


def success_figure(df: pd.DataFrame, figs: Path) -> str | None:
    """Success rate (all families, with its Wilson interval) against median step time, one point
    per label; the file name, or None without families."""
    d = _rows(df)
    if d.empty:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.6), constrained_layout=True)
    for i, (label, x) in enumerate(d.groupby("label", sort=True)):
        n, k = len(x), int(x["success"].sum())
        low, high = wilson(k, n)
        t = float(x["step_time_median_s"].median() * 1e6) if "step_time_median_s" in x else float("nan")
        rate = 100 * k / n
        ax.errorbar(
            t,
            rate,
            yerr=[[max(0.0, rate - 100 * low)], [max(0.0, 100 * high - rate)]],  # round-off at 0 % and 100 %
            fmt="o",
            color=f"C{i % 10}",
            capsize=3,
            label=label,
        )
    ax.set(
        xscale="log",
        xlabel="median compute time per step [us]",
        ylabel="success [%] (95 % Wilson interval)",
        ylim=(-2, 102),
        title=f"success over {d['scenario'].nunique()} problems of {d['family'].nunique()} families",
    )
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    name = "success_time.png"
    save_figure(fig, figs / name, figs.parent)  # the results folder is the root: figures/ is checked too
    return name


def success_lines(df: pd.DataFrame, figs: Path, render: Callable[[pd.DataFrame], str]) -> list[str]:
    """The report's section on success (empty without families); ``render``: the report's Markdown
    table of a frame."""
    d = _rows(df)
    if d.empty:
        return []
    lines = [
        "## Success by family",
        "",
        "A run succeeds when it finishes the path with no collision step, no joint clipped at its limit, the hand "
        "within 5 mm of its target at every step and 1 mm RMS (a pose task: 0.05 rad), and no failure "
        "(docs/metrics.md, success). Rates with 95 % Wilson score intervals; failures by their first cause.",
        "",
        render(success_table(df)),
        "",
    ]
    paired = paired_success(df)
    if len(paired):
        lines += [
            "Paired by problem: the setting that succeeds most often against each other one (exact McNemar test; "
            "AMSIP and step time: medians over the problems both solved)",
            "",
            render(paired),
            "",
        ]
    name = success_figure(df, figs)
    if name:
        lines += [f"![success rate against step time](figures/{name})", ""]
    return lines
