"""The best clearance any configuration can keep along a scenario's hand path: is the scene
solvable by a resolver that tracks exactly and keeps every pair clear?

At sampled times t, many IK solutions of the hand's task target (the position r_d(t), and for a
pose task also the rotation R_d(t)) from random starts are ranked by their smallest pair
distance; the best few are improved by SLSQP (maximise s subject to every pair distance >= s and
the hand on its target). The printed value is the largest smallest-distance found: a lower bound
on what is attainable, and in practice close to it.

Run: ``python benchmarks/scene_clearance.py cluttered [--from 3.6 --to 7.2 --step 0.3]``; it
prints `pinv`'s own clearance beside it. A dynamic scene (moving or emerging bodies) is checked
against its bodies where they are at each sampled time (``World.at(t)``), every body present
(whether or not a resolver has seen it yet): the moving-scene variant. docs/scenarios.md (Is a
scene solvable?) has the figures for the shipped `cluttered`.
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.optimize as so

import redopt
from redopt.ik import solve_task
from redopt.task import task_error


def best_clearance(sc: redopt.Scenario, t: float, rng: np.random.Generator, samples: int = 3000) -> float:
    """Largest smallest-pair-distance [m] found among configurations with the hand on the task
    target at t (its position r_d(t) and, for a pose task, its rotation R_d(t))."""
    robot, world = sc.robot, sc.world.at(t)  # a dynamic scene: the bodies where they are at t
    target = sc.trajectory.position(t)
    rotation = sc.trajectory.rotation(t) if sc.task == "pose" else None
    starts = robot.random_configurations(rng, samples)
    res = solve_task(robot, target, starts, rotation, iterations=80, tol=1e-6, angle_tol=1e-6)
    Q = res.q[res.converged]
    if not len(Q):
        return -np.inf
    D = world.distances_batch(Q, method="analytic")
    best = -np.inf
    bounds = [(lo, hi) for lo, hi in zip(robot.lower, robot.upper, strict=True)] + [(-1.0, 1.0)]

    def on_task(x: np.ndarray) -> np.ndarray:
        T = robot.hand_pose(x[:-1])
        return task_error(robot, T[:3, 3], target, T[:3, :3], rotation)

    for q in Q[np.argsort(-D.min(axis=1))[:4]]:
        cons = [
            {"type": "eq", "fun": on_task},
            {"type": "ineq", "fun": lambda x: world.distances_batch(x[None, :-1], method="analytic")[0] - x[-1]},
        ]
        r = so.minimize(lambda x: -x[-1], np.r_[q, 0.0], constraints=cons, bounds=bounds, method="SLSQP")
        if np.linalg.norm(on_task(r.x)) < 1e-5:
            best = max(best, float(world.distances_batch(r.x[None, :-1], method="analytic")[0].min()))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--from", dest="start", type=float, default=0.0, help="first time [s]")
    ap.add_argument("--to", dest="stop", type=float, default=None, help="last time [s] (default: the duration)")
    ap.add_argument("--step", type=float, default=0.5, help="time step [s]")
    args = ap.parse_args()
    sc = redopt.load_scenario(args.scenario)
    rng = np.random.default_rng(0)
    stop = sc.duration if args.stop is None else args.stop
    pinv = redopt.simulate(sc, redopt.registry.make("pinv"))
    print(f"{sc.name}: best attainable smallest pair distance [m], and pinv's run")
    for t in np.arange(args.start, stop + 1e-9, args.step):
        k = min(int(round(t / sc.h)), pinv.steps - 1)
        print(f"t = {t:5.2f} s   best {best_clearance(sc, float(t), rng):+.4f}   pinv {pinv['distance'][k].min():+.4f}")


if __name__ == "__main__":
    main()
