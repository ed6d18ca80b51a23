"""Time the plain task: our `qp` with its collision rows and objective off against pink and mink
(and drake, if installed) with their collisions off, on `straight` (the PA10, a position task with
joint position and speed limits, DAQP for the QP peers).

One process, one machine, one run: the resolvers take turns, round after round (the order rotates),
each round a closed-loop run of STEPS periods timed by the harness (``Run["compute_time"]``, the
whole ``step``); the medians pool every round. Prints each median and p95 and the ratios
qp / pink and qp / mink. Run: ``python benchmarks/bench_peers.py [ROUNDS]`` on a quiet machine
(docs/resolvers.md, "Peers", has its numbers).
"""

from __future__ import annotations

import dataclasses
import platform
import sys
import warnings

import numpy as np

import redopt
from redopt.resolver import Resolver
from redopt.simulate import simulate
from solvers.peers import Drake, Mink, Pink
from solvers.qp import QP

STEPS = 150
"""Periods of one timed run (4.5 s of `straight`); the first 5 of each run are left out (warm-up)."""


def contenders() -> dict[str, Resolver]:
    """The resolvers timed, by label: qp plain, and every installed peer with its collisions off."""
    out: dict[str, Resolver] = {"qp": QP(collisions=False, objective="none", hold=True)}
    for cls in (Pink, Mink, Drake):
        if not cls.missing_requirements():
            out[cls.name] = cls() if cls is Drake else cls(collisions=False)
    return out


def main(rounds: int = 7) -> None:
    warnings.simplefilter("ignore")
    print(
        f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}, {rounds} rounds x {STEPS} periods"
    )
    sc = redopt.load_scenario("straight")
    sc = dataclasses.replace(sc, duration=STEPS * sc.h)
    resolvers = contenders()
    for r in resolvers.values():  # build and warm each once (kernels, models) before timing
        simulate(sc, r, max_periods=3)
    times: dict[str, list[np.ndarray]] = {k: [] for k in resolvers}
    labels = list(resolvers)
    for i in range(rounds):
        for label in labels[i % len(labels) :] + labels[: i % len(labels)]:
            run = simulate(sc, resolvers[label])
            if run.status != "ok":
                raise RuntimeError(f"{label}: {run.status} {run.reason}")
            times[label].append(run["compute_time"][5:])
    medians = {}
    print(f"{'resolver':8s} {'median [us]':>12s} {'p95 [us]':>10s}")
    for label, parts in times.items():
        t = np.concatenate(parts)
        medians[label] = float(np.median(t))
        print(f"{label:8s} {medians[label] * 1e6:12.1f} {np.percentile(t, 95) * 1e6:10.1f}")
    for peer in ("pink", "mink", "drake"):
        if peer in medians:
            print(f"qp / {peer} = {medians['qp'] / medians[peer]:.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)
