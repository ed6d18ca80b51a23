"""Figures of runs (matplotlib, headless 'Agg' backend unless one is already chosen)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .errors import RedoptError
from .files import atomic_path
from .metrics import metrics
from .run import Run

__all__ = [
    "pyplot",
    "run_figure",
    "run_scenario",
    "save_run_figure",
    "legend_outside",
    "draw_arm",
    "arm_figure",
    "save_animation",
    "save_figure",
    "TARGET_COLOR",
    "OBSTACLE_COLOR",
]


def pyplot() -> Any:
    """``matplotlib.pyplot``, on the headless 'Agg' backend unless an interactive or inline one is in use."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # a backend already in use (e.g. in a notebook) stays
            pass
    import matplotlib.pyplot as plt

    return plt


TARGET_COLOR = "tab:green"
"""Colour of target objects in every figure."""
OBSTACLE_COLOR = "0.45"
"""Colour of obstacles in every figure."""


def legend_outside(ax: Any, **kwargs: Any) -> Any:
    """A legend to the right of ``ax``, outside it, so that it never hides data (none if nothing is labelled)."""
    if not ax.get_legend_handles_labels()[0]:
        return None
    kwargs.setdefault("fontsize", 8)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)


def run_scenario(run: Run, perturb: Mapping[str, float] | str | None = None) -> Any:
    """The scene instance ``run`` ran on (``redopt.replay.rebuild_scenario``: the scenario text it
    recorded, else its file), at the run's seed, perturbed as ``perturb`` says (a suite's
    ``[perturb]``, e.g. the results table's ``perturb`` column, a dict or its JSON text) or, if
    None, as the run records (``run.perturb``: a bench case's draw; None there too: the file's own
    ``[perturb]``, what ``redopt run`` ran). ConfigError if it does not load."""
    from .replay import rebuild_scenario

    if isinstance(perturb, str):
        perturb = json.loads(perturb) if perturb.strip() else {}
    return rebuild_scenario(run, perturb="run" if perturb is None else perturb)


def _top_view(ax: Any, run: Run, world: Any) -> None:
    """Hand path and target path on the x-y plane, with the bodies' outlines projected on it."""
    hand, target = run["hand"], run["target"]
    drawn: set[str] = set()
    if world is not None:
        for body in world.bodies:
            R, c = np.asarray(body.rotation), np.asarray(body.position)
            lines = [line @ R.T + c for line in body.shape.outline()]
            color = TARGET_COLOR if body.role == "target" else OBSTACLE_COLOR
            role = "target object" if body.role == "target" else "obstacle"
            xy = np.concatenate(lines)[:, :2]
            try:  # the shapes are convex: the hull of the projected outline is the silhouette
                hull = xy[ConvexHull(xy).vertices]
                ax.fill(hull[:, 0], hull[:, 1], color=color, alpha=0.25, lw=0, label=None if role in drawn else role)
                drawn.add(role)
            except QhullError:  # a degenerate outline (a flat body seen edge-on): its lines only
                pass
            for line in lines:
                ax.plot(line[:, 0], line[:, 1], color=color, lw=0.5, alpha=0.8)
            z = np.concatenate(lines)[:, 2]
            ax.text(
                c[0], c[1], f"{body.name}\nz {z.min():.2f} to {z.max():.2f}", fontsize=6.5, ha="center", va="center"
            )
    # the paths above the bodies' names (zorder 3), so that no text hides them
    ax.plot(hand[:, 0], hand[:, 1], color="C0", lw=2, alpha=0.8, label="hand", zorder=4)
    ax.plot(target[:, 0], target[:, 1], "k--", lw=1, label="target path r_d", zorder=5)
    if len(hand):
        ax.plot(*hand[0, :2], "o", color="C0", ms=5, label="hand at t = 0", zorder=5)
    ax.plot(0.0, 0.0, "k+", ms=8, label="arm base")
    title = "hand path (top view; bodies projected)"
    if world is None:
        title = "hand path (top view; scene not found: bodies not drawn)"
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    legend_outside(ax)


