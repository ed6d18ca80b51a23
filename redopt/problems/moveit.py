"""MoveIt's planning scene (``moveit_msgs/PlanningScene``) and motion plan request
(``moveit_msgs/MotionPlanRequest``) as YAML, read into bodies and joint configurations.

What is read: the scene's collision objects made of ``box``, ``cylinder`` and ``sphere``
primitives with their poses (in the planning frame: the robot's base, placed by the scene's
``virtual_joint`` transform when it is not the identity), and the request's start joint state and
goal joint constraints. MoveIt's conventions: a box's dimensions are its edges (x, y, z) [m], a
cylinder's (height, radius) along its z axis, a sphere's (radius,); orientations are quaternions
(x, y, z, w). Anything else that would change the problem (a mesh, a plane, a cone, an object
attached to the robot, an octomap, a goal that is not a joint goal) is refused with one line
naming the file and the element, not dropped.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..config import read_text
from ..errors import ConfigError

__all__ = ["PlanningProblem", "read_problem", "read_scene", "read_request", "MAX_PRIMITIVES"]

Array = NDArray[np.float64]
MAX_PRIMITIVES = 64
"""Most primitives a scene may have (a scenario's most bodies)."""
_SIZES = {"box": 3, "cylinder": 2, "sphere": 1}


@dataclass(frozen=True)
class PlanningProblem:
    """A planning problem: bodies (scenario ``[[bodies]]`` tables, in the robot's base frame) and
    the start and goal positions of the named joints [rad]."""

    name: str
    bodies: tuple[dict[str, Any], ...]
    start: dict[str, float]
    goal: dict[str, float]
    scene_file: str
    request_file: str

    def configuration(self, names: tuple[str, ...], which: str) -> Array:
        """The start or goal (``which``) as a vector in the order of joint ``names`` (ConfigError
        naming the missing joints)."""
        values = self.start if which == "start" else self.goal
        missing = [n for n in names if n not in values]
        if missing:
            where = self.request_file
            raise ConfigError(f"{where}: {which} state: no position for joint(s) {', '.join(missing)} of the robot")
        return np.array([values[n] for n in names], dtype=float)


def _load(path: str | Path) -> Any:
    import yaml

    text = read_text(path)  # a regular UTF-8 file of at most 4 MiB
    try:
        return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not readable YAML ({' '.join(str(e).split())[:160]})") from e


def _table(x: Any, where: str, what: str) -> dict[str, Any]:
    if not isinstance(x, dict):
        raise ConfigError(f"{where}: {what}: expected a mapping, got {type(x).__name__}")
    return x


def _list(x: Any, where: str, what: str) -> list[Any]:
    if x is None:
        return []
    if not isinstance(x, list):
        raise ConfigError(f"{where}: {what}: expected a list, got {type(x).__name__}")
    return x


def _numbers(x: Any, n: int, where: str, what: str) -> Array:
    if (
        not isinstance(x, list)
        or len(x) != n
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in x)
    ):
        raise ConfigError(f"{where}: {what}: expected {n} numbers, got {str(x)[:80]}")
    a = np.array(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{where}: {what}: expected finite numbers, got {a.tolist()}")
    return a


def _pose(x: Any, where: str, what: str) -> tuple[Array, Rotation]:
    t = _table(x, where, what)
    if "position" in t or "orientation" in t:  # geometry_msgs/Pose
        p = _numbers(t.get("position"), 3, where, f"{what}.position")
        qx = _numbers(t.get("orientation", [0, 0, 0, 1]), 4, where, f"{what}.orientation")
    else:  # geometry_msgs/Transform
        p = _numbers(t.get("translation"), 3, where, f"{what}.translation")
        qx = _numbers(t.get("rotation", [0, 0, 0, 1]), 4, where, f"{what}.rotation")
    norm = float(np.linalg.norm(qx))
    if not 0.9 < norm < 1.1:
        raise ConfigError(f"{where}: {what}: expected a unit quaternion (x, y, z, w), got {qx.tolist()}")
    return p, Rotation.from_quat(qx / norm)


_UNSUPPORTED_OBJECT = ("meshes", "mesh_poses", "planes", "plane_poses", "subframe_names", "subframe_poses")


def _name(raw: Any, fallback: str) -> str:
    text = re.sub(r"[^A-Za-z0-9_.+-]", "_", str(raw))[:48].lstrip("._-")
    return text or fallback


def _robot_state(parent: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    """A ``moveit_msgs/RobotState`` entry (empty if absent); ConfigError if it attaches an object."""
    state = _table(parent.get(key) or {}, where, key)
    if _list(state.get("attached_collision_objects"), where, f"{key}.attached_collision_objects"):
        raise ConfigError(f"{where}: {key}.attached_collision_objects: objects attached to the robot are not supported")
    return state


def read_scene(path: str | Path) -> list[dict[str, Any]]:
    """The bodies of a planning scene file: one ``[[bodies]]`` table (scenario format, obstacles) per
    primitive, in the robot's base frame."""
    where = str(path)
    scene = _table(_load(path), where, "the file")
    state = _robot_state(scene, "robot_state", where)
    base = (np.zeros(3), Rotation.identity())
    multi = _table(state.get("multi_dof_joint_state") or {}, where, "robot_state.multi_dof_joint_state")
    names = _list(multi.get("joint_names"), where, "multi_dof_joint_state.joint_names")
    transforms = _list(multi.get("transforms"), where, "multi_dof_joint_state.transforms")
    if names:
        if len(transforms) != len(names):
            raise ConfigError(
                f"{where}: multi_dof_joint_state: {len(names)} joint names but {len(transforms)} transforms"
            )
        if len(names) > 1:
            raise ConfigError(f"{where}: multi_dof_joint_state: one virtual joint is supported, got {names}")
        base = _pose(transforms[0], where, "multi_dof_joint_state.transforms[0]")
    to_base = base[1].inv()
    world = _table(scene.get("world") or {}, where, "world")
    if world.get("octomap"):
        octo = _table(world["octomap"], where, "world.octomap")
        if _table(octo.get("octomap") or {}, where, "world.octomap.octomap").get("data"):
            raise ConfigError(
                f"{where}: world.octomap: octomaps are not supported (only box, cylinder and sphere primitives)"
            )
    bodies: list[dict[str, Any]] = []
    used: set[str] = set()
    for i, raw in enumerate(_list(world.get("collision_objects"), where, "world.collision_objects")):
        obj = _table(raw, where, f"world.collision_objects[{i}]")
        at = f"world.collision_objects[{i}]"
        for key in _UNSUPPORTED_OBJECT:
            if _list(obj.get(key), where, f"{at}.{key}"):
                raise ConfigError(f"{where}: {at}.{key}: not supported (only box, cylinder and sphere primitives)")
        if obj.get("operation", 0) not in (0, "0", "ADD", None):
            raise ConfigError(f"{where}: {at}.operation: only ADD (0) is supported, got {obj.get('operation')!r}")
        frame = _table(obj.get("header") or {}, where, f"{at}.header").get("frame_id", "")
        if frame not in ("", None, "world", "/world"):
            raise ConfigError(
                f"{where}: {at}.header.frame_id: only the planning frame (world) is supported, got {frame!r}"
            )
        object_pose = _pose(obj["pose"], where, f"{at}.pose") if "pose" in obj else (np.zeros(3), Rotation.identity())
        primitives = _list(obj.get("primitives"), where, f"{at}.primitives")
        poses = _list(obj.get("primitive_poses"), where, f"{at}.primitive_poses")
        if len(primitives) != len(poses):
            raise ConfigError(f"{where}: {at}: {len(primitives)} primitives but {len(poses)} primitive_poses")
        for j, (prim_raw, pose_raw) in enumerate(zip(primitives, poses, strict=True)):
            pat = f"{at}.primitives[{j}]"
            prim = _table(prim_raw, where, pat)
            kind = prim.get("type")
            if kind not in _SIZES:
                raise ConfigError(f"{where}: {pat}.type: {str(kind)[:40]!r} is not supported (box, cylinder or sphere)")
            size = _numbers(prim.get("dimensions"), _SIZES[kind], where, f"{pat}.dimensions")
            if not np.all(size > 0):
                raise ConfigError(f"{where}: {pat}.dimensions: expected sizes > 0 [m], got {size.tolist()}")
            if len(bodies) >= MAX_PRIMITIVES:
                raise ConfigError(f"{where}: world.collision_objects: more than {MAX_PRIMITIVES} primitives")
            p_obj, R_obj = _pose(pose_raw, where, f"{at}.primitive_poses[{j}]")
            R = object_pose[1] * R_obj
            p = object_pose[0] + object_pose[1].apply(p_obj)
            p_base = to_base.apply(p - base[0])
            R_base = to_base * R
            name = _name(obj.get("id", ""), f"object{i}") + (f"_{j}" if len(primitives) > 1 else "")
            while name in used:
                name += "_"
            used.add(name)
            body: dict[str, Any] = {"name": name, "role": "obstacle", "shape": kind}
            if kind == "box":
                body["size"] = size.tolist()
            elif kind == "cylinder":
                body["height"], body["radius"] = float(size[0]), float(size[1])
            else:
                body["radius"] = float(size[0])
            body["position"] = p_base.tolist()
            body["rpy_deg"] = np.rad2deg(R_base.as_euler("xyz")).tolist()  # fixed axes: R = Rz Ry Rx
            bodies.append(body)
    return bodies


def _joint_state(x: Any, where: str, what: str) -> dict[str, float]:
    t = _table(x, where, what)
    names = _list(t.get("name"), where, f"{what}.name")
    positions = _list(t.get("position"), where, f"{what}.position")
    if len(names) != len(positions):
        raise ConfigError(f"{where}: {what}: {len(names)} names but {len(positions)} positions")
    values = _numbers(positions, len(positions), where, f"{what}.position") if positions else np.zeros(0)
    return {str(n): float(v) for n, v in zip(names, values, strict=True)}


def read_request(path: str | Path) -> tuple[dict[str, float], dict[str, float]]:
    """The start joint positions and the goal joint positions [rad] of a motion plan request file
    (its first goal, which must be made of joint constraints only)."""
    where = str(path)
    req = _table(_load(path), where, "the file")
    start_state = _robot_state(req, "start_state", where)
    start = _joint_state(start_state.get("joint_state") or {}, where, "start_state.joint_state")
    goals = _list(req.get("goal_constraints"), where, "goal_constraints")
    if not goals:
        raise ConfigError(f"{where}: goal_constraints: expected a goal of joint constraints, got none")
    goal_table = _table(goals[0], where, "goal_constraints[0]")
    for key in ("position_constraints", "orientation_constraints", "visibility_constraints"):
        if _list(goal_table.get(key), where, f"goal_constraints[0].{key}"):
            raise ConfigError(f"{where}: goal_constraints[0].{key}: only joint goals are supported")
    goal: dict[str, float] = {}
    for k, c in enumerate(_list(goal_table.get("joint_constraints"), where, "goal_constraints[0].joint_constraints")):
        entry = _table(c, where, f"goal_constraints[0].joint_constraints[{k}]")
        value = entry.get("position")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(f"{where}: goal_constraints[0].joint_constraints[{k}].position: expected a finite number")
        goal[str(entry.get("joint_name"))] = float(value)
    if not goal:
        raise ConfigError(f"{where}: goal_constraints[0].joint_constraints: expected joint constraints, got none")
    return start, goal


def read_problem(scene: str | Path, request: str | Path, name: str) -> PlanningProblem:
    """A scene file and a request file as one problem named ``name``."""
    bodies = read_scene(scene)
    start, goal = read_request(request)
    return PlanningProblem(name, tuple(bodies), start, goal, str(scene), str(request))
