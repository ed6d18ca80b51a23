"""``report.md`` and figures from a results directory. The layout is fixed (sorted scenarios and
labels, fixed number formats) so that two reports diff cleanly.

Rankings are honest: a resolver is ranked on a scene only if every one of its runs there is ``ok``
and collision-free; the others are named as not ranked, flagged in every table and drawn apart in
every figure. Paired comparisons (seed-paired Wilcoxon signed-rank) give the evidence for
"better"."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from ..files import UnsafePathError, inside, make_dirs, no_links, plain, write_text
from ..loop import LOOP_FIELDS, LoopRule
from ..plot import legend_outside, pyplot, save_figure
from .provenance import read_segments
from .results import load, load_run
from .success import success_lines
from .suite import match_label

__all__ = [
    "write_report",
    "summary_table",
    "step_time_ratio",
    "ratio_header",
    "markdown_table",
    "markdown_cell",
    "METRICS_DOC",
    "COLUMN_DEFINITIONS",
    "COLUMNS",
    "Column",
    "clean_labels",
]


@dataclass(frozen=True)
class Column:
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


COLUMNS = (
    Column("track RMS [um]", "tracking_rms_m", "mean_std", 1e6, "{:.3g}", "track RMS / max"),
    Column("track max [um]", "tracking_max_m", "mean_std", 1e6, "{:.3g}", "track RMS / max"),
    Column("orient RMS [mrad]", "orientation_rms_rad", "mean_std", 1e3, "{:.3g}", "orient RMS / max", True),
    Column("orient max [mrad]", "orientation_max_rad", "mean_std", 1e3, "{:.3g}", "orient RMS / max", True),
    Column("AMSIP mean", "amsip_mean", "mean_std", 1.0, "{:.4g}", "AMSIP mean"),
    Column("AMSI mean", "amsi_mean", "mean_std", 1.0, "{:.4g}", "AMSI mean"),
    Column("omega mean", "omega_mean", "mean_std", 1.0, "{:.4f}", "omega mean"),
    Column("min clearance [mm]", "min_clearance_m", "min", 1e3, "{:.2f}", "min clearance"),
    Column("collision steps / run", "collision_steps", "mean", 1.0, "{:.1f}", "collision steps / run"),
    Column("limit hits / run", "limit_hits", "mean", 1.0, "{:.1f}", "limit hits / run"),
    Column("step median [us]", "step_time_median_s", "median", 1e6, "{:.0f}", "step median / p95"),
    Column("step p95 [us]", "step_time_p95_s", "median", 1e6, "{:.0f}", "step median / p95"),
    Column("deadline misses / run", "deadline_misses", "mean", 1.0, "{:.1f}", "deadline misses / run"),
)
"""The main table's columns from the results, in order (``x fastest`` and the reference ratio are
computed beside the step times)."""


def _cell(column: Column, ok: pd.DataFrame) -> str:
    """One row's cell of ``column`` from its ok runs ("n/a" if none)."""
    if column.aggregate == "mean_std":
        return _mean_std(ok[column.metric], column.scale, column.fmt)
    if not len(ok):
        return "n/a"
    value = getattr(ok[column.metric], column.aggregate)()
    return column.fmt.format(value * column.scale)


_BUSY_SHARE = 0.85  # a timed run that got less of its core than this shared it
METRICS_DOC = "docs/metrics.md"
"""The page, in the redopt repository, that says how to read every column and score."""
# a report sits in a results directory anywhere, so the page is named, not linked relatively
_READING = (
    f"How to read each column and score (unit, which direction is better, typical ranges on the shipped "
    f"scenes): {METRICS_DOC} in the redopt repository."
)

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


def _flag(g: pd.DataFrame) -> str:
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
    return sorted(label for label, x in g.groupby("label") if not _flag(x))


