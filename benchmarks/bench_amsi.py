"""Time ``redopt.amsi`` of one configuration: the compiled kernel (``redopt.amsi_kernel``, the
default) against the numpy code (``kernel=False``), interleaved round by round on the same
configurations of every preset, position and pose tasks; and their largest difference.

Run: ``python benchmarks/bench_amsi.py``. Goal: under 20 us, equal to the numpy value to
1e-12 (a pose task: where no volume nearly vanishes; tests/test_amsi_kernel.py).
"""

from __future__ import annotations

import platform
import time

import numpy as np

import redopt
from redopt import presets
from redopt.manipulability import amsi, avoidance_volumes

GOAL_US = 20.0


def main(rounds: int = 20, calls: int = 50) -> None:
    robots = [
        presets.pa10(),
        presets.planar(3),
        presets.panda(),
        presets.iiwa14(),
        presets.pa10().with_task("pose"),
        presets.panda().with_task("pose"),
    ]
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; medians of single calls")
    print(f"{'robot':18s} {'task':8s} | {'kernel [us]':>11s} {'numpy [us]':>10s} {'ratio':>6s} | goal  | max |diff|")
    for robot in robots:
        Q = robot.random_configurations(np.random.default_rng(0), 500)
        new = np.array([amsi(robot, q) for q in Q])  # also compiles once (announced) on a cold cache
        old = np.array([amsi(robot, q, kernel=False) for q in Q])
        clear = avoidance_volumes(robot, Q).min(axis=-1) >= 1e-3
        diff = np.abs(new - old)
        times: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(rounds):
            for kernel in (True, False):
                for q in Q[:calls]:
                    t0 = time.perf_counter()
                    amsi(robot, q, kernel=kernel)
                    times[kernel].append(time.perf_counter() - t0)
        k, n = (float(np.median(times[x])) * 1e6 for x in (True, False))
        task = "pose" if robot.orientation_rows else "position"
        print(
            f"{robot.name:18s} {task:8s} | {k:11.1f} {n:10.1f} {k / n:6.3f} | {'met' if k < GOAL_US else 'MISS':5s} "
            f"| {diff.max():.1e} (volumes >= 1e-3: {diff[clear].max():.1e})"
        )
    print(f"goal: one configuration's AMSI under {GOAL_US:.0f} us, equal to numpy to 1e-12")


if __name__ == "__main__":
    main()
