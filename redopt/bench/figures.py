"""The report's figures from a results directory: AMSIP and tracking error over time per scene,
compute time per step, and quality against cost; runs that are not clean are drawn apart."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..files import UnsafePathError
from ..plot import legend_outside, pyplot, save_figure
from .run_folders import load_run
from .tables import flag

__all__ = ["RunLogs", "timeseries_figure", "compute_figure", "scatter_figure"]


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


class RunLogs:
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
    return {(str(s), str(l)) for (s, l), g in df.groupby(["scenario", "label"]) if "COLLIDES" in flag(g)}


def timeseries_figure(runs: RunLogs, df: pd.DataFrame, scn: str, figs: Path) -> str | None:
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


def compute_figure(runs: RunLogs, df: pd.DataFrame, figs: Path) -> str | None:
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


def scatter_figure(df: pd.DataFrame, figs: Path) -> str | None:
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
