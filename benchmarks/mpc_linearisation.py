"""The error of the MPC's linearised clearance model on its own solved plans.

At each period the clearance constraints use d(q^) + grad d(q^) (q - q^) about the shifted
previous plan q^; this compares that model with the true distance at the plan the solver returned,
for every pair that had a constraint, over a closed-loop run of `cluttered`.

Run: ``python benchmarks/mpc_linearisation.py``. Prints the median, 99th percentile and largest
error [m], over all pairs and over the pairs closer than 2 cm, to compare with the 5 mm safety
distance (docs/resolvers.md, The MPC resolver, has the figures).
"""

from __future__ import annotations

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import simulate


def main() -> None:
    sc = redopt.load_scenario("cluttered")
    mpc = registry.make("mpc")
    errors: list[float] = []
    close: list[float] = []
    step = mpc.step

    def measured_step(obs: redopt.Observation) -> redopt.Command:
        Xbar = mpc.shifted_plan()[0][:, 1:]  # the plan step() linearises about
        D, G, _, _ = mpc._linearise(Xbar)
        cmd = step(obs)
        X = mpc._X[:, 1:]
        true = mpc._kernel(np.clip(X.T, sc.robot.lower, sc.robot.upper)).distance.T
        model = D + np.einsum("knj,nj->kj", G.reshape(mpc._K, mpc._n, mpc._N), X - Xbar)
        constrained = D < 1.0  # pairs outside the influence distance carry D = 1
        errors.extend(np.abs(model - true)[constrained].tolist())
        close.extend(np.abs(model - true)[constrained & (true < 0.02)].tolist())
        return cmd

    mpc.step = measured_step  # type: ignore[method-assign]
    simulate(sc, mpc)
    for label, e in (("pairs within d_i", np.array(errors)), ("pairs closer than 2 cm", np.array(close))):
        print(
            f"{label}: median {np.median(e):.2e} m, p99 {np.percentile(e, 99):.2e} m, max {e.max():.2e} m "
            f"({e.size} pair-stages)"
        )


if __name__ == "__main__":
    main()