def run_figure(run: Run, scenario: Any = None) -> Any:
    """Six panels: the hand path seen from above among the scene's bodies, tracking error and
    compute time per step (log scales: they span decades), AMSI and AMSIP (log), omega, and the
    clearance of each link. ``scenario`` draws its bodies; None loads the run's own
    (:func:`run_scenario`, the file's own perturbation): pass the instance for a run of a suite
    that perturbs its scenes (``run_scenario(run, row["perturb"])``)."""
    plt = pyplot()
    if scenario is None:
        try:
            scenario = run_scenario(run)
        except RedoptError:  # the scene's file is gone or no longer loads: the figure says so
            scenario = None
    world = scenario.world if scenario is not None else None
    fig, ax = plt.subplots(2, 3, figsize=(16, 8.2), constrained_layout=True)
    t = run["t"]
    hand, target = run["hand"], run["target"]
    _top_view(ax[0, 0], run, world)
    a = ax[0, 1]
    err = np.linalg.norm(hand - target, axis=-1)
    a.semilogy(t, np.maximum(err, 1e-12), label="position")
    a.set(
        xlabel="t [s]",
        ylabel="|r - r_d| [m]",
        title=f"tracking error (max {_si(err.max() if err.size else np.nan, 'm')})",
    )
    angle = run.arrays.get("orientation_error", np.zeros(0))
    if angle.size and np.any(angle > 0):  # a pose task: the angle to the target rotation too
        b = a.twinx()
        b.semilogy(t, np.maximum(angle, 1e-15), color="C1", lw=0.9, label="orientation")
        b.set_ylabel("orientation error [rad]", color="C1")
        a.set_title(f"tracking error (max {_si(err.max(), 'm')}, {_si(angle.max(), 'rad')})")
    a = ax[0, 2]
    ct = np.asarray(run["compute_time"], dtype=float)  # NaN in a period without a sample: a gap
    a.semilogy(t, np.maximum(ct, 1e-9), lw=0.8, label="step")
    a.axhline(run.h, color="r", lw=1, label=f"period h = {run.h * 1e3:g} ms")
    misses = int(metrics(run)["deadline_misses"])
    a.set(xlabel="t [s]", ylabel="compute time [s]", title=f"compute time per step ({misses} deadline misses)")
    legend_outside(a)
    a = ax[1, 0]
    amsip = run["amsip"]
    a.semilogy(t, np.where(run["amsi"] > 0, run["amsi"], np.nan), label="AMSI")
    a.semilogy(t, np.where(amsip > 0, amsip, np.nan), label="AMSIP")
    zero = [(t[i], t[min(j, len(t) - 1)]) for i, j in _runs_of(amsip <= 0)]
    for k, (t0, t1) in enumerate(zero):
        a.axvspan(t0, t1, color="r", alpha=0.12, lw=0, label="AMSIP = 0 (contact)" if k == 0 else None)
    a.set(xlabel="t [s]", ylabel="index", title="AMSI and AMSIP")
    legend_outside(a)
    a = ax[1, 1]
    a.plot(t, run["omega"], color="C2")
    a.set(xlabel="t [s]", ylabel="omega", title="hand manipulability omega")
    a = ax[1, 2]
    for name, clearance in run.link_clearance().items():
        if clearance.size:
            a.plot(t, clearance * 1e3, label=name)
    a.axhline(0, color="r", lw=0.8, label="contact")
    a.set(xlabel="t [s]", ylabel="min distance [mm]", title="clearance per link (below 0: inside a body)")
    legend_outside(a)
    d = run["distance"]
    contact = int(np.sum(np.any(d <= 0, axis=-1))) if d.size else 0
    depth = f", deepest {d.min() * 1e3:.1f} mm" if contact else ""
    fig.suptitle(
        f"{run.scenario} / {run.resolver} (seed {run.seed}, plant {run.plant}): {run.status}"
        + (f" {run.reason}" if run.reason else "")
        + f"; {contact} collision steps{depth}"
    )
    return fig


