"""Scenarios: a robot, a world, a hand path, a start, a duration and a control period, loaded from
TOML. Shipped scenarios (``redopt/scenarios/*.toml``) load by name; any other by file path.

If the hand at q0 is not on the path start (more than 1 mm away; for a pose task also more than
1 mrad from the path's rotation), ``start = "ik"`` (default) moves it there before t = 0 by
damped-least-squares IK from q0 (``redopt.ik.solve_task``: the redundant joints stay near q0, no
simulated time passes); ``start = "as_is"`` starts at q0 and lets the tracking law close the gap.
See docs/scenarios.md for the file format.

Files are untrusted, so physical ranges are checked at load (ConfigError naming file and field):
h in [1e-4, 1] s, durations in (0, 3600] s and at most ``redopt.limits.current().max_steps``
control periods (``--max-steps`` raises it), body and path points within 100 m of the base, body
sizes in (0, 10] m, at most 64 bodies and 1000 waypoints, a planar arm of at most 64 links, and a
``name`` that passes ``redopt.limits.check_name`` (it becomes part of output paths).
The Scenario returned is deeply frozen: every numpy array reachable from it is read-only.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import limits
from .amsip import COMBINE_MODES, PotentialOptions
from .config import Table, file_error, parse_toml, read_toml
from .errors import ConfigError, RedoptError, UnknownNameError, ValueRangeError, did_you_mean
from .geometry import MAX_BODIES, MAX_DISTANCE, MAX_SIZE, SHAPES, Body, World
from .geometry.motion import MAX_SPEED, MAX_TURN_RATE, Motion
from .ik import solve_task
from .joint_path import JointOrientation, JointPath
from .loop import LoopRule, read_loop
from .orientation import OrientationPath
from .perturb import Perturbation, instance, read_perturbation
from .plant import PLANT_KEYS, Plant, make_plant, read_plant_table
from .presets import MAX_PLANAR_LINKS, MAX_RADIUS, PRESETS, planar
from .preview import PREVIEW_END
from .robot import Robot, freeze
from .sensing import MAX_RANGE, SENSING_KINDS, Sensing
from .task import task_error
from .trajectory import SCALINGS, Arc, HandPath, Segment, Trajectory, Waypoints, as_point

__all__ = [
    "Scenario",
    "load_scenario",
    "load_instance",
    "require_start_clear",
    "check_reachable",
    "scenario_file",
    "shipped_scenarios",
    "START_MODES",
]

Array = NDArray[np.float64]
START_MODES = ("ik", "as_is")
TASKS = ("position", "pose")
_ON_PATH_TOL = 1e-3  # [m]
_ON_PATH_ANGLE_TOL = 1e-3  # [rad]
_REACH_SAMPLES = 41
H_RANGE = (1e-4, 1.0)
"""Allowed control period h [s]."""
MAX_DURATION = 3600.0
"""Longest simulated time and path duration [s] (and at most ``limits.current().max_steps`` periods)."""
MAX_KP = 1e3
"""Largest hand feedback gain Kp [1/s]."""
MAX_TOOL_LENGTH = 1.0
"""Longest tool on the flange [m]."""
MAX_WAYPOINTS = 1000
"""Most points of a ``waypoints`` path."""


@dataclass(frozen=True)
class Scenario:
    """Everything a simulation needs besides the resolver.

    Attributes:
        name: Scenario name.
        robot, world, trajectory: The arm, its bodies, the hand target path.
        q0: Start configuration [rad] (after the start procedure), (dof,).
        q0_given: q0 as written in the file [rad].
        duration: Simulated time [s].
        h: Control period [s] (also the RK4 step).
        kp: Hand position feedback gain Kp [1/s] (docs/method.md section 2).
        window: How far ahead [s] the measurement block sees the path (inf: everything).
        preview_end: What a preview past the path's end (or beyond the window) counts for:
            "hold", "drop" or "renormalise" (:mod:`redopt.preview`).
        tool_length: A tool on the flange [m], along its z axis; the hand is its tip (0: none).
        plant: The default plant.
        sampling: How a command acts over its period: "continuous" (a feedback law re-evaluated at
            the RK4 stages, the paper's simulation) or "held" (every command evaluated once, at the
            sample, and held: a digital controller's zero-order hold).
        latency: When a command takes effect after its sample: "none", "measured" (its compute
            time) or seconds; ``late``: a command later than the period is "apply"-ed or "drop"-ped
            (:mod:`redopt.loop`).
        potential: AMSIP options.
        source: The file it came from.
    """

    name: str
    robot: Robot
    world: World
    trajectory: Trajectory
    q0: Array
    q0_given: Array
    duration: float
    h: float
    kp: float = 10.0
    window: float = np.inf
    preview_end: str = "hold"
    tool_length: float = 0.0
    plant: Plant = field(default_factory=lambda: make_plant("ideal"))
    sampling: str = "continuous"
    latency: str | float = "none"
    late: str = "apply"
    potential: PotentialOptions = field(default_factory=PotentialOptions)
    description: str = ""
    source: str = "<scenario>"
    start: str = "ik"
    perturbation: Perturbation = field(default_factory=Perturbation)
    """How the seeds of a suite perturb this scene (``[perturb]``; none by default)."""
    family: str = ""
    """The family of problems the scene belongs to (e.g. "bookshelf_small" of MotionBenchMaker),
    which reports count successes over; "" for a scene of its own."""
    allow_start_in_collision: bool = False
    """A start in contact with a body, or within a resolver's safety distance of one, is meant (a
    study of recovery): neither the scene nor ``require_start_clear`` refuses it."""
    sensing: Sensing | None = None
    """Which bodies a resolver sees when (``[sensing]``, ``redopt.sensing``); None: every body from
    its ``visible_from``."""
    text: str = ""
    """The TOML text it was loaded from ("" for a scenario built from data); a run records it."""

    def __post_init__(self) -> None:
        freeze(self.q0, self.q0_given)

    @property
    def content_hash(self) -> str:
        """16 hex digits of the SHA-256 of what the scene is read from: its text, then the hashes
        of the robot's files (a URDF and its meshes, :attr:`Robot.files`) when it has any, so an
        edited mesh is a new scene and a scene without files keeps the hash of its text alone."""
        h = hashlib.sha256(self.text.encode())
        for digest in self.robot.files.values():
            h.update(b"\0" + digest.encode())
        return h.hexdigest()[:16]

    @property
    def path(self) -> HandPath:
        return self.trajectory.path

    @property
    def task(self) -> str:
        """ "pose" when the path carries an orientation target, else "position"."""
        return "position" if self.trajectory.orientation is None else "pose"

    @property
    def steps(self) -> int:
        """Number of control periods."""
        return int(round(self.duration / self.h))

    @property
    def loop(self) -> LoopRule:
        """The timing rule of its control loop (``sampling``, ``latency``, ``late``)."""
        return LoopRule(self.sampling, self.latency, self.late)

    @property
    def dynamic(self) -> bool:
        """Whether a body moves or emerges (or a sensing rule hides bodies): the simulator then
        places the bodies per step and hands resolvers only what is visible (``redopt.sensing``)."""
        return self.world.dynamic or self.sensing is not None


def shipped_scenarios() -> tuple[str, ...]:
    """Names of the scenarios that ship with redopt."""
    folder = resources.files("redopt") / "scenarios"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def scenario_file(name_or_path: str | Path) -> Path:
    """The file of a shipped scenario name, or the given path."""
    text = str(name_or_path)
    if text.endswith(".toml") or Path(text).exists():
        return Path(text)
    names = shipped_scenarios()
    if text not in names:
        raise UnknownNameError(
            f"scenario: unknown name {text!r}; shipped scenarios: {', '.join(names)} (or give a path to a .toml file)"
            + did_you_mean(text, names)
        )
    return Path(str(resources.files("redopt") / "scenarios" / f"{text}.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or a scenario TOML file by path."""
    candidate = scenario_file(name_or_path)
    return scenario_from_dict(read_toml(candidate), str(candidate))


