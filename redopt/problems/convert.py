"""A planning problem (bodies, a start and a goal configuration) as a scenario with a certificate:
the hand path is the forward kinematics along a certified joint path from start to goal
(:mod:`redopt.problems.certificate`), run so that its fastest joint reaches half its speed limit.

The object the goal grasps (the body nearest the hand links at the goal) becomes a target, which
the hand may touch; every other body is an obstacle. Start and goal values within 1 mrad outside
the joint limits (a problem set's rounding) are moved inside; others make the problem fail.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RedoptError
from .certificate import BUDGET, MARGIN, NoCertificateError, certify
from .moveit import PlanningProblem

__all__ = ["Converted", "convert", "to_toml", "SPEED_FRACTION", "H"]

SPEED_FRACTION = 0.5
"""The certified path runs at this fraction of the joints' speed limits (at its fastest)."""
H = 0.03
"""[s] The control period of the converted scenarios (the paper's)."""


@dataclass(frozen=True)
class Converted:
    """A converted problem: its scenario table (what :func:`to_toml` writes) and how its
    certificate was made (planner, waypoints, clearance [m], seconds, the target body)."""

    scenario: dict[str, Any]
    record: dict[str, Any]


def _limits(robot: Any, q: np.ndarray, which: str) -> np.ndarray:
    """``q`` inside the limits: values within 1 mrad outside (the set's rounding) are moved in."""
    inner_low, inner_high = robot.lower + 1e-9, robot.upper - 1e-9
    if np.all((q >= robot.lower - 1e-3) & (q <= robot.upper + 1e-3)):
        return np.clip(q, inner_low, inner_high)
    j = int(np.flatnonzero((q < robot.lower - 1e-3) | (q > robot.upper + 1e-3))[0])
    raise NoCertificateError(
        f"the {which} has joint {j + 1} at {q[j]:.4f} rad, outside the preset's limits "
        f"[{robot.lower[j]:.4f}, {robot.upper[j]:.4f}]"
    )


def _scenario_dict(
    p: PlanningProblem, name: str, description: str, family: str, q0: np.ndarray, path: list[np.ndarray]
) -> dict[str, Any]:
    return {
        "name": name,
        "description": description,
        **({"family": family} if family else {}),
        "robot": "panda",
        "q0_deg": np.rad2deg(q0).tolist(),
        "start": "as_is",
        "h": H,
        "path": {"type": "joints", "q_deg": [np.rad2deg(q).tolist() for q in path], "duration": 5.0},
        "bodies": [dict(b) for b in p.bodies],
    }


def _duration(scenario: Any) -> float:
    """The duration [s] at which the path's fastest joint reaches SPEED_FRACTION of its limit, in
    whole control periods (at least 1 s)."""
    from ..joint_path import JointPath

    path = scenario.trajectory.path
    assert isinstance(path, JointPath)
    u = np.linspace(0.0, 1.0, 4001)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    ds = 30 * u**2 * (1 - u) ** 2  # per unit duration
    speed = np.abs(path.configuration_derivative(s)) * ds[:, None] / scenario.robot.velocity_limit
    needed = float(speed.max()) / SPEED_FRACTION * 1.001
    return max(1.0, float(np.ceil(needed / H)) * H)


def convert(p: PlanningProblem, name: str, description: str = "", family: str = "", seed: int = 0) -> Converted:
    """Problem ``p`` as the scenario ``name`` on the ``panda`` preset, with its certificate (planning
    seeded by ``seed``); NoCertificateError with the reason if there is none."""
    from ..presets import panda
    from ..scenario import scenario_from_dict

    robot = panda()
    names = robot.chain.joint_names
    start = _limits(robot, p.configuration(names, "start"), "start")
    goal = _limits(robot, p.configuration(names, "goal"), "goal")
    draft = _scenario_dict(p, name, description, family, start, [start, goal])
    try:
        world = scenario_from_dict(draft, name).world
    except RedoptError as e:
        raise NoCertificateError(f"not a scenario: {e}") from e
    hand = np.array([robot.links[li].is_hand for li in world.pairs.link])
    if hand.any():  # the object the goal grasps: the hand may touch it
        d = world.distances_batch(goal[None])[0]
        nearest = int(world.pairs.body[hand][np.argmin(d[hand])])
        draft["bodies"][nearest]["role"] = "target"
        world = scenario_from_dict(draft, name).world
    found = certify(world, start, goal, MARGIN, BUDGET, seed=seed)
    draft["path"]["q_deg"] = [np.rad2deg(q).tolist() for q in found.waypoints]
    draft["path"]["duration"] = _duration(scenario_from_dict(draft, name))
    record = {
        "planner": found.planner,
        "waypoints": len(found.waypoints),
        "clearance_m": round(found.clearance, 6),
        "seconds": round(found.seconds, 3),
        "target": next((b["name"] for b in draft["bodies"] if b["role"] == "target"), ""),
    }
    return Converted(draft, record)


def to_toml(table: dict[str, Any], source: str = "MotionBenchMaker") -> str:
    """A scenario table as TOML (the subset a converted scenario uses), with a first comment line
    naming where the problem came from."""

    def value(v: Any) -> str:
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(float(v)) if isinstance(v, float) else str(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise TypeError(type(v))

    lines = [f"{k} = {value(v)}" for k, v in table.items() if not isinstance(v, dict | list) or k == "q0_deg"]
    lines += ["", "[path]"] + [f"{k} = {value(v)}" for k, v in table["path"].items()]
    for body in table["bodies"]:
        lines += ["", "[[bodies]]"] + [f"{k} = {value(v)}" for k, v in body.items()]
    return f"# Converted by redopt from {source} (docs/problems.md); do not edit.\n" + "\n".join(lines) + "\n"
