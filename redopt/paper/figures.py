"""The paper's figures (Figs. 7-25 equivalents) from a loaded paper results directory."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import UnknownNameError
from ..manipulability import omega
from ..plot import arm_figure, pyplot, save_figure
from .results import DEFAULT_BUNDLE, INTERVALS, PaperResults

__all__ = [
    "paper_figures",
    "angle_figure",
    "velocity_figure",
    "index_figure",
    "omega_figure",
    "event_figure",
    "INDEX_KEYS",
]

INDEX_KEYS = ("amsip", "amsi", "omega")
"""The per-step indices :func:`index_figure` draws."""


def _legend(fig, axes) -> None:  # noqa: ANN001
    """One legend for the figure, right of its panels (so that it hides no data), from the first
    panel that has labelled lines (the panels share their labels)."""
    for ax in np.ravel(axes):
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside right upper", fontsize=8)
            return


def _finish(axes, found: list[float]) -> None:  # noqa: ANN001
    """Time labels under the bottom panels; a panel whose t~ has no run says so."""
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax, tt in zip(axes.flat, INTERVALS, strict=True):
        if tt not in found:
            ax.set_title(f"t~ = {tt} s")
            ax.text(
                0.5,
                0.5,
                f"no run with t~ = {tt} s\nin this results directory",
                ha="center",
                va="center",
                transform=ax.transAxes,
                color="0.4",
            )
            ax.set_yticks([])


def _first(res: PaperResults, scenario: str, resolver: str, plant: str, tt: float):  # noqa: ANN202
    sel = res.select(scenario, resolver, plant, tt)
    return res.run(str(sel["case_id"].iloc[0])) if len(sel) else None


def _predictive_panels(res: PaperResults, scenario: str, plant: str):  # noqa: ANN202
    """A 2 x 2 figure, and (axis, t~, first predictive run) for each t~ that has a run."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12.5, 7), sharex=True, constrained_layout=True)
    panels = []
    for ax, tt in zip(axes.flat, INTERVALS, strict=True):
        run = _first(res, scenario, "predictive", plant, tt)
        if run is not None:
            panels.append((ax, tt, run))
    return fig, axes, panels


def angle_figure(res: PaperResults, scenario: str, joint: int, plant: str = "ideal"):  # noqa: ANN201
    """Actual q_j(t) and predicted q^_j(t_i*) (plotted at t), one panel per t~ (Figs. 7, 8, 12, 14, 16, 19-22)."""
    fig, axes, panels = _predictive_panels(res, scenario, plant)
    run = None
    for ax, tt, run in panels:
        t = run["t"]
        ax.plot(t, np.rad2deg(run["q"][:, joint]), "k", lw=2, label=f"q{joint + 1}(t)")
        for i in range(3):
            ax.plot(t, np.rad2deg(run.info["q_hat"][:, i, joint]), lw=1, label=f"q^{joint + 1}(t{i + 1}*)")
        ax.set(title=f"t~ = {tt} s", ylabel="angle [deg]")
    _finish(axes, [tt for _, tt, _ in panels])
    _legend(fig, axes)
    seed = run.seed if run is not None else "-"
    fig.suptitle(f"{scenario}: actual and predicted angle of joint {joint + 1} (predictive control, seed {seed})")
    return fig


