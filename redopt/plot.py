"""Figures of runs (matplotlib, headless 'Agg' backend unless one is already chosen)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .run import Run

__all__ = ["run_figure", "save_run_figure"]


def _pyplot() -> Any:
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
    plt = _pyplot()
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
    d = run["distance"]
    links = np.asarray(run.pair_links)
    for li, name in enumerate(run.link_names):
        sel = links == li
        if d.size and np.any(sel):
            a.plot(t, d[:, sel].min(axis=1), label=name)
    a.axhline(0, color="r", lw=0.8)
    a.set(xlabel="t [s]", ylabel="min distance [m]", title="clearance per link")
    a.legend()
    fig.suptitle(f"{run.scenario} / {run.resolver} (seed {run.seed}, plant {run.plant}): {run.status}")
    return fig


def save_run_figure(run: Run, path: str | Path) -> Path:
    """Draw :func:`run_figure` into ``path`` (PNG) and close it."""
    plt = _pyplot()
    fig = run_figure(run)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
