"""Figures of runs (matplotlib, headless 'Agg' backend unless one is already chosen)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .run import Run

__all__ = ["pyplot", "run_figure", "save_run_figure", "draw_arm", "arm_figure", "save_animation"]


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


def run_figure(run: Run) -> Any:
    """Four panels: hand path vs target (x-y), tracking error, AMSIP and omega, clearance per link."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    t = run["t"]
    hand, target = run["hand"], run["target"]
    a = ax[0, 0]
    a.plot(target[:, 0], target[:, 1], "k--", lw=1, label="target r_d")
    a.plot(hand[:, 0], hand[:, 1], lw=1.5, label="hand")
    a.set(xlabel="x [m]", ylabel="y [m]", title="hand path (top view)")
    a.axis("equal")
    a.legend()
    a = ax[0, 1]
    err = np.linalg.norm(hand - target, axis=-1)
    a.semilogy(t, np.maximum(err, 1e-12))
    a.set(xlabel="t [s]", ylabel="|r - r_d| [m]", title="tracking error")
    a = ax[1, 0]
    a.semilogy(t, np.maximum(run["amsip"], 1e-12), label="AMSIP")
    a.semilogy(t, run["amsi"], label="AMSI", alpha=0.7)
    a.set(xlabel="t [s]", ylabel="AMSI, AMSIP", title="AMSI, AMSIP and omega")
    b = a.twinx()
    b.plot(t, run["omega"], "g:", label="omega")
    b.set_ylabel("omega", color="g")
    a.legend(loc="upper left")
    a = ax[1, 1]
    for name, clearance in run.link_clearance().items():
        if clearance.size:
            a.plot(t, clearance, label=name)
    a.axhline(0, color="r", lw=0.8)
    a.set(xlabel="t [s]", ylabel="min distance [m]", title="clearance per link")
    a.legend()
    fig.suptitle(f"{run.scenario} / {run.resolver} (seed {run.seed}, plant {run.plant}): {run.status}")
    return fig


def save_run_figure(run: Run, path: str | Path) -> Path:
    """Draw :func:`run_figure` into ``path`` (PNG) and close it."""
    plt = pyplot()
    fig = run_figure(run)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _body_surface(ax: Any, body: Any, color: str) -> None:
    """Draw a body of the world on a 3-D axis (its shape's outline, in the base frame)."""
    R, c = np.asarray(body.rotation), np.asarray(body.position)
    for line in body.shape.outline():
        world = line @ R.T + c
        ax.plot(world[:, 0], world[:, 1], world[:, 2], color=color, lw=0.6, alpha=0.7)


def draw_arm(ax: Any, robot: Any, q: Any, world: Any = None, color: str = "C0", alpha: float = 1.0) -> None:
    """Draw the arm at q (links as thick lines through the distinct frame origins, joints as dots)
    and, if given, the world's bodies (targets green, obstacles grey) on a 3-D axis."""
    O = robot.frame_origins(q)
    for link in robot.links:
        a, b = O[link.start], O[link.end]
        ax.plot(
            *zip(a, b, strict=True), color=color, lw=max(1.0, 60 * link.radius), alpha=alpha, solid_capstyle="round"
        )
    P = robot.point_positions(q)
    ax.scatter(P[:, 0], P[:, 1], P[:, 2], color="k", s=12, alpha=alpha)
    if world is not None:
        for body in world.bodies:
            _body_surface(ax, body, "tab:green" if body.role == "target" else "0.5")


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