def velocity_figure(res: PaperResults, scenario: str = "straight", plant: str = "ideal", tt: float = 1.2):  # noqa: ANN201
    """Commanded angular velocity of joints 1 and 2 (Fig. 9)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
    run = _first(res, scenario, "predictive", plant, tt)
    if run is not None:
        for j in (0, 1):
            ax.plot(run["t"], np.rad2deg(run["qdot"][:, j]), label=f"joint {j + 1}")
    else:
        ax.text(
            0.5,
            0.5,
            f"no predictive run with t~ = {tt} s\nin this results directory",
            ha="center",
            va="center",
            transform=ax.transAxes,
            color="0.4",
        )
    ax.set(
        xlabel="t [s]",
        ylabel="angular velocity [deg/s]",
        title=f"{scenario}: joint velocities, predictive, t~ = {tt} s",
    )
    _legend(fig, ax)
    return fig


def event_figure(res: PaperResults, scenario: str = "straight", tt: float = 1.2, seed: int = 0):  # noqa: ANN201
    """Claim 3 against what a preview past the path's end counts for: one panel per ``preview_end``
    reading found (printed mask, Kv 0.3, no tool, ideal plant), the largest period-to-period change
    of the commanded joint velocity (over the joints) of each controller's run of ``seed``, with the
    time the last preview leaves the path (end - t~) and the paper's t = 9 s marked."""
    rules = [r.preview_end for r in res.readings(scenario) if r == replace(DEFAULT_BUNDLE, preview_end=r.preview_end)]
    plt = pyplot()
    fig, axes = plt.subplots(
        len(rules) or 1, 1, figsize=(11, 2.6 * max(len(rules), 1)), sharex=True, squeeze=False, constrained_layout=True
    )
    for ax, rule in zip(axes[:, 0], rules, strict=False):
        end = None
        for name in ("multipreview", "predictive"):
            b = DEFAULT_BUNDLE
            sel = res.select(
                scenario, name, b.plant, tt, joints=b.joints, preview_end=rule, kv=b.kv, duration=b.duration
            )
            sel = sel[(sel["seed"] == seed) & np.isclose(sel["tool_length"], 0.0)]
            if not len(sel):
                continue
            run = res.run(str(sel["case_id"].iloc[0]))
            end = res.scenario(run).trajectory.duration
            dv = np.abs(np.diff(run["qdot"], axis=0)).max(axis=1)
            ax.plot(run["t"][1:], dv, label=name, lw=1.2)
        if end is not None:
            ax.axvline(end - tt, color="k", ls="--", lw=1, label="end - t~ (the last preview leaves the path)")
        ax.axvline(9.0, color="0.5", ls=":", lw=1, label="t = 9 s (the paper)")
        ax.set(ylabel="max |dq_dot| [rad/s]", title=f'preview_end = "{rule}"', yscale="log")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{scenario}: velocity changes per period, t~ = {tt} s, seed {seed}")
    _legend(fig, axes)
    return fig


def _index_panels(key: str):  # noqa: ANN202
    """A 2 x 2 figure (one panel per t~) for index ``key``, refused unless one of INDEX_KEYS."""
    if key not in INDEX_KEYS:
        raise UnknownNameError(f"key: unknown index {key!r}; valid: {', '.join(INDEX_KEYS)}")
    return pyplot().subplots(2, 2, figsize=(12.5, 7), sharex=True, constrained_layout=True)


def index_figure(res: PaperResults, scenario: str, key: str, plant: str = "ideal"):  # noqa: ANN201
    """AMSIP or AMSI (``key``: "amsip", "amsi" or "omega") over time, mean and +-1 std band over
    the seeds, both controllers, per t~ (Figs. 10, 25)."""
    fig, axes = _index_panels(key)
    found = []
    for ax, tt in zip(axes.flat, INTERVALS, strict=True):
        for name, color in (("multipreview", "C0"), ("predictive", "C3")):
            sel = res.select(scenario, name, plant, tt)
            series = [res.run(str(c))[key] for c in sel["case_id"]]
            if not series:
                continue
            n = min(len(s) for s in series)
            Y = np.array([s[:n] for s in series])
            t = res.run(str(sel["case_id"].iloc[0]))["t"][:n]
            found.append(tt)
            ax.plot(t, Y.mean(0), color=color, label=f"{name} (mean)")
            if len(series) > 1:  # a band of one run would be a line of zero width: none
                ax.fill_between(t, Y.mean(0) - Y.std(0), Y.mean(0) + Y.std(0), color=color, alpha=0.2)
        a, b = (len(res.select(scenario, n, plant, tt)) for n in ("multipreview", "predictive"))
        runs = f"{a} run{'s' if a != 1 else ''} each" if a == b else f"{a} multipreview, {b} predictive runs"
        ax.set(title=f"t~ = {tt} s ({runs})", ylabel=key.upper())
    _finish(axes, found)
    _legend(fig, axes)
    fig.suptitle(f"{scenario}: mean {key.upper()} over the runs (band: +-1 standard deviation over seeds)")
    return fig


