"""The report's tables from a results table: the main table (one row per scenario, resolver
setting and plant; its columns declared once in :data:`SUMMARY_COLUMNS`), the best clean resolver
per column, the step-time ratio to a reference, and the seed-paired comparisons (Wilcoxon
signed-rank) among the clean resolvers. A resolver is clean on a scene when every one of its runs
there is ``ok`` and collision-free; only clean resolvers are ranked."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

__all__ = [
    "SummaryColumn",
    "SUMMARY_COLUMNS",
    "COLUMN_DEFINITIONS",
    "summary_table",
    "paired_table",
    "best_lines",
    "step_time_ratio",
    "ratio_header",
    "clean_labels",
    "has_pose_task",
    "flag",
]


@dataclass(frozen=True)
class SummaryColumn:
    """One column of the report's main table, declared once: its ``header``; the results column
    (``metric``, docs/metrics.md) it aggregates over a row's ok runs, and how (``aggregate``:
    "mean_std" for mean +- std over seeds, or "mean", "min", "median"); the factor to the header's
    unit (``scale``) and the number format; and the key of its entry in :data:`COLUMN_DEFINITIONS`."""

    header: str
    metric: str
    aggregate: str
    scale: float
    fmt: str
    definition: str
    pose_only: bool = False
    """Shown only when some row has a pose task (a nonzero orientation error)."""


SUMMARY_COLUMNS = (
    SummaryColumn("track RMS [um]", "tracking_rms_m", "mean_std", 1e6, "{:.3g}", "track RMS / max"),
    SummaryColumn("track max [um]", "tracking_max_m", "mean_std", 1e6, "{:.3g}", "track RMS / max"),
    SummaryColumn("orient RMS [mrad]", "orientation_rms_rad", "mean_std", 1e3, "{:.3g}", "orient RMS / max", True),
    SummaryColumn("orient max [mrad]", "orientation_max_rad", "mean_std", 1e3, "{:.3g}", "orient RMS / max", True),
    SummaryColumn("AMSIP mean", "amsip_mean", "mean_std", 1.0, "{:.4g}", "AMSIP mean"),
    SummaryColumn("AMSI mean", "amsi_mean", "mean_std", 1.0, "{:.4g}", "AMSI mean"),
    SummaryColumn("omega mean", "omega_mean", "mean_std", 1.0, "{:.4f}", "omega mean"),
    SummaryColumn("min clearance [mm]", "min_clearance_m", "min", 1e3, "{:.2f}", "min clearance"),
    SummaryColumn("collision steps / run", "collision_steps", "mean", 1.0, "{:.1f}", "collision steps / run"),
    SummaryColumn("limit hits / run", "limit_hits", "mean", 1.0, "{:.1f}", "limit hits / run"),
    SummaryColumn("step median [us]", "step_time_median_s", "median", 1e6, "{:.0f}", "step median / p95"),
    SummaryColumn("step p95 [us]", "step_time_p95_s", "median", 1e6, "{:.0f}", "step median / p95"),
    SummaryColumn("deadline misses / run", "deadline_misses", "mean", 1.0, "{:.1f}", "deadline misses / run"),
)
"""The main table's columns from the results, in order (``x fastest`` and the reference ratio are
computed beside the step times)."""


def _cell(column: SummaryColumn, ok: pd.DataFrame) -> str:
    """One row's cell of ``column`` from its ok runs ("n/a" if none)."""
    if column.aggregate == "mean_std":
        return _mean_std(ok[column.metric], column.scale, column.fmt)
    if not len(ok):
        return "n/a"
    value = getattr(ok[column.metric], column.aggregate)()
    return column.fmt.format(value * column.scale)


COLUMN_DEFINITIONS = {
    "runs ok": "runs that completed / runs; a deterministic resolver on an unperturbed scene runs once for all seeds",
    "flag": "COLLIDES: some run has a link inside a body; FAILED: some run failed. Flagged rows are not ranked",
    "track RMS / max": "hand position error |r(q) - r_d| over the run, root mean square and maximum [um]",
    "orient RMS / max": "a pose task's hand orientation error (the angle between the hand's rotation and its target) "
    "over the run, root mean square and maximum [mrad]; shown when some run has a pose task",
    "AMSIP mean": "mean over the run of the avoidance manipulability shape index with the obstacle potential",
    "AMSI mean": "mean of the avoidance manipulability shape index (volumes of the avoidance ellipsoids)",
    "omega mean": "mean hand manipulability sqrt(det(J J^T))",
    "min clearance": "smallest signed link-body distance over all runs [mm] (negative: penetration)",
    "collision steps / run": "control periods with some link-body distance <= 0, mean over runs",
    "limit hits / run": "periods in which a joint position or speed limit acted, mean over runs",
    "step median / p95": "compute time of one control step (resolver step plus one evaluation of its law), "
    "median over runs of each run's median / 95th percentile [us], wall clock",
    "x fastest": "step median relative to the fastest resolver on the scene",
    "step time / REFERENCE": "median step time over the seeds where both ran ok, relative to the reference "
    "resolver's over the same seeds, on the same scene and plant (a run that stands for every seed pairs with each)",
    "deadline misses / run": "steps whose compute time exceeded the control period h, mean over runs",
}


