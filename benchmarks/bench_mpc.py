"""Median and p95 of the MPC resolver's step on `straight` (closed loop, the harness's own timing)
for N = 5, 10, 20 (IPOPT, the only solver offered for now).

Run: ``python benchmarks/bench_mpc.py``. Goal: N = 10 with the default solver, median under 10 ms
and p95 under 30 ms (the control period).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import platform

import numpy as np

import redopt
from redopt import resolvers
from redopt.simulate import simulate


def main(steps: int = 60) -> None:
    sc = dataclasses.replace(redopt.load_scenario("straight"), duration=steps * 0.03)
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; {steps} steps of straight")
    print(f"{'solver':10s} {'N':>3s} | {'median [ms]':>11s} {'p95 [ms]':>9s} | failed solves | track RMS [m]")
    for solver in ("ipopt",):
        for N in (5, 10, 20):
            with contextlib.redirect_stdout(io.StringIO()):
                run = simulate(sc, resolvers.make("mpc", horizon=N, solver=solver))
            t = run["compute_time"][3:] * 1e3
            m = redopt.metrics(run)
            print(
                f"{solver:10s} {N:3d} | {np.median(t):11.1f} {np.percentile(t, 95):9.1f} | "
                f"{int(run.info['mpc_failed'].sum()):4d} of {run.steps:3d} | {m['tracking_rms_m']:.2e}"
            )


if __name__ == "__main__":
    main()
