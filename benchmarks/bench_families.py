"""Step times of the method families hqp, cbf and mppi beside qp, mpc and the paper's GA, closed
loop over whole scenes (the harness's own timing: a step plus one evaluation of its law), each as a
ratio to ``qp`` and to ``mpc`` measured in the same run on the same scene.

The look-ahead is matched: ``mpc`` at its default N = 10 stages of one period h, ``mppi`` at
N = 10 stages of h, ``multipreview`` with p = 10 previews t~ = h apart: ten stages, 0.3 s, each
(``mppi`` also at its default, 8 stages of 4 h).

Run: ``python benchmarks/bench_families.py [--scenes a,b,...] [--repeats R]``; about 5 minutes on 2
cores from a warm cache (the first run compiles each scene's kernels once). docs/resolvers.md
(Method families) has the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import platform

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import simulate

SCENES = ("straight", "cluttered", "panda_pick")
HORIZON = 10
"""Stages of look-ahead of every predictive resolver here (each one period h)."""


def settings(h: float) -> dict[str, dict[str, object]]:
    """The resolvers and their settings (label -> name and parameters) for a scene of period h."""
    return {
        "qp": {"name": "qp"},
        "mpc": {"name": "mpc", "horizon": HORIZON},
        "hqp": {"name": "hqp"},
        "cbf(pinv)": {"name": "cbf", "nominal": "pinv"},
        "cbf(qp)": {"name": "cbf", "nominal": "qp"},
        "mppi": {"name": "mppi", "horizon": HORIZON, "steps_per_stage": 1},
        "mppi (default: 8 x 4 h)": {"name": "mppi"},
        "multipreview": {"name": "multipreview", "count": HORIZON, "interval": h},
    }


def median_step(scene: str, spec: dict[str, object], repeats: int) -> tuple[float, float]:
    """(median over repeats of the run's median step time [us], that of its 95th percentile)."""
    sc = redopt.load_scenario(scene)
    params = {k: v for k, v in spec.items() if k != "name"}
    medians, p95s = [], []
    for seed in range(repeats):
        with contextlib.redirect_stdout(io.StringIO()):
            run = simulate(sc, registry.make(str(spec["name"]), **params), seed=seed)
        t = np.asarray(run["compute_time"])[3:] * 1e6  # the first steps warm caches
        medians.append(float(np.median(t)))
        p95s.append(float(np.percentile(t, 95)))
    return float(np.median(medians)), float(np.median(p95s))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    parser.add_argument("--repeats", type=int, default=3, help="runs (seeds) per resolver and scene")
    args = parser.parse_args()
    print(f"{platform.processor() or platform.machine()}, numpy {np.__version__}, redopt {redopt.__version__}")
    print("| scene | resolver | step median [us] | p95 [us] | / qp | / mpc |")
    print("| --- | --- | --- | --- | --- | --- |")
    for scene in args.scenes.split(","):
        h = redopt.load_scenario(scene).h
        times = {label: median_step(scene, spec, args.repeats) for label, spec in settings(h).items()}
        qp, mpc = times["qp"][0], times["mpc"][0]
        for label, (median, p95) in times.items():
            print(f"| {scene} | {label} | {median:.0f} | {p95:.0f} | {median / qp:.2f} | {median / mpc:.2f} |")


if __name__ == "__main__":
    main()
