"""Median and p95 of the MPC resolver's step (closed loop, the harness's own timing) at N = 10 with
IPOPT, the NLP compiled to C (the default, ``compile = true``) and on CasADi's virtual machine, on
`straight` and on `cluttered` (clearance constraints active from 4 s on); ``--all`` adds N = 5
and 20 and sqpmethod (sqpmethod at N = 20 on `cluttered` is skipped: far beyond the control period).

Run: ``python benchmarks/bench_mpc.py [--steps 120] [--all]``. Goals: N = 10 on
`cluttered` compiled, median under 3 ms and p95 under 10 ms; the compile once per scene and
horizon (cached, announced on stderr), shared by the weights (NLP parameters). Each NLP compile
on a cold cache takes 30 s or more; the script runs in under 2 minutes on a warm one.
docs/resolvers.md (The MPC resolver) has the figures.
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
    ap.add_argument("--all", action="store_true", help="also N = 5 and 20, and sqpmethod")
    args = ap.parse_args()
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; {args.steps} steps per run")
    print(
        f"{'scene':9s} {'solver':14s} {'N':>3s} | {'median [ms]':>11s} {'p95 [ms]':>9s} "
        "| failed solves | iterations | RMS [m]"
    )
    variants = [("ipopt", True), ("ipopt", False)] + ([("sqpmethod", True)] if args.all else [])
    horizons = (5, 10, 20) if args.all else (10,)
    goal: dict[bool, tuple[float, float]] = {}
    for scene, start in (("straight", 0.0), ("cluttered", 4.0)):
        sc = redopt.load_scenario(scene)
        sc = dataclasses.replace(sc, duration=start + args.steps * sc.h)
        for solver, compiled in variants:
            for N in horizons:
                if scene == "cluttered" and solver == "sqpmethod" and N == 20:
                    print(f"{scene:9s} {solver:14s} {N:3d} | skipped: over 1 s per step (qrqp with many active rows)")
                    continue
                with contextlib.redirect_stdout(io.StringIO()):
                    run = simulate(sc, registry.make("mpc", horizon=N, solver=solver, compile=compiled))
                keep = run["t"] >= start
                t = run["compute_time"][keep][3:] * 1e3
                m = redopt.metrics(run)
                label = solver + (" (C)" if compiled else " (VM)")
                if scene == "cluttered" and solver == "ipopt" and N == 10:
                    goal[compiled] = (float(np.median(t)), float(np.percentile(t, 95)))
                print(
                    f"{scene:9s} {label:14s} {N:3d} | {np.median(t):11.1f} {np.percentile(t, 95):9.1f} | "
                    f"{int(run.info['mpc_failed'].sum()):4d} of {run.steps:3d} | "
                    f"{np.mean(run.info['mpc_iterations'][keep]):10.1f} | {m['tracking_rms_m']:.1e}",
                    flush=True,
                )
    (med, p95), (vm_med, _) = goal[True], goal[False]
    verdict = "met" if med < 3.0 and p95 < 10.0 else "MISSED"
    print(
        f"goal: cluttered, N = 10, compiled: median under 3 ms and p95 under 10 ms: {med:.1f} ms and "
        f"{p95:.1f} ms, {verdict}; compiled / VM median = {med / vm_med:.2f}"
    )


if __name__ == "__main__":
    main()