def difference_figure(res: PaperResults, scenario: str, key: str, plant: str = "ideal"):  # noqa: ANN201
    """The paired difference of AMSIP or AMSI (``key``) over time, predictive - Multi-Preview of
    the runs that share a seed, relative to Multi-Preview's mean over the run: the mean over the
    seeds and its 95 % t band, per t~ (Figs. 10, 25 as paired differences)."""
    from scipy import stats

    fig, axes = _index_panels(key)
    found = []
    for ax, tt in zip(axes.flat, INTERVALS, strict=True):
        mp, pr = (res.select(scenario, n, plant, tt).set_index("seed") for n in ("multipreview", "predictive"))
        seeds = sorted(set(mp.index) & set(pr.index))
        if not seeds:
            continue
        a = [res.run(str(mp.loc[s, "case_id"]))[key] for s in seeds]
        b = [res.run(str(pr.loc[s, "case_id"]))[key] for s in seeds]
        n = min(len(x) for x in a + b)
        A, B = np.array([x[:n] for x in a]), np.array([x[:n] for x in b])
        D = 100 * (B - A) / A.mean()
        t = res.run(str(mp.loc[seeds[0], "case_id"]))["t"][:n]
        found.append(tt)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot(t, D.mean(0), color="C3", label="mean paired difference")
        if len(seeds) > 1:
            half = stats.t.ppf(0.975, len(seeds) - 1) * D.std(0, ddof=1) / np.sqrt(len(seeds))
            ax.fill_between(t, D.mean(0) - half, D.mean(0) + half, color="C3", alpha=0.2, label="95 % interval")
        ax.set(title=f"t~ = {tt} s ({len(seeds)} seeds)", ylabel=f"{key.upper()} difference [%]")
    _finish(axes, found)
    _legend(fig, axes)
    fig.suptitle(
        f"{scenario}: predictive - Multi-Preview {key.upper()}, paired by seed, in % of Multi-Preview's run mean"
    )
    return fig


def scene_figure(res: PaperResults, scenario: str, plant: str = "ideal"):  # noqa: ANN201
    """The scene with the arm's shape at five instants and the hand path (Figs. 4, 6, 18): the first
    Multi-Preview run of the longest t~ there is."""
    run = next((r for tt in INTERVALS if (r := _first(res, scenario, "multipreview", plant, tt)) is not None), None)
    if run is None:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(8, 2), constrained_layout=True)
        ax.text(0.5, 0.5, f"no multipreview run of {scenario} in these results", ha="center", va="center", color="0.4")
        ax.set_axis_off()
        return fig
    end = float(run["t"][-1])
    return arm_figure(run, res.scenario(run), times=tuple(np.round(np.linspace(0.0, end, 5), 2)))


def omega_figure(res: PaperResults, scenario: str, plant: str = "ideal"):  # noqa: ANN201
    """omega of the actual and of the predicted configurations, per t~ (Figs. 11, 13, 15, 17, 23, 24):
    Eq. 13's q^ as computed, not clipped to the joint limits (the rule of the omega prediction error
    in ``redopt.paper.reproduction``)."""
    fig, axes, panels = _predictive_panels(res, scenario, plant)
    for ax, tt, run in panels:
        robot = res.robot(run)
        ax.plot(run["t"], run["omega"], "k", lw=2, label="omega(q(t))")
        for i in range(3):
            q_hat = run.info["q_hat"][:, i]
            ax.plot(run["t"], omega(robot, q_hat), lw=1, label=f"omega(q^(t{i + 1}*))")
        ax.set(title=f"t~ = {tt} s", ylabel="omega")
    _finish(axes, [tt for _, tt, _ in panels])
    _legend(fig, axes)
    fig.suptitle(f"{scenario}: manipulability of actual and predicted configurations")
    return fig


def paper_figures(res: PaperResults, out: Path, plant: str = "ideal", root: Path | None = None) -> list[Path]:
    """Draw every figure of the reproduction into ``out`` (under ``root``, default ``out``: see
    :func:`redopt.plot.save_figure`); return the files."""
    jobs = [
        ("scene_straight.png", lambda: scene_figure(res, "straight", plant)),
        ("scene_curve.png", lambda: scene_figure(res, "curve", plant)),
        ("amsip_difference_straight.png", lambda: difference_figure(res, "straight", "amsip", plant)),
        ("amsi_difference_curve.png", lambda: difference_figure(res, "curve", "amsi", plant)),
        ("angles_straight_q1.png", lambda: angle_figure(res, "straight", 0, plant)),
        ("angles_straight_q2.png", lambda: angle_figure(res, "straight", 1, plant)),
        ("velocity_straight.png", lambda: velocity_figure(res, "straight", plant)),
        ("amsip_straight.png", lambda: index_figure(res, "straight", "amsip", plant)),
        ("omega_straight.png", lambda: omega_figure(res, "straight", plant)),
        ("angles_curve_q1.png", lambda: angle_figure(res, "curve", 0, plant)),
        ("angles_curve_q2.png", lambda: angle_figure(res, "curve", 1, plant)),
        ("amsi_curve.png", lambda: index_figure(res, "curve", "amsi", plant)),
        ("omega_curve.png", lambda: omega_figure(res, "curve", plant)),
    ]
    files = []
    for name, make in jobs:
        files.append(save_figure(make(), out / name, out if root is None else root, dpi=90))
    return files
