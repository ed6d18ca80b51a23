"""Time the whole `step` of the QP resolver (kinematics, FCL distances, QP build and solve) per
backend: on `cluttered` with everything on, and on `straight` with the collision rows and the
objective off (the plain position task with joint limits that pink and mink solve).

Run: ``python benchmarks/bench_qp.py``. Goals: median under 250 us on `cluttered` for the default
backend; on the plain task no slower than pink or mink (docs/resolvers.md, The QP resolver, has
their figure and this script's). Last, the period guard's cost: DAQP on `cluttered` and `crossing`
with the guard on (the default) and off, interleaved over 3 rounds, and their ratio.
"""

from __future__ import annotations

import dataclasses
import platform
import time
import warnings

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import simulate
from solvers.qp import installed_backends


def step_times(scenario: str, steps: int | None = None, **params: object) -> tuple[np.ndarray, int]:
    """Per-step compute times of a closed-loop run (the harness's own timing) and its fallbacks."""
    sc = redopt.load_scenario(scenario)
    if steps is not None:
        sc = dataclasses.replace(sc, duration=steps * sc.h)
    run = simulate(sc, registry.make("qp", **params))
    return run["compute_time"][5:], int(run.info["qp_fallback"].sum())


def main() -> None:
    warnings.simplefilter("ignore")  # qpsolvers' notes on dense matrices for sparse backends
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}")
    print("compute time per step, median / p95 [us] (fallbacks); hold: the QP's q_dot held over the period,")
    print("law: the default feedback law (its evaluation at t is part of the timed command)")
    head = ["cluttered, all on, law", "cluttered, all on, hold", "straight, plain, hold"]
    print(f"{'backend':10s} | " + " | ".join(f"{h:>24s}" for h in head))
    for backend in installed_backends():
        t0 = time.perf_counter()
        cases = [
            step_times("cluttered", backend=backend),
            step_times("cluttered", backend=backend, hold=True),
            step_times("straight", 150, backend=backend, collisions=False, objective="none", hold=True),
        ]
        cells = [f"{np.median(t) * 1e6:6.0f} / {np.percentile(t, 95) * 1e6:6.0f} ({fb})" for t, fb in cases]
        print(f"{backend:10s} | " + " | ".join(f"{c:>24s}" for c in cells) + f"   ({time.perf_counter() - t0:.1f} s)")
    print("the period guard (daqp, law), median step [us] over 3 interleaved rounds: on / off = ratio")
    for scene in ("cluttered", "crossing"):
        on: list[np.ndarray] = []
        off: list[np.ndarray] = []
        for _ in range(3):
            on.append(step_times(scene)[0])
            off.append(step_times(scene, guard=False)[0])
        a, b = float(np.median(np.concatenate(on))), float(np.median(np.concatenate(off)))
        print(f"{scene:10s} | {a * 1e6:6.0f} / {b * 1e6:6.0f} = {a / b:.2f}")


if __name__ == "__main__":
    main()
