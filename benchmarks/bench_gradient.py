"""Time the gradient resolver's `step` plus its law at t (what the harness times) with the compiled
AMSIP gradient (the default ``kernel = "compiled"``: the geometry kernel and the compiled AMSI
gradient) and with the numpy one (``kernel = "numpy"``), and ``pinv`` beside them, interleaved
round by round on the same observations of `cluttered` and `straight`.

Run: ``python benchmarks/bench_gradient.py``. Goal: `gradient` under 100 us on
`cluttered`; the ratios are measured in the same run.
"""

from __future__ import annotations

import platform
import time

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import observe

GOAL_US = 100.0


def main(rounds: int = 20) -> None:
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}")
    for scene in ("cluttered", "straight"):
        sc = redopt.load_scenario(scene)
        run = redopt.simulate(sc, registry.make("pinv"))
        obs = [observe(sc, float(run["t"][k]), run["q"][k], run["q"][k]) for k in range(0, run.steps, 11)]
        resolvers = {
            "gradient (compiled)": registry.make("gradient"),
            "gradient (numpy)": registry.make("gradient", kernel="numpy"),
            "pinv": registry.make("pinv"),
        }
        for r in resolvers.values():
            r.reset(sc, np.random.default_rng(0))
        a, b = (np.array([r.step(o).evaluate(o.t, o.q) for o in obs]) for r in list(resolvers.values())[:2])
        times: dict[str, list[float]] = {k: [] for k in resolvers}
        for i in range(rounds):
            for name, r in resolvers.items():
                if name == "gradient (numpy)" and i % 4:  # the slow path: a quarter of the rounds suffice
                    continue
                for o in obs:
                    t0 = time.perf_counter()
                    r.step(o).evaluate(o.t, o.q)
                    times[name].append(time.perf_counter() - t0)
        med = {k: float(np.median(v)) * 1e6 for k, v in times.items()}
        for name, m in med.items():
            print(f"{scene:9s} {name:20s} median {m:9.1f} us")
        c = med["gradient (compiled)"]
        goal = f"goal: under {GOAL_US:.0f} us: {c:.1f} us, {'met' if c < GOAL_US else 'MISSED'}"
        print(
            f"{scene:9s} {goal if scene == 'cluttered' else '(no goal)'}; "
            f"compiled / numpy = {c / med['gradient (numpy)']:.4f}, "
            f"compiled / pinv = {c / med['pinv']:.2f}; max |qdot difference| {np.abs(a - b).max():.1e} rad/s"
        )


if __name__ == "__main__":
    main()
