"""Step time of a damped-least-squares resolver with numpy kinematics, the same step with the
compiled hand kernel (``redopt.geometry.hand_kernel``: the plug-in of examples/plugin), and of
``pinv`` (step plus its law at t, which is what the harness times), on the same observations of
`straight`, interleaved round by round so that all three see the same machine. Prints the medians
and their ratios (docs/resolvers.md, Fast kinematics).

Run: ``python benchmarks/bench_hand_kernel.py``.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

import redopt
from redopt.simulate import observe

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples" / "plugin"))
from redopt_dls import DLS  # noqa: E402  (the example plug-in, not installed)


def timed(resolver: redopt.Resolver, obs: redopt.Observation) -> float:
    """Seconds of one step plus the command's value at (t, q(t)), as ``simulate`` times it."""
    t0 = time.perf_counter()
    resolver.step(obs).evaluate(obs.t, obs.q)
    return time.perf_counter() - t0


def main(rounds: int = 30, calls: int = 20) -> None:
    scenario = redopt.load_scenario("straight")
    robot = scenario.robot
    run = redopt.simulate(scenario, redopt.registry.make("pinv"))
    observations = [observe(scenario, float(run["t"][k]), run["q"][k], run["q"][k]) for k in range(0, run.steps, 17)]
    kernel_dls, numpy_dls, pinv = DLS(), DLS(), redopt.registry.make("pinv")
    for r in (kernel_dls, numpy_dls, pinv):
        r.reset(scenario, np.random.default_rng(0))
    numpy_dls.kinematics = lambda q: (robot.hand_position(q), robot.hand_jacobian(q))  # two numpy FKs
    for obs in observations:  # the same command either way
        a, b = (r.step(obs).evaluate(obs.t, obs.q) for r in (numpy_dls, kernel_dls))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    samples: dict[str, list[float]] = {"numpy DLS": [], "hand_kernel DLS": [], "pinv": []}
    resolvers = dict(zip(samples, (numpy_dls, kernel_dls, pinv), strict=True))
    for _ in range(rounds):
        for name, r in resolvers.items():
            for obs in observations:
                for _ in range(calls):
                    samples[name].append(timed(r, obs))
    median = {name: float(np.median(s)) for name, s in samples.items()}
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.processor() or platform.machine()}")
    print(f"{len(samples['pinv'])} steps each on straight, medians [us]:")
    for name, m in median.items():
        print(f"  {name:<16} {m * 1e6:7.1f}")
    print(
        f"ratios: numpy DLS / pinv = {median['numpy DLS'] / median['pinv']:.2f}, "
        f"hand_kernel DLS / pinv = {median['hand_kernel DLS'] / median['pinv']:.2f}, "
        f"numpy DLS / hand_kernel DLS = {median['numpy DLS'] / median['hand_kernel DLS']:.2f}"
    )


if __name__ == "__main__":
    main()
