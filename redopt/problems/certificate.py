"""A certified joint path from a start to a goal configuration: straight in joint space where that
is clear, else planned with OMPL's RRTConnect, on redopt's own exact link-body distances.

The certificate's promise: at every configuration of the path (straight segments between its
waypoints), every link-body pair of the world is at least ``margin`` [m] apart, and every joint
within its limits. It is checked, not assumed: each segment is sampled so finely that no point
of the arm moves more than ``2 * slack`` between samples (a bound from the chain's link lengths:
a joint turning by dq moves a point at most R_j |dq| away, R_j the longest reach of the arm beyond
joint j), and every sample must be ``margin + slack`` clear. OMPL's own checks only guide the
search. Planning is seeded and single-threaded, so the same problem gives the same path.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import World
from ..robot import Robot

__all__ = ["Certified", "NoCertificateError", "certify", "reach_bounds", "MARGIN", "SLACK", "BUDGET"]

Array = NDArray[np.float64]
MARGIN = 0.005
"""[m] The clearance a certificate guarantees at every configuration of its path."""
SLACK = 0.001
"""[m] Half the most any point of the arm moves between two checked samples."""
BUDGET = 10.0
"""[s] Planning time per attempt (two attempts, the second with another seed)."""


@dataclass(frozen=True)
class Certified:
    """A certified path: ``waypoints`` (N, dof) [rad], how it was found ("straight" or
    "RRTConnect"), the smallest sampled clearance [m] and the seconds it took."""

    waypoints: Array
    planner: str
    clearance: float
    seconds: float


class NoCertificateError(Exception):
    """No certified path: the start or goal is not clear by the margin (or outside the limits), or
    no plan was found and checked within the budget. ``reason`` says which."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def reach_bounds(robot: Robot) -> Array:
    """R_j (dof,) [m]: an upper bound on the distance of any point of the arm's capsules beyond joint
    j from joint j's axis, whatever the configuration (the lengths along the chain from joint j's
    frame to the capsule's end points, plus its radius)."""
    T = robot.fk(np.zeros(robot.dof))  # frames (dof + 1, 4, 4): link lengths do not change with q
    origins = T[:, :3, 3]
    hops = np.linalg.norm(np.diff(origins, axis=0), axis=1)  # frame k -> k + 1
    ends = robot.link_ends(T[None])[0]  # (links, 2, 3)
    R = np.zeros(robot.dof)
    for li, link in enumerate(robot.links):
        k = link.end  # the frame the capsule moves with
        for j in range(min(k, robot.dof)):  # joint j + 1 moves frames j + 1.. (frame 0 is the base)
            along = float(np.sum(hops[j + 1 : k])) if k > j + 1 else 0.0
            tip = float(np.max(np.linalg.norm(ends[li] - origins[k], axis=1)))
            R[j] = max(R[j], along + tip + link.radius)
    return R


def _samples(a: Array, b: Array, reach: Array, slack: float) -> Array:
    """Configurations from a to b (both included), so spaced that no point moves more than
    2 slack between neighbours (sum_j R_j |dq_j| <= 2 slack)."""
    sweep = float(np.sum(reach * np.abs(b - a)))
    n = max(1, int(np.ceil(sweep / (2 * slack))))
    u = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + u * (b - a)


def _clearance(world: World, Q: Array, chunk: int = 2048) -> Array:
    """The smallest pair distance of each configuration (n,) [m]."""
    if not len(world.pairs):
        return np.full(len(Q), np.inf)
    return np.concatenate([world.distances_batch(Q[i : i + chunk]).min(axis=-1) for i in range(0, len(Q), chunk)])


def check_path(world: World, waypoints: Array, margin: float = MARGIN, slack: float = SLACK) -> float:
    """The smallest sampled clearance of the straight segments through ``waypoints`` (sampled as
    the module docstring says); NoCertificateError if a sample is closer than margin + slack or a
    waypoint is outside the joint limits."""
    robot = world.robot
    if not np.all(robot.within_limits(waypoints)):
        raise NoCertificateError("a waypoint is outside the joint limits")
    reach = reach_bounds(robot)
    worst = np.inf
    for k in range(len(waypoints) - 1):
        d = _clearance(world, _samples(waypoints[k], waypoints[k + 1], reach, slack))
        worst = min(worst, float(d.min()))
        if worst < margin + slack:
            raise NoCertificateError(f"segment {k} comes within {worst * 1e3:.1f} mm of a body")
    return worst


def certify(
    world: World,
    start: Array,
    goal: Array,
    margin: float = MARGIN,
    budget: float = BUDGET,
    seed: int = 0,
    slack: float = SLACK,
) -> Certified:
    """A certified path from ``start`` to ``goal`` (rad) in ``world`` (its robot's joint limits):
    the straight joint path if it is clear, else RRTConnect's (simplified), each checked
    (:func:`check_path`). NoCertificateError with the reason otherwise."""
    t0 = time.perf_counter()
    robot = world.robot
    for which, q in (("start", start), ("goal", goal)):
        if not np.all(robot.within_limits(q)):
            raise NoCertificateError(f"the {which} configuration is outside the joint limits")
        d = float(_clearance(world, q[None])[0])
        if d < margin + slack:
            raise NoCertificateError(
                f"the {which} configuration is {d * 1e3:.1f} mm from a body (margin {margin * 1e3:g} mm)"
            )
    straight = np.stack([start, goal])
    try:
        worst = check_path(world, straight, margin, slack)
        return Certified(straight, "straight", worst, time.perf_counter() - t0)
    except NoCertificateError:
        pass
    last = "no plan found"
    for attempt in range(2):
        path = _plan(world, start, goal, margin + slack, budget, seed * 2 + attempt)
        if path is None:
            last = f"RRTConnect found no plan in {budget:g} s"
            continue
        try:
            worst = check_path(world, path, margin, slack)
        except NoCertificateError as e:
            last = f"RRTConnect's plan failed the check: {e.reason}"
            continue
        return Certified(path, "RRTConnect", worst, time.perf_counter() - t0)
    raise NoCertificateError(last)


def _plan(world: World, start: Array, goal: Array, clear: float, budget: float, seed: int) -> Array | None:
    """RRTConnect's simplified path (N, dof), or None (OMPL's log silenced, its RNG seeded)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    robot = world.robot
    n = robot.dof
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL takes 0 as "no seed"
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(robot.lower[j]))
        bounds.setHigh(j, float(robot.upper[j]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def valid(state: object) -> bool:
        q = np.array([state[j] for j in range(n)])  # type: ignore[index]
        return bool(_clearance(world, q[None])[0] >= clear)

    setup.setStateValidityChecker(valid)
    a, b = space.allocState(), space.allocState()
    for j in range(n):
        a[j], b[j] = float(start[j]), float(goal[j])
    setup.setStartAndGoalStates(a, b)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(0.005)
    setup.setPlanner(og.RRTConnect(info))
    try:
        solved = setup.solve(budget) and setup.haveExactSolutionPath()
        if not solved:
            return None
        setup.simplifySolution(min(1.0, budget / 4))
        path = setup.getSolutionPath()
        return np.array([[path.getState(i)[j] for j in range(n)] for i in range(path.getStateCount())])
    finally:
        del setup, info, space, bounds, a, b
        gc.collect()
