"""``report.md`` from a results directory: the tables (``redopt.bench.tables``) and figures
(``redopt.bench.figures``) in Markdown, with the setting they were measured in. The layout is
fixed (sorted scenarios and labels, fixed number formats) so that two reports diff cleanly.

Rankings are honest: a resolver is ranked on a scene only if every one of its runs there is ``ok``
and collision-free; the others are named as not ranked, flagged in every table and drawn apart in
every figure. Paired comparisons (seed-paired Wilcoxon signed-rank) give the evidence for
"better"."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..files import inside, make_dirs, no_links, plain, write_text
from ..loop import LOOP_FIELDS, LoopRule
from .case import match_label
from .figures import RunLogs, compute_figure, scatter_figure, timeseries_figure
from .provenance import read_segments
from .results import load
from .success import success_lines
from .tables import COLUMN_DEFINITIONS, best_lines, has_pose_task, paired_table, ratio_header, summary_table

__all__ = ["write_report", "markdown_table", "markdown_cell", "loop_rules", "METRICS_DOC"]


_BUSY_SHARE = 0.85  # a timed run that got less of its core than this shared it
METRICS_DOC = "docs/metrics.md"
"""The page, in the redopt repository, that says how to read every column and score."""
# a report sits in a results directory anywhere, so the page is named, not linked relatively
_READING = (
    f"How to read each column and score (unit, which direction is better, typical ranges on the shipped "
    f"scenes): {METRICS_DOC} in the redopt repository."
)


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
    from .executors import timing_sentence  # each executor declares the timing modes it records

    described = "; ".join(f"{m}: {timing_sentence(m)}" for m in modes) or "unknown (results from an older redopt)"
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
    runs = RunLogs(d, df)  # every run log read once, for the figures; the tables come from df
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
        lines += best_lines(df, scn) + [""]
        lines += [markdown_table(table[table["scenario"] == scn].drop(columns=["scenario", "_median_s"])), ""]
        for metric, what, larger, scale, unit in (
            ("amsip_mean", "mean AMSIP", True, 1.0, ""),
            ("tracking_rms_m", "tracking RMS", False, 1e6, "um"),
        ):
            paired = paired_table(df, scn, metric, larger, scale, unit)
            if len(paired):
                lines += [f"Paired by seed, {what}: the best clean resolver against each other clean one", ""]
                lines += [markdown_table(paired), ""]
        series = timeseries_figure(runs, df[df["scenario"] == scn], scn, figs)
        if series:
            lines += [f"![AMSIP and tracking error over time on {scn}](figures/{series})", ""]
    for name, alt in (
        (compute_figure(runs, df, figs), "compute time per step"),
        (scatter_figure(df, figs), "quality against cost, one panel per scene"),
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
    pose = has_pose_task(df)
    defined = {
        (ratio_header(reference) if k == "step time / REFERENCE" else k): v
        for k, v in COLUMN_DEFINITIONS.items()
        if (reference or k != "step time / REFERENCE") and (pose or k != "orient RMS / max")
    }
    lines += ["## Columns", ""] + [f"- **{k}**: {v}" for k, v in defined.items()]
    lines += ["", f"Every column of results.csv: {_READING}", ""]
    write_text("report.md", "\n".join(lines), dest)
    return report