def _has_pose_task(df: pd.DataFrame) -> bool:
    """Whether some row has a pose task's orientation error (0 or empty for position tasks)."""
    return bool(
        all(c.metric in df for c in COLUMNS if c.pose_only)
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
    pose = _has_pose_task(df)
    for (scn, label, plant), g in df.groupby(["scenario", "label", "plant"], sort=True):
        ok = g[g["status"] == "ok"]
        stands = (
            int(g["seeds_represented"].max())
            if "seeds_represented" in g and g["seeds_represented"].notna().any()
            else 1
        )
        runs = f"{len(ok)}/{len(g)}" + (f" (deterministic: 1 run for {stands} seeds)" if stands > 1 else "")
        row: dict[str, Any] = {"scenario": scn, "label": label, "plant": plant, "runs ok": runs, "flag": _flag(g)}
        for column in COLUMNS:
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


def markdown_cell(v: Any) -> str:
    """One cell (or header) of a Markdown table: ``|`` escaped, line breaks and other control
    characters as spaces."""
    return plain(str(v)).replace("|", "\\|")


def markdown_table(table: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (floats to 4 significant digits, NaN as n/a; ``|`` in a
    header or cell escaped)."""
    if table.empty:
        return "(no runs)"
    cols = list(table.columns)

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return "n/a" if np.isnan(v) else f"{v:.4g}"
        return markdown_cell(v)

    lines = ["| " + " | ".join(markdown_cell(c) for c in cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for _, r in table.iterrows()]
    return "\n".join(lines)


def _best(df: pd.DataFrame, scn: str) -> list[str]:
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


def _setting(segments: list[dict[str, Any]], df: pd.DataFrame) -> list[str]:
    last = segments[-1] if segments else {}
    lines = [
        "## Setting",
        "",
        f"- CPU: {last.get('cpu', 'unknown')} ({last.get('cpu_count', '?')} cores), Python {last.get('python', '?')}",
        f"- suite: {last.get('suite', '?')} (sha256 {str(last.get('suite_sha256', ''))[:16]})",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in sorted(last.get("versions", {}).items())),
        "- run segments (a first run and each --resume):",
    ]
    for seg in segments:
        lines.append(
            f"  - {seg.get('date', '?')}: commit {seg.get('git_commit', '?')}, executor {seg.get('executor', '?')}, "
            f"{seg.get('workers', '?')} worker(s), timing {seg.get('timing', '?')}, {seg.get('cases', '?')} case(s), "
            f"load average {_num(seg.get('load_start'))} at start, {_num(seg.get('load_end'))} at end"
        )
    lines += _loop_lines(df)
    lines += ["", "How the times were taken: " + _timing_text(df), ""]
    warning = _busy_warning(df, segments)
    if warning:
        lines += [f"**Warning: {warning}**", ""]
    return lines


def loop_rules(df: pd.DataFrame) -> dict[str, str]:
    """Per scenario, the control loop's timing rule its rows ran under, in words ("continuous, no
    latency" for rows of a redopt that did not record it)."""
    out: dict[str, str] = {}
    for scn, g in df.groupby("scenario", sort=True):
        rules = set()
        for _, r in g.iterrows():
            sampling, latency, late = (r.get(c) if isinstance(r.get(c), str) else "" for c in LOOP_FIELDS)
            if not sampling:
                rules.add(LoopRule().describe())
                continue
            try:
                lat: str | float = latency if latency in ("none", "measured", "replay") else float(latency)
            except ValueError:
                lat = latency
            rules.add(LoopRule(sampling, lat, late or "apply").describe())
        out[str(scn)] = "; ".join(sorted(rules))
    return out


def _loop_lines(df: pd.DataFrame) -> list[str]:
    rules = loop_rules(df)
    kinds = sorted(set(rules.values()))
    if len(kinds) <= 1:
        return [f"- control loop: {kinds[0] if kinds else LoopRule().describe()}, on every scene (docs/realtime.md)"]
    return ["- control loop (docs/realtime.md), per scene:"] + [f"  - {scn}: {rule}" for scn, rule in rules.items()]


def _num(x: Any) -> str:
    return f"{x:.2f}" if isinstance(x, int | float) and np.isfinite(x) else "n/a"


def _timing_text(df: pd.DataFrame) -> str:
    modes = sorted(str(m) for m in df["timing"].dropna().unique()) if "timing" in df else []
    text = {
        "isolated": "one case at a time per worker process, each worker pinned to a core of its own, with at "
        "least one core left to the harness and the rest of the machine",
        "shared": "more workers than cores less one: timed steps may have shared a core",
        "dask": "on a Dask cluster, one case per worker thread; see each row's worker and load",
        "inline": "in the calling process, one case at a time",
    }
    described = "; ".join(f"{m}: {text.get(m, m)}" for m in modes) or "unknown (results from an older redopt)"
    return (
        f"{described}. Every kernel the suite needs was built and compiled in an untimed warm-up before the first "
        "timed case (column compile_s: compiler time inside a timed case, 0 when the warm-up covered it). A step's "
        "time is the wall time of the resolver's step plus one evaluation of its law (time.perf_counter); the CPU "
        "time of the same (cpu_share = CPU / wall) shows whether the step had its core to itself."
    )


def _busy_warning(df: pd.DataFrame, segments: list[dict[str, Any]]) -> str:
    ok = df[df["status"] == "ok"]
    parts = []
    if "cpu_share" in ok and ok["cpu_share"].notna().any():
        shared = ok[ok["cpu_share"] < _BUSY_SHARE]
        if len(shared):
            worst = shared.loc[shared["cpu_share"].idxmin()]
            parts.append(
                f"{len(shared)} of {len(ok)} timed runs got less than {_BUSY_SHARE:.0%} of their core "
                f"(worst: {worst['scenario']}/{worst['label']} seed {worst['seed']}, {worst['cpu_share']:.0%}), "
                "so the machine was busy and their wall-clock step times are inflated"
            )
    busy = [s for s in segments if isinstance(s.get("load_start"), int | float) and s["load_start"] > 1.0]
    if busy:
        parts.append(
            f"the 1-minute load average was {busy[-1]['load_start']:.2f} when a segment started "
            "(it lags: work that ended in the last minutes counts too)"
        )
    if "compile_s" in ok and (ok["compile_s"] > 0).any():
        parts.append(f"{int((ok['compile_s'] > 0).sum())} timed run(s) compiled code while timed")
    if "timing" in ok and (ok["timing"] == "shared").any():
        parts.append("some runs used more workers than cores less one (timing: shared)")
    return "; ".join(parts)


def write_report(directory: str | Path, out: str | Path | None = None, reference: str | None = None) -> Path:
    """Write ``report.md`` and ``figures/*.png`` for a results directory into ``out`` (default:
    the results directory itself); return the report path. ``reference``: the label (or the
    resolver with one label) whose step times the table divides by; None: the suite's
    ``reference`` (as the last run segment recorded it), if any. ConfigError, before anything is
    written, for a ``reference`` that names no label of the results."""
    d = Path(directory)
    dest = Path(out) if out is not None else d
    df = load(d).sort_values(["scenario", "label", "plant", "seed"]).reset_index(drop=True)
    segments = read_segments(d)
    if reference is not None:
        reference = match_label(reference, df["label"].dropna().astype(str), f"--reference {reference}")
    else:
        reference = str(segments[-1].get("reference") or "") if segments else ""
    family = df["family"].fillna("").astype(str) if "family" in df else pd.Series("", index=df.index)
    every = df
    grouped = df[family != ""]  # problems of a family: counted in "Success by family", not one by one
    df = df[family == ""].reset_index(drop=True)
    runs = _Figures(d, df)  # every run log read once, for the figures; the tables come from df
    no_links("figures", dest)  # a link planted there is refused before anything is written
    report = inside("report.md", dest)
    figs = make_dirs("figures", dest)
    table = summary_table(df, reference)
    failed = df[df["status"] != "ok"]
    first = segments[0] if segments else {}
    title = first.get("suite_name") or Path(str(first.get("suite", d.name))).stem
    lines = [f"# Benchmark report: {title}", ""]
    lines += [
        f"{len(every)} cases, {int((every['status'] == 'ok').sum())} ok, "
        f"{int((every['status'] != 'ok').sum())} failed. "
        "Quality columns: mean ± standard deviation over seeds; compute time: median over seeds of each "
        "run's median (p95) time of one control step; x fastest: relative to the fastest resolver of the scenario"
        + (
            f"; step time / {reference}: relative to {reference} on the same scene, plant and seeds"
            if reference
            else ""
        )
        + ". "
        "Only resolvers whose every run on a scene is ok and collision-free are ranked there; the columns are "
        f"defined at the end. {_READING}",
        "",
    ]
    lines += _setting(segments, df)
    for scn in sorted(df["scenario"].unique()):
        lines += [f"## {scn}", ""]
        perturb = df.loc[df["scenario"] == scn, "perturb"].dropna() if "perturb" in df else pd.Series(dtype=str)
        if len(perturb) and perturb.iloc[0] not in ("{}", ""):
            lines += [
                f"Seeds are perturbed instances of the scene: {perturb.iloc[0]} (seed 0 is the scene as written).",
                "",
            ]
        lines += _best(df, scn) + [""]
        lines += [markdown_table(table[table["scenario"] == scn].drop(columns=["scenario", "_median_s"])), ""]
        for metric, what, larger, scale, unit in (
            ("amsip_mean", "mean AMSIP", True, 1.0, ""),
            ("tracking_rms_m", "tracking RMS", False, 1e6, "um"),
        ):
            paired = paired_table(df, scn, metric, larger, scale, unit)
            if len(paired):
                lines += [f"Paired by seed, {what}: the best clean resolver against each other clean one", ""]
                lines += [markdown_table(paired), ""]
        series = _timeseries_figure(runs, df[df["scenario"] == scn], scn, figs)
        if series:
            lines += [f"![AMSIP and tracking error over time on {scn}](figures/{series})", ""]
    for name, alt in (
        (_compute_figure(runs, df, figs), "compute time per step"),
        (_scatter_figure(df, figs), "quality against cost, one panel per scene"),
    ):
        if name:
            lines += [f"![{alt}](figures/{name})", ""]
    lines += success_lines(grouped, figs, markdown_table)
    failed = pd.concat([failed, grouped[grouped["status"] != "ok"]]) if len(grouped) else failed
    if len(failed):
        lines += [
            "## Failed cases",
            "",
            "| case_id | scenario | label | seed | reason |",
            "| --- | --- | --- | --- | --- |",
        ]
        for _, r in failed.iterrows():
            cells = (markdown_cell(r[c]) for c in ("case_id", "scenario", "label", "seed", "reason"))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    pose = _has_pose_task(df)
    defined = {
        (ratio_header(reference) if k == "step time / REFERENCE" else k): v
        for k, v in COLUMN_DEFINITIONS.items()
        if (reference or k != "step time / REFERENCE") and (pose or k != "orient RMS / max")
    }
    lines += ["## Columns", ""] + [f"- **{k}**: {v}" for k, v in defined.items()]
    lines += ["", f"Every column of results.csv: {_READING}", ""]
    write_text("report.md", "\n".join(lines), dest)
    return report


class _Series:
    """AMSIP and tracking error over time of the runs of one (scenario, label), summed as the runs
    are read: mean, min and max over runs at each step, over the steps every run has."""

    def __init__(self, run: Any) -> None:
        self.t = np.asarray(run["t"])
        self.count = 1
        amsip = np.asarray(run["amsip"], float)
        self.sum, self.min, self.max = amsip.copy(), amsip.copy(), amsip.copy()
        self.err = _error(run)

    def add(self, run: Any) -> None:
        n = min(len(self.t), run.steps)
        self.t, self.sum, self.min, self.max, self.err = (
            a[:n] for a in (self.t, self.sum, self.min, self.max, self.err)
        )
        amsip = np.asarray(run["amsip"][:n], float)
        self.sum += amsip
        np.minimum(self.min, amsip, out=self.min)
        np.maximum(self.max, amsip, out=self.max)
        self.err += _error(run)[:n]
        self.count += 1


def _error(run: Any) -> Any:
    return np.linalg.norm(run["hand"] - run["target"], axis=-1)


class _Figures:
    """What the figures need of the run logs, read once, one log at a time (memory: the
    per-step compute times, not the logs): per (scenario, label) the summed time series and the
    compute times per step; the first log's control period; the scenarios with a log."""

    def __init__(self, d: Path, df: pd.DataFrame) -> None:
        self.series: dict[tuple[str, str], _Series] = {}
        self.times: dict[tuple[str, str], list[Any]] = {}
        self.logged: set[str] = set()
        self.h: float | None = None
        for cid, scn, label in zip(df["case_id"], df["scenario"], df["label"], strict=True):
            try:
                run = load_run(d, str(cid))
            except UnsafePathError:  # a link or a FIFO planted among the logs: refused, not skipped
                raise
            except Exception:  # a failed case may have no log
                continue
            self.logged.add(str(scn))
            if self.h is None:
                self.h = float(run.h)
            if not run.steps:
                continue
            key = (str(scn), str(label))
            if key in self.series:
                self.series[key].add(run)
            else:
                self.series[key] = _Series(run)
            ct = np.asarray(run["compute_time"], dtype=float)
            self.times.setdefault(key, []).append(ct[np.isfinite(ct)])  # NaN: a period without a sample


def _collides(df: pd.DataFrame) -> set[tuple[str, str]]:
    return {(str(s), str(l)) for (s, l), g in df.groupby(["scenario", "label"]) if "COLLIDES" in _flag(g)}


def _timeseries_figure(runs: _Figures, df: pd.DataFrame, scn: str, figs: Path) -> str | None:
    if scn not in runs.logged:
        return None
    colliding = _collides(df)
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(13.5, 4.2), constrained_layout=True)
    for label in sorted(df["label"].unique()):
        s = runs.series.get((scn, str(label)))
        if s is None:
            continue
        bad = (scn, str(label)) in colliding
        style = {"ls": "--", "lw": 1.0} if bad else {"ls": "-", "lw": 1.5}
        name = f"{label} (COLLIDES)" if bad else str(label)
        (line,) = ax[0].plot(s.t, s.sum / s.count, label=name, **style)
        if s.count > 1:
            ax[0].fill_between(s.t, s.min, s.max, color=line.get_color(), alpha=0.2)
        ax[1].semilogy(s.t, np.maximum(s.err / s.count, 1e-12), color=line.get_color(), label=name, **style)
    ax[0].set(xlabel="t [s]", ylabel="AMSIP", title=f"{scn}: AMSIP (mean, band: min-max over seeds)")
    ax[1].set(
        xlabel="t [s]", ylabel="|r - r_d| [m]", title=f"{scn}: tracking error (mean over seeds; dashed: collides)"
    )
    legend_outside(ax[1])  # one legend for both panels (same colours), outside them: it hides no data
    name = f"timeseries_{scn}.png"
    save_figure(fig, figs / name, figs.parent)
    return name


def _compute_figure(runs: _Figures, df: pd.DataFrame, figs: Path) -> str | None:
    colliding = _collides(df)
    groups, labels, bad = [], [], []
    for scn, label in sorted({(str(s), str(l)) for s, l in zip(df["scenario"], df["label"], strict=True)}):
        times = runs.times.get((scn, label))
        if times:
            groups.append(np.concatenate(times) * 1e6)
            flag = (scn, label) in colliding
            labels.append(f"{scn}\n{label}" + ("\n(COLLIDES)" if flag else ""))
            bad.append(flag)
    if not groups:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(groups)), 4.5), constrained_layout=True)
    boxes = ax.boxplot(groups, whis=(5, 95), showfliers=False, patch_artist=True)
    for patch, flag in zip(boxes["boxes"], bad, strict=True):
        patch.set(
            facecolor="mistyrose" if flag else "white",
            edgecolor="red" if flag else "black",
            hatch="//" if flag else None,
        )
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7, rotation=30, ha="right")
    h = float(runs.h or 0.0)
    ax.axhline(h * 1e6, color="r", lw=1, label=f"control period h = {h * 1e3:g} ms")
    ax.set(
        yscale="log",
        ylabel="compute time per step [us]",
        title="compute time per step (box: quartiles, whiskers: p5-p95; red, hatched: collides)",
    )
    ax.legend(loc="best", framealpha=0.9)
    name = "compute_time.png"
    save_figure(fig, figs / name, figs.parent)
    return name


