"""Time one 1-step GA control call (p = 3 populations of 30 individuals) with the compiled
evaluation (``solvers.ga_kernel``, the default ``kernel = "compiled"``) and with the numpy one
(``kernel = "numpy"``), interleaved call by call on the same targets, on `straight` and
`cluttered`; then the whole `step` of the paper's controllers (GA plus the law at t).

Run: ``python benchmarks/bench_ga.py``. Goal: GA step median under 1 ms (the control
period is 30 ms); the ratio compiled / numpy is measured in the same run.
"""

from __future__ import annotations

import platform
import time

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import observe
from solvers.ga import OneStepGA

GOAL_MS = 1.0


def stats(times: list[float]) -> str:
    t = np.asarray(times) * 1e3
    return f"median {np.median(t):6.3f} ms   p95 {np.percentile(t, 95):6.3f} ms"


def main(calls: int = 200) -> None:
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}")
    for scene in ("straight", "cluttered"):
        sc = redopt.load_scenario(scene)
        r = registry.make("multipreview")
        r.reset(sc, np.random.default_rng(0))  # builds (and on a cold cache compiles) the GA kernel
        engines = {
            "compiled": r.ga,
            "numpy": OneStepGA(sc.robot, r.ga.fitness_fn, r.count, r.ga_settings, np.random.default_rng(0)),
        }
        times: dict[str, list[float]] = {k: [] for k in engines}
        for k in range(calls):
            targets = sc.trajectory.preview(0.03 * k, 0.3, 3)[0]
            for name, ga in engines.items():
                t0 = time.perf_counter()
                ga.step(sc.q0, targets)
                times[name].append(time.perf_counter() - t0)
        med = {k: float(np.median(v[5:])) * 1e3 for k, v in times.items()}
        for name in engines:
            print(f"{scene:9s} GA step, p = 3 x 30, {name:8s}: {stats(times[name][5:])}")
        verdict = "met" if med["compiled"] < GOAL_MS else "MISSED"
        print(
            f"{scene:9s} goal: median under {GOAL_MS:.0f} ms: {med['compiled']:.3f} ms, {verdict}; "
            f"compiled / numpy = {med['compiled'] / med['numpy']:.3f}"
        )
    sc = redopt.load_scenario("straight")
    for name in ("multipreview", "predictive"):
        for kernel in ("compiled", "numpy"):
            r = registry.make(name, kernel=kernel)
            r.reset(sc, np.random.default_rng(0))
            times_s = []
            for k in range(calls // 2):
                obs = observe(sc, 0.03 * k, sc.q0, sc.q0)
                t0 = time.perf_counter()
                r.step(obs).evaluate(obs.t, obs.q)
                times_s.append(time.perf_counter() - t0)
            print(f"straight  {name:12s} step (GA + law at t), {kernel:8s}: {stats(times_s[5:])}")


if __name__ == "__main__":
    main()