def _mean_std(x: pd.Series, scale: float, fmt: str) -> str:
    x = x.dropna() * scale
    if x.empty:
        return "n/a"
    if len(x) == 1:
        return fmt.format(x.iloc[0])
    mean, std = x.mean(), x.std(ddof=1)
    if std <= 1e-9 * abs(mean):  # identical runs (a deterministic resolver): no float noise
        std = 0.0
    return f"{fmt.format(mean)} ± {std:.2g}"


def flag(g: pd.DataFrame) -> str:
    flags = []
    ok = g[g["status"] == "ok"]
    if (ok["collision_steps"] > 0).any():
        flags.append("COLLIDES")
    if (g["status"] != "ok").any():
        flags.append("FAILED")
    return " ".join(flags)


def clean_labels(df: pd.DataFrame, scn: str) -> list[str]:
    """Labels whose every run on ``scn`` is ok and collision-free (the ones that may be ranked)."""
    g = df[df["scenario"] == scn]
    return sorted(label for label, x in g.groupby("label") if not flag(x))


def has_pose_task(df: pd.DataFrame) -> bool:
    """Whether some row has a pose task's orientation error (0 or empty for position tasks)."""
    return bool(
        all(c.metric in df for c in SUMMARY_COLUMNS if c.pose_only)
        and (pd.to_numeric(df["orientation_max_rad"], errors="coerce").fillna(0.0) > 0).any()
    )


def ratio_header(reference: str) -> str:
    """The header of the report's column of step times relative to ``reference``."""
    return f"step time / {reference}"


def _seed_times(g: pd.DataFrame) -> tuple[dict[int, float], bool]:
    """Seed -> ``step_time_median_s`` [s] of the ok runs of one (scenario, label, plant), and
    whether its one run stands for every seed (a deterministic resolver on an unperturbed scene)."""
    ok = g[(g["status"] == "ok") & g["step_time_median_s"].notna()]
    times = {int(seed): float(t) for seed, t in zip(ok["seed"], ok["step_time_median_s"], strict=True)}
    stands = "seeds_represented" in ok and len(ok) == 1 and bool((ok["seeds_represented"].fillna(1) > 1).all())
    return times, stands


def step_time_ratio(rows: pd.DataFrame, reference: pd.DataFrame) -> float:
    """The median over seeds of the runs' median step times in ``rows`` over the same of
    ``reference`` [1], both over the seeds where both ran ok (one scenario and plant each; a run that
    stands for every seed pairs with each seed of the other). NaN when no seed is shared."""
    a, a_all = _seed_times(rows)
    b, b_all = _seed_times(reference)
    if a_all and b:
        a = dict.fromkeys(b, next(iter(a.values())))
    elif b_all and a:
        b = dict.fromkeys(a, next(iter(b.values())))
    seeds = sorted(set(a) & set(b))
    if not seeds:
        return float("nan")
    denominator = float(np.median([b[s] for s in seeds]))
    return float(np.median([a[s] for s in seeds])) / denominator if denominator > 0 else float("nan")


def summary_table(df: pd.DataFrame, reference: str | None = None) -> pd.DataFrame:
    """Per (scenario, label, plant): mean/spread of each metric over seeds (the orientation error's
    only when some row has a pose task), compute time as the median over seeds of each run's median
    and p95 [s], relative to the fastest label and, with a ``reference`` label, relative to it
    (:func:`step_time_ratio`, column :func:`ratio_header`)."""
    rows = []
    pose = has_pose_task(df)
    for (scn, label, plant), g in df.groupby(["scenario", "label", "plant"], sort=True):
        ok = g[g["status"] == "ok"]
        stands = (
            int(g["seeds_represented"].max())
            if "seeds_represented" in g and g["seeds_represented"].notna().any()
            else 1
        )
        runs = f"{len(ok)}/{len(g)}" + (f" (deterministic: 1 run for {stands} seeds)" if stands > 1 else "")
        row: dict[str, Any] = {"scenario": scn, "label": label, "plant": plant, "runs ok": runs, "flag": flag(g)}
        for column in SUMMARY_COLUMNS:
            if pose or not column.pose_only:
                row[column.header] = _cell(column, ok)
        row["_median_s"] = float(ok["step_time_median_s"].median()) if len(ok) else np.nan
        if reference:
            ref = df[(df["scenario"] == scn) & (df["label"] == reference) & (df["plant"] == plant)]
            ratio = step_time_ratio(g, ref)
            row[ratio_header(reference)] = f"{ratio:.3g}" if np.isfinite(ratio) else "n/a"
        rows.append(row)
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    fastest = table.groupby("scenario")["_median_s"].transform("min")
    table.insert(
        table.columns.get_loc("step p95 [us]") + 1,
        "x fastest",
        [
            f"{m / f:.1f}" if np.isfinite(m) and f > 0 else "n/a"
            for m, f in zip(table["_median_s"], fastest, strict=True)
        ],
    )
    if reference:  # beside x fastest
        header = ratio_header(reference)
        table.insert(table.columns.get_loc("x fastest") + 1, header, table.pop(header))
    return table