_TOP = (
    "name",
    "description",
    "family",
    "robot",
    "task",
    "q0_deg",
    "start",
    "duration",
    "h",
    "kp",
    "window",
    "preview_end",
    "sampling",
    "latency",
    "late",
    "allow_start_in_collision",
    "tool_length",
    "path",
    "bodies",
    "plant",
    "amsip",
    "perturb",
    "sensing",
)


def scenario_from_dict(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Build and validate a Scenario from parsed TOML (see docs/scenarios.md)."""
    top = Table(data, source, "", _TOP)
    name = top.string("name", Path(source).stem)
    bad_name = limits.check_name(name)
    if bad_name is not None:
        raise top.error("name", bad_name)
    description = top.string("description", "")
    family = top.string("family", "")
    if family and limits.check_name(family) is not None:
        raise top.error("family", str(limits.check_name(family)))
    wrong = top.data.get("task", "position")
    if isinstance(wrong, str) and wrong not in TASKS:
        hint = did_you_mean(wrong, TASKS)
        raise top.unknown("task", f"unknown value {_brief(wrong)}; allowed: {', '.join(TASKS)}{hint}")
    task = top.string("task", "position", TASKS)
    tool_length = top.number("tool_length", 0.0, nonnegative=True, maximum=MAX_TOOL_LENGTH, unit="m")
    robot = _robot(top, source).with_task(task)
    if tool_length > 0:
        if 2 not in robot.task_rows:
            raise top.error(
                "tool_length",
                "a planar arm's flange z axis leaves its plane: give the tool as a longer last link (lengths)",
            )
        robot = robot.with_tool(tool_length)
    # revolute joints in degrees; a prismatic joint's entry is its position in metres
    slide = robot.chain.prismatic
    q0_raw = np.asarray(top.vector("q0_deg", robot.dof), dtype=float)
    q0_given = np.where(slide, q0_raw, np.deg2rad(q0_raw))
    outside = np.flatnonzero((q0_given < robot.lower) | (q0_given > robot.upper))
    if outside.size:
        i = int(outside[0])
        raise top.out_of_range(
            "q0_deg",
            f"joint {i + 1} = {q0_raw[i]:.2f} {'m' if slide[i] else 'deg'} is outside its limits "
            + (
                f"[{robot.lower[i]:.3f}, {robot.upper[i]:.3f}] m"
                if slide[i]
                else f"[{np.rad2deg(robot.lower[i]):.1f}, {np.rad2deg(robot.upper[i]):.1f}] deg"
            ),
        )
    start = top.string("start", "ik", START_MODES)
    h = top.number("h", 0.03, positive=True, minimum=H_RANGE[0], maximum=H_RANGE[1], unit="s")
    kp = top.number("kp", 10.0, nonnegative=True, maximum=MAX_KP, unit="1/s")
    window = top.number("window", np.inf, positive=True) if top.has("window") else np.inf
    if window < h:
        raise top.out_of_range(
            "window", f"expected at least one control period h = {h:g} s (the next target is seen then), got {window:g}"
        )
    preview_end = top.string("preview_end", "hold", PREVIEW_END)
    loop = LoopRule(**read_loop(top))
    trajectory = _trajectory(
        top.sub(
            "path",
            (
                "type",
                "start",
                "end",
                "center",
                "radius",
                "start_deg",
                "end_deg",
                "points",
                "duration",
                "scaling",
                "orientation_rpy_deg",
                "orientation_s",
                "q_deg",
            ),
        ),
        robot if task == "pose" else None,
        q0_given,
        arm=robot,
    )
    duration = top.number("duration", trajectory.duration, positive=True, maximum=MAX_DURATION, unit="s")
    if duration < h:
        raise top.out_of_range("duration", f"expected at least one control period h = {h} s, got {duration}")
    steps = int(round(duration / h))
    max_steps = limits.current().max_steps
    if steps > max_steps:
        raise top.out_of_range(
            "duration",
            f"duration / h = {duration:g} s / {h:g} s = {steps} control periods, more than the {max_steps} "
            "allowed (raise the bound with --max-steps)",
        )
    bodies = top.raw("bodies", [])
    if not isinstance(bodies, list):
        raise top.error("bodies", "expected an array of tables [[bodies]]")
    if len(bodies) > MAX_BODIES:
        raise top.out_of_range("bodies", f"expected at most {MAX_BODIES} bodies, got {len(bodies)}")
    world = World(robot, tuple(_body(b, source, i, duration) for i, b in enumerate(bodies)), source)
    if world.bodies and all(link.radius == 0 for link in robot.links) and not _radius_given(data):
        raise ConfigError(
            f"{source}: robot: the URDF has no collision geometry on its moving links, so redopt cannot keep "
            "them off the bodies; give capsules along its links with robot = { urdf = ..., radius = 0.05 } "
            "(a radius in m), or add <collision> elements to the URDF"
        )
    sensing = _sensing(top, world) if top.has("sensing") else None
    plant = _plant(top)
    potential = _potential(top)
    perturbation = read_perturbation(top.raw("perturb"), source) if top.has("perturb") else Perturbation()
    world.pair_mask(potential.exempt_target_links)  # rejects unknown link names
    allow_collision = top.raw("allow_start_in_collision", False)
    if not isinstance(allow_collision, bool):
        raise top.error("allow_start_in_collision", f"expected true or false, got {_brief(allow_collision)}")
    top.done()
    q0 = _start(robot, trajectory, q0_given, start, source)
    if not allow_collision:
        _check_start_clear(world, q0, source)
    if not isinstance(trajectory.path, JointPath):  # a joint path is reachable: it is made of configurations
        check_reachable(robot, trajectory, q0, source)
    return Scenario(
        name=name,
        robot=robot,
        world=world,
        trajectory=trajectory,
        q0=q0,
        q0_given=q0_given,
        duration=duration,
        h=h,
        kp=kp,
        window=window,
        preview_end=preview_end,
        tool_length=tool_length,
        plant=plant,
        sampling=loop.sampling,
        latency=loop.latency,
        late=loop.late,
        potential=potential,
        description=description,
        source=source,
        start=start,
        perturbation=perturbation,
        sensing=sensing,
        family=family,
        allow_start_in_collision=allow_collision,
    )


def _radius_given(data: dict[str, Any]) -> bool:
    """Whether the file's robot table sets a radius (a radius of 0 is then meant)."""
    spec = data.get("robot")
    return isinstance(spec, dict) and "radius" in spec


def _start_closest(world: World, q0: Array, margin: float, targets: bool) -> tuple[float, str, str, int] | None:
    """The start's closest link-body pair (its distance [m], link, body) and how many pairs are
    within ``margin`` [m], with the bodies where they are at t = 0 (the targets only if
    ``targets``); None if every pair is farther than ``margin``."""
    placed = world.at(0.0) if world.dynamic else world
    d = placed.distances(q0).distance.copy()
    if not targets:
        d[np.array([world.bodies[int(b)].role == "target" for b in world.pairs.body], dtype=bool)] = np.inf
    if not d.size or d.min() > margin:
        return None
    i = int(np.argmin(d))
    link = world.robot.links[int(world.pairs.link[i])].name
    return float(d[i]), link, world.bodies[int(world.pairs.body[i])].name, int(np.sum(d <= margin))


def _check_start_clear(world: World, q0: Array, source: str) -> None:
    """ConfigError unless every link-obstacle pair is clear (distance > 0) at the start q0, with
    the bodies where they are at t = 0 (targets left out: the hand works on them). A start in
    collision has every resolver collide from its first step, which a study of recovery asks for
    (``allow_start_in_collision = true``) and a scene made by mistake does not."""
    found = _start_closest(world, q0, 0.0, targets=False)
    if found is None:
        return
    d, link, body, inside = found
    raise ConfigError(
        f"{source}: q0_deg: the start has link {link!r} {-d * 1e3:.1f} mm inside body {body!r}"
        + (f" ({inside} pairs in contact)" if inside > 1 else "")
        + "; every resolver would start in collision: move the start or the body, or set "
        "allow_start_in_collision = true to study recovery"
    )


def require_start_clear(scenario: Scenario, margin: float, who: str) -> None:
    """ConfigError unless every link-body pair, targets included, is more than ``margin`` [m] apart
    at the start (the bodies at t = 0): a resolver that keeps a safety distance calls it in
    ``reset`` with that distance, so a start inside it is a failed run that says so, not a first
    step spent escaping. Nothing is checked when the scene allows a start in collision."""
    if scenario.allow_start_in_collision or not len(scenario.world.pairs):
        return
    found = _start_closest(scenario.world, scenario.q0, margin, targets=True)
    if found is None:
        return
    d, link, body, _ = found
    where = f"{d * 1e3:.2f} mm from" if d > 0 else f"{-d * 1e3:.2f} mm inside"
    raise ConfigError(
        f"{who}: the start has link {link!r} {where} body {body!r}, within its safety distance "
        f"{margin * 1e3:g} mm: move the start or the body, lower safety_distance, or set "
        "allow_start_in_collision = true in the scenario to study recovery"
    )


def _robot(top: Table, source: str) -> Robot:
    """``robot = "pa10"`` (default), ``"panda"`` or ``"iiwa14"``; a table ``{ preset = "planar", n, lengths,
    radius }``; or ``{ urdf = "arm.urdf", tip = "tool0" }`` (a path relative to the scenario's folder)."""
    spec = top.raw("robot", "pa10")
    allowed = f'allowed: {", ".join(robot_presets())}, a table with preset = "planar", or a table with urdf = "file"'
    if isinstance(spec, str):
        if spec not in robot_presets():
            raise top.unknown("robot", f"unknown preset {spec!r}{did_you_mean(spec, robot_presets())}; {allowed}")
        return PRESETS[spec]()
    t = Table(spec, source, "robot", ("preset", "n", "lengths", "radius", "urdf", "tip"))
    if t.has("urdf"):
        return _urdf_robot(t, source)
    preset = t.string("preset", choices=(*robot_presets(), "planar"))
    if preset != "planar":
        t.done()
        return PRESETS[preset]()
    n = t.integer("n", minimum=1, maximum=MAX_PLANAR_LINKS)
    lengths = t.vector("lengths", n, None) if t.has("lengths") else None
    if lengths is not None and not all(0 < x <= MAX_SIZE for x in lengths):
        raise t.out_of_range("lengths", f"expected link lengths > 0 and <= {MAX_SIZE:g} [m], got {lengths}")
    radius = t.number("radius", 0.03, nonnegative=True, maximum=MAX_RADIUS, unit="m")
    t.done()
    try:
        return planar(n, lengths, radius)
    except RedoptError as e:
        raise file_error(f"{source}: robot: {e}", e) from e


def _urdf_robot(t: Table, source: str) -> Robot:
    """A URDF robot of a scenario file: the path is relative to the file's folder."""
    t.allowed = ("urdf", "tip", "radius")
    name = t.string("urdf")
    tip = t.string("tip") if t.has("tip") else None
    radius = t.number("radius", nonnegative=True, maximum=MAX_RADIUS, unit="m") if t.has("radius") else None
    t.done()
    base = Path(source).parent if source != "<scenario>" and not source.startswith("<") else Path.cwd()
    path = base / name
    try:
        kind = "" if path.is_file() else "not a regular file" if path.exists() else "no such file"
    except OSError as e:  # a name too long for the file system
        kind = e.strerror or "unusable name"
    if not name.lower().endswith(".urdf") or kind:
        reason = f": {kind}" if kind and name.lower().endswith(".urdf") else ""
        raise t.error("urdf", f"expected a URDF file (*.urdf) relative to {base}, got {name[:200]!r}{reason}")
    import warnings

    from .urdf import load_urdf

    try:
        with warnings.catch_warnings():  # a scene says it in one line, or runs kinematics (below)
            warnings.filterwarnings("ignore", message=".*no collision geometry on the links that move")
            return load_urdf(path, tip=tip, radius=radius)
    except RedoptError as e:
        raise file_error(f"{source}: robot.urdf: {e}", e) from e


def _orientation(t: Table, robot: Robot, q0: Array) -> OrientationPath:
    """A pose task's target rotations: ``orientation_rpy_deg`` one [roll, pitch, yaw] (constant) or
    several (slerped, at ``orientation_s`` or evenly spaced); default: the hand's rotation at q0."""
    if not t.has("orientation_rpy_deg"):
        if t.has("orientation_s"):
            raise t.error("orientation_s", "needs orientation_rpy_deg (the rotations at these path parameters)")
        return OrientationPath.constant(robot.hand_pose(q0)[:3, :3])
    raw = t.raw("orientation_rpy_deg")
    number = (int, float)
    if isinstance(raw, list) and raw and all(isinstance(x, number) for x in raw):
        keys, fields = [raw], ["orientation_rpy_deg"]
    elif isinstance(raw, list) and raw and all(isinstance(x, list) for x in raw):
        keys, fields = raw, [f"orientation_rpy_deg[{i}]" for i in range(len(raw))]
    else:
        raise t.error(
            "orientation_rpy_deg", f"expected [roll, pitch, yaw] [deg] or a list of such triples, got {_brief(raw)}"
        )
    if len(keys) > MAX_WAYPOINTS:
        raise t.out_of_range("orientation_rpy_deg", f"expected at most {MAX_WAYPOINTS} rotations, got {len(keys)}")
    rows = [
        Table({f: k}, t.source, t.where, (f,)).vector(f, 3, bound=3600, unit="deg")
        for f, k in zip(fields, keys, strict=True)
    ]
    s = None
    if t.has("orientation_s"):
        if len(rows) < 2:
            raise t.error("orientation_s", "needs at least 2 rotations in orientation_rpy_deg (1 is a constant)")
        s = t.vector("orientation_s", len(rows))
        if s[0] != 0.0 or s[-1] != 1.0 or any(b <= a for a, b in zip(s[:-1], s[1:], strict=True)):
            raise t.out_of_range("orientation_s", f"expected increasing values from 0 to 1, got {_brief(s)}")
    try:
        return OrientationPath.from_rpy_deg(rows, s)
    except RedoptError as e:
        raise file_error(f"{t.source}: path: {e}", e) from e


def _trajectory(t: Table, robot: Robot | None = None, q0: Array | None = None, arm: Robot | None = None) -> Trajectory:
    """The hand path; with ``robot`` (a pose task) also its orientation target (default: the hand's
    rotation at ``q0``). ``arm``: the scenario's robot, for a ``joints`` path (None: a body's path,
    which has no joints)."""
    kind = t.string("type", choices=("segment", "arc", "waypoints", "joints") if arm is not None else PATH_TYPES)
    for key in ("orientation_rpy_deg", "orientation_s"):
        if robot is None and t.has(key):
            raise t.error(key, 'applies only to task = "pose" (this file\'s task is "position")')
    path: HandPath
    try:
        if kind == "segment":
            path = Segment(as_point(_point(t, "start"), "start"), as_point(_point(t, "end"), "end"))
        elif kind == "arc":
            path = Arc(
                as_point(_point(t, "center"), "center"),
                t.number("radius", positive=True, maximum=MAX_SIZE, unit="m"),
                t.number("start_deg", minimum=-3600, maximum=3600, unit="deg"),
                t.number("end_deg", minimum=-3600, maximum=3600, unit="deg"),
            )
        elif kind == "joints":
            path = _joint_path(t, arm)
        else:
            pts = t.raw("points")
            if not isinstance(pts, list) or len(pts) < 2:
                raise t.error("points", f"expected at least 2 points [[x, y, z], ...], got {_brief(pts)}")
            if len(pts) > MAX_WAYPOINTS:
                raise t.out_of_range("points", f"expected at most {MAX_WAYPOINTS} points, got {len(pts)}")
            rows = [_point(Table({"p": p}, t.source, f"path.points[{i}]", ("p",)), "p") for i, p in enumerate(pts)]
            path = Waypoints(tuple(as_point(r, "points") for r in rows))
        if robot is not None and isinstance(path, JointPath):  # a pose along a joint path: the hand's own
            for key in ("orientation_rpy_deg", "orientation_s"):
                if t.has(key):
                    raise t.error(key, 'a joints path gives the hand its rotation: leave it out (type = "joints")')
            orientation: Any = JointOrientation(path)
        else:
            orientation = _orientation(t, robot, q0) if robot is not None and q0 is not None else None
        traj = Trajectory(
            path,
            t.number("duration", positive=True, maximum=MAX_DURATION, unit="s"),
            t.string("scaling", "quintic", SCALINGS),  # type: ignore[arg-type]
            orientation,
        )
    except ConfigError:
        raise
    except RedoptError as e:
        raise file_error(f"{t.source}: {t.where}: {e}", e) from e  # "path", or a body's "bodies[i].path"
    t.allowed = {
        "segment": ("type", "start", "end", "duration", "scaling"),
        "arc": ("type", "center", "radius", "start_deg", "end_deg", "duration", "scaling"),
        "waypoints": ("type", "points", "duration", "scaling"),
        "joints": ("type", "q_deg", "duration", "scaling"),
    }[kind] + (("orientation_rpy_deg", "orientation_s") if robot is not None else ())
    t.done()
    return traj


PATH_TYPES = ("segment", "arc", "waypoints")
"""The path types of a body's path (a hand path may also be ``joints``)."""


def _joint_path(t: Table, robot: Robot | None) -> JointPath:
    """A ``joints`` path: the hand along joint waypoints ``q_deg`` (degrees; a prismatic joint's
    entry in metres), each within the joint limits."""
    if robot is None:  # not reached: a body's path cannot be of type joints
        raise t.error("type", "a joints path needs the scenario's robot")
    rows = t.raw("q_deg")
    if not isinstance(rows, list) or len(rows) < 2:
        raise t.error("q_deg", f"expected at least 2 waypoints [[q1, ..., q{robot.dof}], ...], got {_brief(rows)}")
    if len(rows) > MAX_WAYPOINTS:
        raise t.out_of_range("q_deg", f"expected at most {MAX_WAYPOINTS} waypoints, got {len(rows)}")
    slide = robot.chain.prismatic
    Q = []
    for i, row in enumerate(rows):
        raw = np.asarray(Table({"q": row}, t.source, f"path.q_deg[{i}]", ("q",)).vector("q", robot.dof), float)
        q = np.where(slide, raw, np.deg2rad(raw))
        outside = np.flatnonzero((q < robot.lower - 1e-9) | (q > robot.upper + 1e-9))
        if outside.size:
            j = int(outside[0])
            raise t.out_of_range("q_deg", f"waypoint {i}: joint {j + 1} = {raw[j]:.3f} is outside its limits")
        Q.append(tuple(np.clip(q, robot.lower, robot.upper).tolist()))
    return JointPath(robot, tuple(Q))


def _brief(v: Any) -> str:
    text = repr(v) if not isinstance(v, int) or abs(v) < 10**30 else "<a huge integer>"
    return text if len(text) <= 60 else text[:55] + "..."


def _point(t: Table, key: str) -> list[float]:
    """A point [m] within MAX_DISTANCE of the base."""
    p = t.vector(key, 3, bound=MAX_DISTANCE, unit="m")
    if sum(x * x for x in p) > MAX_DISTANCE**2:
        raise t.error(key, f"expected a point within {MAX_DISTANCE:g} m of the base, got {p}")
    return p


_MOTION_KEYS = ("velocity", "path", "start_time", "angular_velocity_deg", "visible_from")
"""A body's keys of a dynamic scene (docs/scenarios.md, "Moving and emerging bodies")."""


def _body(data: Any, source: str, index: int, duration: float = MAX_DURATION) -> Body:
    """A body of a scenario file: its shape's dimensions are checked by the shape's constructor."""
    dims = {d.name for kind in SHAPES.values() for d in kind.dimensions}
    t = Table(
        data,
        source,
        f"bodies[{index}]",
        ("name", "role", "shape", "position", "rpy_deg", *_MOTION_KEYS, *sorted(dims)),
    )
    name = t.string("name", f"body{index}")
    role = t.string("role", "obstacle", ("target", "obstacle"))
    kind = SHAPES[t.string("shape", choices=tuple(sorted(SHAPES)))]
    values = {d.name: t.number(d.name) if d.count == 1 else t.vector(d.name, d.count) for d in kind.dimensions}
    try:
        shape = kind(**values)
    except ValueRangeError as e:  # its message starts with the field name
        raise file_error(f"{t.source}: {t.where}.{e}", e) from e
    motion = _motion(t, duration)
    position = _point(t, "position") if motion is None or motion.path is None else motion.position(np.zeros(3), 0.0)
    rpy = t.vector("rpy_deg", 3, [0.0, 0.0, 0.0], bound=360.0, unit="deg")
    visible_from = t.number("visible_from", 0.0, nonnegative=True, maximum=MAX_DURATION, unit="s")
    t.allowed = ("name", "role", "shape", "position", "rpy_deg", *_MOTION_KEYS, *(d.name for d in kind.dimensions))
    t.done()
    if motion is not None and motion.velocity is not None:
        end = np.asarray(position) + np.asarray(motion.velocity) * duration
        if float(np.linalg.norm(end)) > MAX_DISTANCE:
            raise t.out_of_range(
                "velocity",
                f"the body would be {float(np.linalg.norm(end)):.1f} m from the base at t = {duration:g} s; "
                f"expected it to stay within {MAX_DISTANCE:g} m",
            )
    return Body.from_rpy(name, shape, position, rpy, role, motion, visible_from)  # type: ignore[arg-type]


_SPEED_SAMPLES = 2001
"""Times at which a body's own path is checked against the speed bound."""


def _motion(t: Table, duration: float) -> Motion | None:
    """A body's motion: ``velocity = [vx, vy, vz]`` [m/s] or ``path = { ... }`` (a hand path's
    table, with ``start_time`` [s] when it starts), and ``angular_velocity_deg`` [deg/s]."""
    if t.has("velocity") and t.has("path"):
        raise t.error("path", "give either velocity (a constant velocity) or path (a path of its own), not both")
    if t.has("path") and t.has("position"):
        raise t.error("position", "a body with a path starts at the path's start: leave position out")
    if t.has("start_time") and not t.has("path"):
        raise t.error("start_time", "applies only to a body with a path (when the path starts)")
    spin = (
        t.vector("angular_velocity_deg", 3, bound=float(np.rad2deg(MAX_TURN_RATE)), unit="deg/s")
        if t.has("angular_velocity_deg")
        else None
    )
    if spin is not None and float(np.linalg.norm(spin)) > np.rad2deg(MAX_TURN_RATE):
        raise t.out_of_range("angular_velocity_deg", f"expected a rate of at most {np.rad2deg(MAX_TURN_RATE):g} deg/s")
    omega = (0.0, 0.0, 0.0) if spin is None else tuple(float(x) for x in np.deg2rad(spin))
    if t.has("velocity"):
        v = t.vector("velocity", 3, bound=MAX_SPEED, unit="m/s")
        if float(np.linalg.norm(v)) > MAX_SPEED:
            raise t.out_of_range("velocity", f"expected a speed of at most {MAX_SPEED:g} m/s, got {v}")
        return Motion(velocity=(v[0], v[1], v[2]), angular_velocity=omega)  # type: ignore[arg-type]
    if t.has("path"):
        start = t.number("start_time", 0.0, nonnegative=True, maximum=MAX_DURATION, unit="s")
        path_table = t.sub(
            "path",
            ("type", "start", "end", "center", "radius", "start_deg", "end_deg", "points", "duration", "scaling"),
        )
        path = _trajectory(path_table)
        times = np.linspace(0.0, path.duration, _SPEED_SAMPLES)
        fastest = float(np.max(np.linalg.norm(path.velocity(times), axis=-1)))
        if fastest > MAX_SPEED:
            raise t.out_of_range(
                "path", f"expected a body moving at most {MAX_SPEED:g} m/s, got {fastest:.4g} m/s at its fastest"
            )
        return Motion(path=path, start=start, angular_velocity=omega)  # type: ignore[arg-type]
    if spin is not None:
        return Motion(velocity=(0.0, 0.0, 0.0), angular_velocity=omega)  # type: ignore[arg-type]
    return None


def _sensing(top: Table, world: World) -> Sensing:
    """``[sensing]``: ``type = "range"`` with ``range`` [m], or ``type = "view"`` with ``size`` and
    ``offset`` [m]; ``bodies``: the names it covers (default: every obstacle)."""
    t = top.sub("sensing", ("type", "range", "size", "offset", "bodies"))
    kind = t.string("type", choices=SENSING_KINDS)
    names = tuple(t.strings("bodies", []))
    if len(names) > MAX_BODIES:
        raise t.out_of_range("bodies", f"expected at most {MAX_BODIES} names, got {len(names)}")
    known = [b.name for b in world.bodies]
    for n in names:
        if n not in known:
            raise t.unknown("bodies", f"unknown body {_brief(n)}; bodies: {', '.join(known)}{did_you_mean(n, known)}")
    if kind == "range":
        t.allowed = ("type", "range", "bodies")
        out = Sensing("range", range=t.number("range", positive=True, maximum=MAX_RANGE, unit="m"), bodies=names)
    else:
        t.allowed = ("type", "size", "offset", "bodies")
        size = t.vector("size", 3, bound=MAX_RANGE, unit="m")
        if any(x <= 0 for x in size):
            raise t.out_of_range("size", f"expected edge lengths > 0 [m], got {size}")
        offset = t.vector("offset", 3, [0.0, 0.0, 0.0], bound=MAX_RANGE, unit="m")
        out = Sensing("view", size=tuple(size), offset=tuple(offset), bodies=names)  # type: ignore[arg-type]
    t.done()
    return out


def _plant(top: Table) -> Plant:
    if not top.has("plant"):
        return make_plant("ideal")
    spec = read_plant_table(top.sub("plant", PLANT_KEYS), default_type="ideal")
    return make_plant(spec.pop("type"), f"{top.source}: plant", **spec)


def _potential(top: Table) -> PotentialOptions:
    if not top.has("amsip"):
        return PotentialOptions()
    t = top.sub("amsip", ("sigma", "combine", "weight", "cutoff", "exempt_target_links"))
    opts = PotentialOptions(
        sigma=t.number("sigma", 0.07, positive=True, maximum=MAX_SIZE, unit="m"),
        combine=t.string("combine", "product", COMBINE_MODES),  # type: ignore[arg-type]
        weight=t.number("weight", 0.01, nonnegative=True, maximum=1e6),
        cutoff=t.number("cutoff", positive=True, maximum=MAX_DISTANCE, unit="m") if t.has("cutoff") else None,
        exempt_target_links=tuple(t.strings("exempt_target_links", [])),
    )
    t.done()
    return opts


def _start(robot: Robot, trajectory: Trajectory, q0: Array, start: str, source: str) -> Array:
    p0 = trajectory.position(0.0)
    R0 = trajectory.rotation(0.0) if trajectory.orientation is not None else None
    if start == "as_is" or _on_target(robot, q0, p0, R0):
        return q0
    res = solve_task(robot, p0, q0, R0, iterations=200, tol=1e-9)
    if not res.converged:
        raise ConfigError(
            f"{source}: path: the path start {np.round(p0, 4).tolist()} m is out of reach from q0_deg "
            f"(IK stopped {res.error:.4f} m away{_angle_text(res.angle_error, R0)})"
        )
    return res.q


def _on_target(robot: Robot, q: Array, p: Array, R: Array | None) -> bool:
    """Whether the hand at q is within 1 mm (and, for a pose task, 1 mrad) of the target."""
    if R is None:
        return bool(np.linalg.norm(robot.hand_position(q) - p) <= _ON_PATH_TOL)
    T = robot.hand_pose(q)
    e = task_error(robot, T[:3, 3], p, T[:3, :3], R)
    rows = robot.task_rows
    linear = np.linalg.norm([x for x, r in zip(e, rows, strict=True) if r < 3])
    angle = np.linalg.norm([x for x, r in zip(e, rows, strict=True) if r >= 3])
    return bool(linear <= _ON_PATH_TOL and angle <= _ON_PATH_ANGLE_TOL)


def _angle_text(angle: Any, R: Array | None) -> str:
    return "" if R is None else f" and {float(angle):.4f} rad from the orientation"


def check_reachable(robot: Robot, trajectory: Trajectory, q0: Array, source: str) -> None:
    """IK chained along the path from q0: every sample point (and, for a pose task, the path's
    rotation there) must be reached within 1 mm (and 1 mrad)."""
    q = q0
    pose = trajectory.orientation is not None
    for s in np.linspace(0.0, 1.0, _REACH_SAMPLES):
        t = s * trajectory.duration
        p = trajectory.position(t)
        R = trajectory.rotation(t) if pose else None
        res = solve_task(robot, p, q, R, iterations=100, tol=1e-6)
        if res.error > _ON_PATH_TOL or res.angle_error > _ON_PATH_ANGLE_TOL:
            raise ConfigError(
                f"{source}: path: the point {np.round(p, 4).tolist()} m (t = {t:.2f} s) is out of reach "
                f"(IK from the previous path point stopped {res.error:.4f} m away{_angle_text(res.angle_error, R)})"
            )
        q = res.q


def load_instance(
    text: str, source: str, seed: int, perturbation: Perturbation | None = None
) -> tuple[Scenario, Perturbation]:
    """Seed ``seed``'s instance of the scenario TOML ``text`` (a fresh object every call), and the
    perturbation used: ``perturbation`` if given, else the file's own ``[perturb]``
    (``redopt.perturb``)."""
    data = parse_toml(text, source)
    own = read_perturbation(data["perturb"], source) if "perturb" in data else Perturbation()
    used = own if perturbation is None else perturbation
    return replace(instance(scenario_from_dict, data, source, seed, used), text=text), used


def robot_presets() -> tuple[str, ...]:
    """Presets a scenario names as a string (``robot = "panda"``): every entry of
    ``redopt.presets.PRESETS`` (read when asked: a preset is one entry there) but ``planar``,
    which takes a table."""
    return tuple(name for name in PRESETS if name != "planar")