def _runs_of(mask: Any) -> list[tuple[int, int]]:
    """(start, end) index pairs of the runs of True in ``mask``, end exclusive."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return [(int(i), int(j)) for i, j in zip(edges[::2], edges[1::2], strict=True)]


def _si(x: float, unit: str) -> str:
    """``x`` with an SI prefix, e.g. 1.2e-6 m -> "1.2 um"."""
    if not np.isfinite(x):
        return "n/a"
    for scale, prefix in ((1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n")):
        if abs(x) >= scale:
            return f"{x / scale:.3g} {prefix}{unit}"
    return f"{x:.3g} {unit}"


def save_figure(fig: Any, path: str | Path, root: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` (a path that starts with ``root``, or an absolute one) whole
    (:func:`redopt.files.atomic_path`: no link followed, nothing outside ``root``), in the format of
    the path's suffix, and close it."""
    target = Path(path)
    try:
        with atomic_path(os.path.abspath(target), root) as tmp:
            fig.savefig(tmp, dpi=dpi, format=target.suffix.lstrip(".") or "png")
    finally:
        pyplot().close(fig)
    return target


def save_run_figure(run: Run, path: str | Path, scenario: Any = None, root: str | Path | None = None) -> Path:
    """Draw :func:`run_figure` into ``path`` (PNG) under ``root`` (default: its folder) and close it."""
    return save_figure(run_figure(run, scenario), path, Path(path).parent if root is None else root, dpi=110)


def _body_surface(ax: Any, body: Any, color: str) -> None:
    """Draw a body of the world on a 3-D axis (its shape's outline, in the base frame)."""
    R, c = np.asarray(body.rotation), np.asarray(body.position)
    for line in body.shape.outline():
        world = line @ R.T + c
        ax.plot(world[:, 0], world[:, 1], world[:, 2], color=color, lw=0.6, alpha=0.7)


def draw_arm(ax: Any, robot: Any, q: Any, world: Any = None, color: str = "C0", alpha: float = 1.0) -> None:
    """Draw the arm at q (links as thick lines through the distinct frame origins, joints as dots)
    and, if given, the world's bodies (targets green, obstacles grey) on a 3-D axis."""
    ends = robot.link_ends(robot.fk(q))
    for link, (a, b) in zip(robot.links, ends, strict=True):
        ax.plot(
            *zip(a, b, strict=True), color=color, lw=max(1.0, 60 * link.radius), alpha=alpha, solid_capstyle="round"
        )
    P = robot.point_positions(q)
    ax.scatter(P[:, 0], P[:, 1], P[:, 2], color="k", s=12, alpha=alpha)
    if world is not None:
        for body in world.bodies:
            _body_surface(ax, body, TARGET_COLOR if body.role == "target" else OBSTACLE_COLOR)


def arm_figure(run: Run, scenario: Any, times: Any = (0.0, 2.5, 5.0, 7.5, 10.0)) -> Any:
    """The arm at chosen instants [s] of a run among its bodies, with the hand path (like Fig. 6)."""
    plt = pyplot()
    fig = plt.figure(figsize=(8, 7), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    t = run["t"]
    for i, ti in enumerate(times):
        k = int(np.clip(np.searchsorted(t, ti), 0, len(t) - 1))
        draw_arm(ax, scenario.robot, run["q"][k], scenario.world if i == 0 else None, color=f"C{i % 10}", alpha=0.9)
    tgt = run["target"]
    ax.plot(tgt[:, 0], tgt[:, 1], tgt[:, 2], "k--", lw=1, label="target path")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", xlim=(-0.3, 0.9), ylim=(-0.6, 0.6), zlim=(0, 1.2))
    ax.set_box_aspect((1.2, 1.2, 1.2))
    ax.set_title(f"{run.scenario} / {run.resolver}: arm at t = " + ", ".join(f"{x:g}" for x in times) + " s")
    return fig


def save_animation(run: Run, scenario: Any, path: str | Path, every: int = 10, fps: int = 10) -> Path:
    """Write a GIF of the arm moving among the bodies (one frame every ``every`` steps)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    plt = pyplot()
    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    frames = list(range(0, run.steps, every))

    def show(k: int) -> None:
        ax.cla()
        draw_arm(ax, scenario.robot, run["q"][k], scenario.world)
        tgt = run["target"]
        ax.plot(tgt[:, 0], tgt[:, 1], tgt[:, 2], "k--", lw=1)
        ax.set(
            xlim=(-0.3, 0.9),
            ylim=(-0.6, 0.6),
            zlim=(0, 1.2),
            title=f"{run.scenario} / {run.resolver}, t = {run['t'][k]:.2f} s",
        )

    anim = FuncAnimation(fig, show, frames=frames)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return Path(path)
