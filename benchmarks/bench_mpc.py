"""Median and p95 of the MPC resolver's step (closed loop, the harness's own timing) for N = 5, 10,
20 with each solver, on `straight` and on `cluttered` (clearance constraints active from 4 s on).

Run: ``python benchmarks/bench_mpc.py [--steps 120] [--compiled]``. Goal: N = 10 with the default
solver (IPOPT), median under 10 ms and p95 under 30 ms (the control period). ``--compiled`` adds
rows with the NLP compiled to C (compiled once per problem, cached). sqpmethod at N = 20 on
`cluttered` is skipped (far beyond the control period). docs/resolvers.md (The MPC resolver) has
the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import platform

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=120, help="periods per run (cluttered: from t = 4 s)")
    ap.add_argument("--compiled", action="store_true", help="also time the NLP compiled to C")
    args = ap.parse_args()
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; {args.steps} steps per run")
    print(
        f"{'scene':9s} {'solver':10s} {'N':>3s} | {'median [ms]':>11s} {'p95 [ms]':>9s} "
        "| failed solves | iterations | RMS [m]"
    )
    variants = [("ipopt", False), ("sqpmethod", False)] + ([("ipopt", True)] if args.compiled else [])
    for scene, start in (("straight", 0.0), ("cluttered", 4.0)):
        sc = redopt.load_scenario(scene)
        sc = dataclasses.replace(sc, duration=start + args.steps * sc.h)
        for solver, compiled in variants:
            for N in (5, 10, 20):
                if scene == "cluttered" and solver == "sqpmethod" and N == 20:
                    print(f"{scene:9s} {solver:10s} {N:3d} | skipped: over 1 s per step (qrqp with many active rows)")
                    continue
                with contextlib.redirect_stdout(io.StringIO()):
                    run = simulate(sc, registry.make("mpc", horizon=N, solver=solver, compile=compiled))
                keep = run["t"] >= start
                t = run["compute_time"][keep][3:] * 1e3
                m = redopt.metrics(run)
                label = solver + (" (C)" if compiled else "")
                print(
                    f"{scene:9s} {label:10s} {N:3d} | {np.median(t):11.1f} {np.percentile(t, 95):9.1f} | "
                    f"{int(run.info['mpc_failed'].sum()):4d} of {run.steps:3d} | "
                    f"{np.mean(run.info['mpc_iterations'][keep]):10.1f} | {m['tracking_rms_m']:.1e}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
