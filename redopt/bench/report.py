"""``report.md`` and figures from a results directory. The layout is fixed (sorted scenarios and
labels, fixed number formats) so that two reports diff cleanly."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..plot import _pyplot
from .results import load, load_run

__all__ = ["write_report", "summary_table", "markdown_table"]

_QUALITY = [
    ("tracking_rms_m", "track RMS [um]", 1e6, "{:.3g}"),
    ("tracking_max_m", "track max [um]", 1e6, "{:.3g}"),
    ("amsip_mean", "AMSIP mean", 1.0, "{:.4g}"),
    ("amsi_mean", "AMSI mean", 1.0, "{:.4g}"),
    ("omega_mean", "omega mean", 1.0, "{:.4f}"),
]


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


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, label, plant): mean/spread of each metric over seeds, compute time as the
    median over seeds of each run's median and p95 [s], and relative to the fastest label."""
    rows = []
    for (scn, label, plant), g in df.groupby(["scenario", "label", "plant"], sort=True):
        ok = g[g["status"] == "ok"]
        row: dict[str, Any] = {
            "scenario": scn,
            "label": label,
            "plant": plant,
            "runs ok": f"{len(ok)}/{len(g)}",
        }
        for col, head, scale, fmt in _QUALITY:
            row[head] = _mean_std(ok[col], scale, fmt)
        row["min clearance [mm]"] = f"{ok['min_clearance_m'].min() * 1e3:.2f}" if len(ok) else "n/a"
        row["collision steps / run"] = f"{ok['collision_steps'].mean():.1f}" if len(ok) else "n/a"
        row["limit hits / run"] = f"{ok['limit_hits'].mean():.1f}" if len(ok) else "n/a"
        row["_median_s"] = float(ok["step_time_median_s"].median()) if len(ok) else np.nan
        row["step median [us]"] = f"{row['_median_s'] * 1e6:.0f}" if len(ok) else "n/a"
        row["step p95 [us]"] = f"{ok['step_time_p95_s'].median() * 1e6:.0f}" if len(ok) else "n/a"
        row["deadline misses / run"] = f"{ok['deadline_misses'].mean():.1f}" if len(ok) else "n/a"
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
    return table