def _pareto(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other point beats in both lower time and higher AMSIP, by time."""
    front: list[tuple[float, float]] = []
    for x, y in sorted(points):
        if not front or y > front[-1][1]:
            front.append((x, y))
    return front


def _scatter_figure(df: pd.DataFrame, figs: Path) -> str | None:
    ok = df[df["status"] == "ok"]
    if ok.empty:
        return None
    colliding = _collides(df)
    scenes = sorted(ok["scenario"].unique())
    plt = pyplot()
    fig, axes = plt.subplots(
        1, len(scenes), figsize=(5.2 * len(scenes) + 1.8, 4.6), constrained_layout=True, squeeze=False
    )
    colors: dict[str, str] = {}
    for label in sorted(ok["label"].unique()):
        colors[label] = f"C{len(colors) % 10}"
    for ax, scn in zip(axes[0], scenes, strict=True):
        g = ok[ok["scenario"] == scn]
        clean_points = []
        for label, x in g.groupby("label", sort=True):
            t = float(x["step_time_median_s"].median() * 1e6)
            a = float(x["amsip_mean"].mean())
            bad = (scn, str(label)) in colliding
            if bad:
                ax.scatter(t, a, marker="X", s=70, facecolor="none", edgecolor=colors[label])
            else:
                ax.scatter(t, a, marker="o", s=50, color=colors[label])
                clean_points.append((t, a))
        front = _pareto(clean_points)
        if len(front) > 1:
            fx, fy = zip(*front, strict=True)
            ax.step(fx, fy, where="post", color="0.5", lw=1, ls=":")
        elif front:
            ax.scatter(*front[0], s=160, facecolor="none", edgecolor="0.5")
        values = g["amsip_mean"].dropna()
        yscale = "log" if len(values) and values.min() > 0 and values.max() / values.min() > 10 else "linear"
        ax.set(xscale="log", yscale=yscale, xlabel="median compute time per step [us]", ylabel="mean AMSIP", title=scn)
    # one legend for every panel (a resolver has one colour throughout), outside them: it hides no data
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="o", ms=7, color=c, label=label) for label, c in colors.items()]
    handles += [
        Line2D([], [], ls="", marker="X", ms=8, mfc="none", mec="0.3", label="collides on that scene"),
        Line2D([], [], color="0.5", lw=1, ls=":", label="Pareto front (clean runs)"),
    ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8)
    fig.suptitle("quality against cost (filled: clean runs; hollow X: collides)")
    name = "quality_cost.png"
    save_figure(fig, figs / name, figs.parent)
    return name