def best_lines(df: pd.DataFrame, scn: str) -> list[str]:
    """The "best at" lines of a scene, over clean labels only, with the table's statistics."""
    g = df[df["scenario"] == scn]
    clean = clean_labels(df, scn)
    excluded = sorted(set(g["label"]) - set(clean))
    out = []
    if excluded:
        notes = []
        for label in excluded:
            x = g[g["label"] == label]
            ok = x[x["status"] == "ok"]
            why = []
            if (ok["collision_steps"] > 0).any():
                depth = ok["min_clearance_m"].min() * 1e3
                why.append(f"{ok['collision_steps'].mean():.1f} collision steps/run, {depth:.1f} mm")
            if (x["status"] != "ok").any():
                why.append(f"{int((x['status'] != 'ok').sum())} failed run(s)")
            notes.append(f"{label} ({'; '.join(why)})")
        out.append("- not ranked (a run collided or failed): " + ", ".join(notes))
    if not clean:
        return out + ["- no resolver ran clean on this scene: nothing is ranked"]
    ok = g[g["label"].isin(clean)]
    per = ok.groupby("label")
    means = per[["tracking_rms_m", "amsip_mean"]].mean()
    medians = per["step_time_median_s"].median()

    def best(v: pd.Series, largest: bool = False) -> str:
        target = v.max() if largest else v.min()
        names = sorted(v.index[np.isclose(v, target, rtol=1e-9, atol=0)])
        return " = ".join(names) if len(names) < len(v) or len(v) == 1 else "all tied"

    out += [
        f"- best tracking: {best(means['tracking_rms_m'])} ({means['tracking_rms_m'].min() * 1e6:.3g} um RMS, mean)",
        f"- highest mean AMSIP: {best(means['amsip_mean'], True)} ({means['amsip_mean'].max():.4g}, mean)",
        f"- fastest step: {best(medians)} ({medians.min() * 1e6:.0f} us, median of run medians)",
    ]
    return out


def paired_table(
    df: pd.DataFrame, scn: str, metric: str, larger_is_better: bool, scale: float = 1.0, unit: str = ""
) -> pd.DataFrame:
    """The best clean label on ``metric`` against every other clean label of ``scn`` (the others
    are not ranked, as in the main table), paired by seed (the same scene instance): mean
    difference (times ``scale``, in ``unit``), wins and the two-sided Wilcoxon signed-rank p-value."""
    g = df[(df["scenario"] == scn) & (df["status"] == "ok")]
    clean = clean_labels(df, scn)
    if not clean:
        return pd.DataFrame()
    means = g[g["label"].isin(clean)].groupby("label")[metric].mean()
    ref = means.idxmax() if larger_is_better else means.idxmin()
    a = g[g["label"] == ref].groupby("seed")[metric].mean()
    rows = []
    advantage = f"mean advantage [{unit}]" if unit else "mean advantage"
    for label in sorted(set(clean) - {ref}):
        b = g[g["label"] == label].groupby("seed")[metric].mean()
        seeds = sorted(set(a.index) & set(b.index))
        if len(seeds) < 2:  # a deterministic resolver's single run: nothing to pair
            continue
        d = (a.loc[seeds] - b.loc[seeds]).to_numpy(float) * (1 if larger_is_better else -1)
        p = stats.wilcoxon(d).pvalue if np.any(d != 0) else float("nan")
        rows.append(
            {
                "best": ref,
                "other": label,
                "pairs": len(seeds),
                advantage: f"{d.mean() * scale:.3g}",
                "best wins": f"{int(np.sum(d > 0))}/{len(d)}",
                "Wilcoxon p": f"{p:.3g}" if np.isfinite(p) else "n/a (identical)",
                "note": "" if len(seeds) >= 6 else f"n = {len(seeds)}: p >= {2 / 2 ** len(seeds):.3g} at best",
            }
        )
    return pd.DataFrame(rows)
