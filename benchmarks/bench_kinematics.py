"""Time FK + all Jacobians and AMSI for batches of 1, 30 and 100 configurations, on every preset:
the PA10 and the iiwa (DH chains, the z-axis fast path), the Panda (a URDF-style chain with rotated
origins, the general path) and the Panda with a pose task (6 task rows).

Run: ``python benchmarks/bench_kinematics.py``. Prints the best and median round, total per batch
and per configuration, against the goals (100 configurations: FK+Jacobians < 1 ms, AMSI < 2 ms;
one configuration's AMSI < 60 us).
"""

from __future__ import annotations

import platform
import time

import numpy as np

import redopt


def call_time(fn, rounds: int = 15, calls: int = 100) -> tuple[float, float]:
    """(best, median) over rounds of the mean time of one call [s]; this VM's timing is noisy,
    so the best round is the steadier figure and the median shows the spread."""
    fn()
    per_call = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        per_call.append((time.perf_counter() - t0) / calls)
    return float(np.min(per_call)), float(np.median(per_call))


def main() -> None:
    rng = np.random.default_rng(0)
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.processor() or platform.machine()}")
    print("times per batch [us], best round / median round; per configuration from the best round")
    print(f"{'robot':>12} {'batch':>5} | {'FK+Jac':>15} {'per q':>7} | {'AMSI':>15} {'per q':>7}")
    robots = {
        "pa10": redopt.pa10(),
        "iiwa14": redopt.iiwa14(),
        "panda": redopt.panda(),
        "panda pose": redopt.panda().with_task("pose"),
    }
    for label, robot in robots.items():
        for n in (1, 30, 100):
            Q = robot.random_configurations(rng, n) if n > 1 else robot.random_configurations(rng, ())
            kin = call_time(lambda Q=Q, robot=robot: robot.hand_and_point_jacobians(Q))
            ams = call_time(lambda Q=Q, robot=robot: redopt.amsi(robot, Q))
            print(
                f"{label:>12} {n:5d} | {kin[0] * 1e6:7.1f}/{kin[1] * 1e6:7.1f} {kin[0] * 1e6 / n:7.2f} | "
                f"{ams[0] * 1e6:7.1f}/{ams[1] * 1e6:7.1f} {ams[0] * 1e6 / n:7.2f}"
            )
    print("goals: 100 configurations FK+Jac < 1000 us, AMSI < 2000 us; one configuration AMSI < 60 us")


if __name__ == "__main__":
    main()
