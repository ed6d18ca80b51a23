"""Time one 1-step GA control call (p = 3 populations of 30 individuals) and the whole `step` of the
paper's controllers on `straight`.

Run: ``python benchmarks/bench_ga.py``. Goal: GA step median under 5 ms (the control period is 30 ms).
"""

from __future__ import annotations

import platform
import time

import numpy as np

import redopt
from redopt import registry
from redopt.amsip import amsip_from_distances
from redopt.simulate import observe
from solvers.ga import GASettings, OneStepGA


def stats(times: list[float]) -> str:
    t = np.asarray(times) * 1e3
    return f"median {np.median(t):6.2f} ms   p95 {np.percentile(t, 95):6.2f} ms   max {t.max():6.2f} ms"


def main() -> None:
    sc = redopt.load_scenario("straight")
    world, robot, opts = sc.world, sc.robot, sc.potential
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; scenario straight")
    for method in ("analytic", "broad"):

        def fitness(Q, method=method):
            return amsip_from_distances(world, redopt.amsi(robot, Q), world.distances_batch(Q, method=method), opts)

        ga = OneStepGA(robot, fitness, 3, GASettings(), np.random.default_rng(0))
        times = []
        for k in range(200):
            t = 0.03 * k
            targets = sc.trajectory.preview(t, 0.3, 3)[0]
            t0 = time.perf_counter()
            ga.step(sc.q0, targets)
            times.append(time.perf_counter() - t0)
        print(f"GA step, p = 3 x 30 individuals, distances {method:8s}: {stats(times[5:])}")
    for name in ("multipreview", "predictive"):
        r = registry.make(name, interval=0.3)
        r.reset(sc, np.random.default_rng(0))
        times = []
        q_prev = sc.q0
        for k in range(200):
            obs = observe(sc, 0.03 * k, sc.q0, q_prev)
            t0 = time.perf_counter()
            cmd = r.step(obs)
            cmd.evaluate(obs.t, obs.q)
            times.append(time.perf_counter() - t0)
        print(f"{name:12s} step (GA + law at t):                  {stats(times[5:])}")


if __name__ == "__main__":
    main()