def markdown_table(table: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (floats to 4 significant digits, NaN as n/a)."""
    if table.empty:
        return "(no runs)"
    cols = list(table.columns)

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return "n/a" if np.isnan(v) else f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for _, r in table.iterrows()]
    return "\n".join(lines)


def _best(df: pd.DataFrame, scn: str) -> list[str]:
    ok = df[(df["scenario"] == scn) & (df["status"] == "ok")]
    if ok.empty:
        return ["- no successful run"]
    g = ok.groupby("label")
    means = g[["tracking_rms_m", "amsip_mean", "step_time_median_s", "collision_steps"]].mean()

    def best(col: str, largest: bool = False) -> str:
        v = means[col]
        target = v.max() if largest else v.min()
        names = sorted(v.index[np.isclose(v, target, rtol=1e-9, atol=0)])
        return " = ".join(names) if len(names) < len(v) or len(v) == 1 else "all tied"

    out = [
        f"- best tracking: {best('tracking_rms_m')} ({means['tracking_rms_m'].min() * 1e6:.3g} um RMS)",
        f"- highest mean AMSIP: {best('amsip_mean', True)} ({means['amsip_mean'].max():.4g})",
        f"- fastest step: {best('step_time_median_s')} ({means['step_time_median_s'].min() * 1e6:.0f} us median)",
        f"- fewest collision steps: {best('collision_steps')} ({means['collision_steps'].min():.1f} per run)",
    ]
    return out


def write_report(directory: str | Path) -> Path:
    """Write ``report.md`` and ``figures/*.png`` into a results directory; return the report path."""
    d = Path(directory)
    df = load(d).sort_values(["scenario", "label", "plant", "seed"]).reset_index(drop=True)
    prov = json.loads((d / "provenance.json").read_text()) if (d / "provenance.json").exists() else {}
    figs = d / "figures"
    figs.mkdir(exist_ok=True)
    table = summary_table(df)
    failed = df[df["status"] != "ok"]
    lines = [f"# Benchmark report: {Path(prov.get('suite', d.name)).stem}", ""]
    lines += [
        f"{len(df)} cases, {int((df['status'] == 'ok').sum())} ok, {len(failed)} failed. "
        "Quality columns: mean ± standard deviation over seeds; compute time: median over seeds of each "
        "run's median (p95) time of one control step; x fastest: relative to the fastest resolver of the scenario.",
        "",
        "## Setting",
        "",
        f"- date: {prov.get('date', 'unknown')}",
        f"- commit: {prov.get('git_commit', 'unknown')}",
        f"- CPU: {prov.get('cpu', 'unknown')} ({prov.get('cpu_count', '?')} cores), Python {prov.get('python', '?')}",
        f"- suite: {prov.get('suite', '?')} (sha256 {str(prov.get('suite_sha256', ''))[:16]})",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in sorted(prov.get("versions", {}).items())),
        "",
    ]
    for scn in sorted(df["scenario"].unique()):
        lines += [f"## {scn}", ""]
        lines += _best(df, scn) + [""]
        lines += [markdown_table(table[table["scenario"] == scn].drop(columns=["scenario", "_median_s"])), ""]
        name = _timeseries_figure(d, df[df["scenario"] == scn], scn, figs)
        if name:
            lines += [f"![AMSIP and tracking error over time on {scn}](figures/{name})", ""]
    for name, alt in (
        (_compute_figure(d, df, figs), "compute time per step"),
        (_scatter_figure(df, figs), "quality against cost"),
    ):
        if name:
            lines += [f"![{alt}](figures/{name})", ""]
    if len(failed):
        lines += [
            "## Failed cases",
            "",
            "| case_id | scenario | label | seed | reason |",
            "| --- | --- | --- | --- | --- |",
        ]
        for _, r in failed.iterrows():
            lines.append(
                f"| {r['case_id']} | {r['scenario']} | {r['label']} | {r['seed']} | "
                f"{str(r['reason']).replace('|', '/')} |"
            )
        lines.append("")
    path = d / "report.md"
    path.write_text("\n".join(lines))
    return path


def _runs(d: Path, df: pd.DataFrame) -> dict[str, Any]:
    out = {}
    for cid in df["case_id"]:
        try:
            out[str(cid)] = load_run(d, str(cid))
        except Exception:  # a failed case may have no log
            continue
    return out


def _timeseries_figure(d: Path, df: pd.DataFrame, scn: str, figs: Path) -> str | None:
    runs = _runs(d, df)
    if not runs:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    for label, g in df.groupby("label", sort=True):
        series = [runs[c] for c in g["case_id"] if c in runs and runs[c].steps]
        if not series:
            continue
        n = min(r.steps for r in series)
        t = series[0]["t"][:n]
        amsip = np.array([r["amsip"][:n] for r in series])
        err = np.array([np.linalg.norm(r["hand"][:n] - r["target"][:n], axis=-1) for r in series])
        (line,) = ax[0].plot(t, amsip.mean(0), label=label)
        if len(series) > 1:
            ax[0].fill_between(t, amsip.min(0), amsip.max(0), color=line.get_color(), alpha=0.2)
        ax[1].semilogy(t, np.maximum(err.mean(0), 1e-12), color=line.get_color(), label=label)
    ax[0].set(xlabel="t [s]", ylabel="AMSIP", title=f"{scn}: AMSIP (mean, band: min-max over seeds)")
    ax[1].set(xlabel="t [s]", ylabel="|r - r_d| [m]", title=f"{scn}: tracking error (mean over seeds)")
    ax[0].legend(fontsize=8)
    name = f"timeseries_{scn}.png"
    fig.savefig(figs / name, dpi=100)
    plt.close(fig)
    return name


def _compute_figure(d: Path, df: pd.DataFrame, figs: Path) -> str | None:
    runs = _runs(d, df)
    groups, labels = [], []
    for (scn, label), g in df.groupby(["scenario", "label"], sort=True):
        times = [runs[c]["compute_time"] for c in g["case_id"] if c in runs and runs[c].steps]
        if times:
            groups.append(np.concatenate(times) * 1e6)
            labels.append(f"{scn}\n{label}")
    if not groups:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(groups)), 4.5), constrained_layout=True)
    ax.boxplot(groups, whis=(5, 95), showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7, rotation=30, ha="right")
    h = float(next(iter(runs.values())).h)
    ax.axhline(h * 1e6, color="r", lw=1, label=f"control period h = {h * 1e3:g} ms")
    ax.set(
        yscale="log",
        ylabel="compute time per step [us]",
        title="compute time per step (box: quartiles, whiskers: p5-p95)",
    )
    ax.legend()
    name = "compute_time.png"
    fig.savefig(figs / name, dpi=100)
    plt.close(fig)
    return name


def _scatter_figure(df: pd.DataFrame, figs: Path) -> str | None:
    ok = df[df["status"] == "ok"]
    if ok.empty:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    markers = dict(zip(sorted(ok["scenario"].unique()), "osD^vP*X", strict=False))
    colors: dict[str, Any] = {}
    for (scn, label), g in ok.groupby(["scenario", "label"], sort=True):
        c = colors.setdefault(label, f"C{len(colors) % 10}")
        ax.scatter(
            g["step_time_median_s"].median() * 1e6,
            g["amsip_mean"].mean(),
            marker=markers.get(scn, "o"),
            color=c,
            label=f"{label} / {scn}",
        )
    ax.set(
        xscale="log",
        xlabel="median compute time per step [us]",
        ylabel="mean AMSIP",
        title="quality against cost",
    )
    ax.legend(fontsize=7)
    name = "quality_cost.png"
    fig.savefig(figs / name, dpi=100)
    plt.close(fig)
    return name
