"""What the viewer draws, computed from runs alone (no viser here): the arm's capsules at every step
and their clearance colours, its visual meshes (a URDF's) and their link frames, the bodies as
meshes, the previews and imaginary arms of the paper's controllers, and where a command-line
argument finds its run."""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..bench.run_folders import run_folder_of
from ..errors import ConfigError
from ..geometry.shapes.capsule import capsule_trimesh
from ..run import Run

if TYPE_CHECKING:
    from ..geometry import Body
    from ..robot import Robot, Visual
    from ..scenario import Scenario

__all__ = [
    "Mesh",
    "RunScene",
    "VisualMesh",
    "visual_mesh",
    "link_frames",
    "tint",
    "capsule_mesh",
    "body_mesh",
    "segment_poses",
    "load_runs",
    "scene_difference",
    "CLEAR",
    "NEAR",
    "CONTACT",
    "UNPAIRED",
    "MESH_GREY",
    "TARGET",
    "OBSTACLE",
    "RUN_COLORS",
    "DEFAULT_INFLUENCE",
]

Array = NDArray[np.float64]
Rgb = tuple[int, int, int]

CLEAR: Rgb = (46, 170, 90)
"""A link farther than the influence distance from every body."""
NEAR: Rgb = (245, 166, 35)
"""A link within the influence distance of a body, not touching it."""
CONTACT: Rgb = (214, 39, 40)
"""A link in contact with (or inside) a body: its clearance is <= 0."""
UNPAIRED: Rgb = (150, 156, 168)
"""A link without pairs (e.g. the fixed base column): no clearance to show."""
MESH_GREY: Rgb = (186, 188, 192)
"""A visual mesh whose file and URDF material give no colour."""
TINT = 0.55
"""How much of its clearance colour a one-colour visual mesh takes when near a body or in contact."""
TARGET: Rgb = (44, 160, 44)
"""Target objects (``redopt.plot.TARGET_COLOR``, tab:green), drawn translucent."""
OBSTACLE: Rgb = (115, 115, 115)
"""Obstacles (``redopt.plot.OBSTACLE_COLOR``, grey 0.45)."""
RUN_COLORS: tuple[Rgb, ...] = ((31, 119, 180), (255, 127, 14), (148, 103, 189), (140, 86, 75))
"""The colour of each overlaid run (its arm in "run" colouring, its hand path, imaginary arms, previews)."""
DEFAULT_INFLUENCE = 0.1
"""[m] the influence distance of a run whose resolver has none (the qp resolver's default d_i)."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in its own frame: vertices (V, 3) [m], faces (F, 3) vertex indices."""

    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]


def _mesh(m: Any) -> Mesh:
    return Mesh(np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32))


def capsule_mesh(radius: float, length: float) -> Mesh:
    """A capsule of ``radius`` around the segment from z = -length/2 to length/2 (a sphere if 0)."""
    return _mesh(capsule_trimesh(radius, length))


def body_mesh(body: Body) -> Mesh:
    """The body's shape as a mesh in the body's frame (:meth:`redopt.geometry.Shape.mesh`: exact
    for the shipped kinds, the convex hull of its hull points for any other)."""
    return _mesh(body.shape.mesh())


@dataclass(frozen=True)
class VisualMesh:
    """A visual (:class:`redopt.robot.Visual`) loaded for drawing, in its own frame, unscaled.

    Attributes:
        mesh: All its triangles (a file's parts placed as the file says).
        glb: The file as GLB with its own colours (materials, vertex colours), or None when it has
            none (an STL, an OBJ without materials, a primitive): then it is drawn in one colour.
    """

    mesh: Mesh
    glb: bytes | None = None


def visual_mesh(visual: Visual) -> VisualMesh | None:
    """The triangles (and the file's colours) of a visual; None, with a warning, for a mesh file
    that cannot be read. Each file is read once (trimesh) and kept while it is unchanged."""
    import trimesh

    if visual.shape == "box":
        return VisualMesh(_mesh(trimesh.creation.box(extents=visual.size)))
    if visual.shape == "cylinder":
        radius, length = visual.size
        return VisualMesh(_mesh(trimesh.creation.cylinder(radius=radius, height=length, sections=32)))
    if visual.shape == "sphere":
        return VisualMesh(_mesh(trimesh.creation.icosphere(subdivisions=3, radius=visual.size[0])))
    try:
        return _load_visual(visual.file, os.stat(visual.file).st_mtime_ns)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        warnings.warn(f"viewer: visual mesh {visual.file} of link {visual.name!r}: cannot read it: {e}", stacklevel=2)
        return None


@functools.lru_cache(maxsize=64)
def _load_visual(file: str, mtime_ns: int) -> VisualMesh:
    import trimesh

    loaded = trimesh.load(file)
    scene = loaded if isinstance(loaded, trimesh.Scene) else trimesh.Scene(loaded)
    parts = list(scene.geometry.values())
    if not parts or not all(isinstance(g, trimesh.Trimesh) for g in parts):
        raise ValueError("no triangles in it")
    mesh = _mesh(scene.to_mesh())
    if len(mesh.faces) == 0:
        raise ValueError("no triangles in it")
    mesh.vertices.setflags(write=False)
    mesh.faces.setflags(write=False)
    colored = any(getattr(g.visual, "kind", None) is not None for g in parts)
    return VisualMesh(mesh, bytes(scene.export(file_type="glb")) if colored else None)


def link_frames(robot: Robot, T: Array) -> Array:
    """The URDF link frames (..., dof+1, 4, 4) of the arm links 0..dof (those of :class:`Visual`
    and :class:`redopt.robot.LinkCapsule`: link k is frame k C_k^-1, link 0 the world's) from the
    chain's frames T (..., dof+1, 4, 4)."""
    chain = robot.chain
    C = np.concatenate([chain.base[None], np.asarray(chain.after)[: robot.dof]])
    return np.asarray(T @ np.linalg.inv(C))


def tint(base: Rgb, state: Rgb) -> Rgb:
    """A one-colour visual mesh's colour: its own, turned :data:`TINT` of the way to ``state`` when
    that is :data:`NEAR` or :data:`CONTACT` (clear and unpaired links keep their colour)."""
    if state not in (NEAR, CONTACT):
        return base
    return tuple(int(round((1 - TINT) * b + TINT * c)) for b, c in zip(base, state, strict=True))  # type: ignore[return-value]


def quaternion_z_to(d: Array) -> Array:
    """Unit quaternions (..., 4), w x y z, of the shortest rotations taking +z to the unit vectors d (..., 3)."""
    w = 1.0 + d[..., 2]
    q = np.stack([w, -d[..., 1], d[..., 0], np.zeros_like(w)], axis=-1)
    flip = w < 1e-9  # d = -z: half a turn about x
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_wxyz(R: Any) -> tuple[float, float, float, float]:
    """The unit quaternion w x y z of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    return (float(w), float(x), float(y), float(z))


def segment_poses(ends: Array) -> tuple[Array, Array]:
    """Midpoints (..., 3) and orientations (..., 4, w x y z) of segments (..., 2, 3) whose
    capsule meshes lie along z (a zero-length segment keeps the identity)."""
    mid = ends.mean(axis=-2)
    v = ends[..., 1, :] - ends[..., 0, :]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    d = np.where(n > 1e-12, v / np.where(n > 1e-12, n, 1.0), np.array([0.0, 0.0, 1.0]))
    return mid, quaternion_z_to(d)


@dataclass(frozen=True)
class ArmPoses:
    """A robot's link capsules along a run: midpoints (K, ..., L, 3) and orientations (K, ..., L, 4)."""

    position: Array
    wxyz: Array


def matrices_wxyz(R: Array) -> Array:
    """Unit quaternions (..., 4), w x y z, of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(np.asarray(R, dtype=float).reshape(-1, 3, 3)).as_quat()
    return np.asarray(np.roll(xyzw, 1, axis=-1).reshape(*np.shape(R)[:-2], 4))


def arm_poses(robot: Robot, q: Array) -> ArmPoses:
    """The capsule poses of ``robot`` at the configurations q (..., dof)."""
    mid, wxyz = segment_poses(robot.link_ends(robot.fk(q)))
    return ArmPoses(mid, wxyz)


def link_lengths(robot: Robot, q: Array) -> Array:
    """The segment length of each link capsule at q (dof,) [m] (the links are rigid: any q will do)."""
    ends = robot.link_ends(robot.fk(q))
    return np.asarray(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=-1))


@dataclass
class RunScene:
    """One run as the viewer draws it (built by :meth:`from_run`).

    Attributes:
        run: The log.
        label: How the viewer names it ("cluttered / pinv, seed 0").
        scenario: The scene instance it ran on (``redopt.plot.run_scenario``).
        arm: The link capsules at every step.
        clearance: (K, L) each link's smallest pair distance [m] at each step; NaN for a link without pairs.
        influence: [m] the distance below which a link shows as near a body.
        imaginary: The capsules of the imaginary arms (``info/q_tilde``, (K, p, L)), or None.
        previews: (K, p, 3) the previewed targets r_d(t + i interval), or None.
        links: The frames of the arm links that carry visual meshes (:attr:`visual_links`), poses
            (K, V, ...) at every step; None for a robot without :attr:`~redopt.robot.Robot.visuals`.
        visual_links: The arm link index of each of those frames, (V,).
    """

    run: Run
    label: str
    scenario: Scenario
    arm: ArmPoses
    clearance: Array
    influence: float
    imaginary: ArmPoses | None = None
    previews: Array | None = None
    links: ArmPoses | None = None
    visual_links: tuple[int, ...] = ()

    @classmethod
    def from_run(cls, run: Run, scenario: Scenario | None = None, influence: float | None = None) -> RunScene:
        """Compute what is drawn of ``run``. ``scenario``: its scene instance (None: rebuilt from the
        run, ``redopt.plot.run_scenario``); ``influence``: None takes the run's
        ``influence_distance`` setting if its resolver has one, else :data:`DEFAULT_INFLUENCE`."""
        if scenario is None:
            from ..plot import run_scenario

            scenario = run_scenario(run)
        if run.steps == 0:
            raise ConfigError(f"run {run.scenario} / {run.resolver}: has no steps to show")
        robot = scenario.robot
        names = [link.name for link in robot.links]
        if list(run.link_names) != names:
            raise ConfigError(
                f"run {run.scenario} / {run.resolver}: its links {list(run.link_names)} are not those of "
                f"the scene's robot {robot.name} {names} (the scenario file changed since the run?)"
            )
        q = np.asarray(run["q"], dtype=float)
        clearance = np.full((run.steps, len(names)), np.nan)
        for name, values in run.link_clearance().items():
            clearance[:, names.index(name)] = values
        if influence is None:
            influence = float(run.params.get("influence_distance", DEFAULT_INFLUENCE) or DEFAULT_INFLUENCE)
        imaginary = previews = None
        q_tilde = run.info.get("q_tilde")
        if q_tilde is not None and q_tilde.ndim == 3 and q_tilde.shape[-1] == robot.dof:
            imaginary = arm_poses(robot, np.asarray(q_tilde, dtype=float))
            previews = _previews(run, scenario, q_tilde.shape[1])
        label = f"{run.scenario} / {run.resolver}, seed {run.seed}"
        links, visual_links = None, tuple(sorted({v.link for v in robot.visuals}))
        if visual_links:
            F = link_frames(robot, robot.fk(q))[:, list(visual_links)]
            links = ArmPoses(F[..., :3, 3], matrices_wxyz(F[..., :3, :3]))
        return cls(
            run, label, scenario, arm_poses(robot, q), clearance, float(influence), imaginary, previews,
            links, visual_links,
        )  # fmt: skip

    @property
    def t(self) -> Array:
        """The time of each step [s]."""
        return np.asarray(self.run["t"], dtype=float)

    def index(self, t: float) -> int:
        """The step shown at time t [s]: the last one that started at or before t (the first before it starts)."""
        return int(np.clip(np.searchsorted(self.t, t + 1e-9, side="right") - 1, 0, self.run.steps - 1))

    def link_colors(self, k: int) -> list[Rgb]:
        """The clearance colour of each link at step k."""
        return [_clearance_color(d, self.influence) for d in self.clearance[k]]

    def visual_link_colors(self, k: int) -> list[Rgb]:
        """The clearance colour of each arm link of :attr:`visual_links` at step k: that of its
        capsules' smallest clearance (:data:`UNPAIRED` if none of them has pairs)."""
        robot, d = self.scenario.robot, self.clearance[k]
        out = []
        for index in self.visual_links:
            mine = d[[j for j, link in enumerate(robot.links) if link.end == index and np.isfinite(d[j])]]
            out.append(_clearance_color(float(mine.min()) if len(mine) else np.nan, self.influence))
        return out


def _clearance_color(d: float, influence: float) -> Rgb:
    if not np.isfinite(d):
        return UNPAIRED
    return CONTACT if d <= 0 else NEAR if d <= influence else CLEAR


def _previews(run: Run, scenario: Scenario, count: int) -> Array | None:
    """The previewed targets of each step (K, count, 3), as the resolver saw them (its ``interval``
    setting and the scene's window), or None if its settings do not say."""
    interval = run.params.get("interval")
    if not isinstance(interval, int | float) or interval <= 0 or run.params.get("count", count) != count:
        return None
    t = np.asarray(run["t"], dtype=float)
    times = np.minimum(t[:, None] + interval * np.arange(1, count + 1), t[:, None] + scenario.window)
    return np.asarray(scenario.trajectory.position(times.ravel())).reshape(len(t), count, 3)


def scene_difference(a: Scenario, b: Scenario) -> str:
    """How two scene instances differ (robot, or a body's name, shape or pose), "" if they are the same."""
    if a.robot.name != b.robot.name or [link.name for link in a.robot.links] != [link.name for link in b.robot.links]:
        return f"robot {a.robot.name} vs {b.robot.name}"
    names_a, names_b = [x.name for x in a.world.bodies], [x.name for x in b.world.bodies]
    if names_a != names_b:
        return f"bodies {names_a} vs {names_b}"
    for x, y in zip(a.world.bodies, b.world.bodies, strict=True):
        if x.shape != y.shape or x.role != y.role:
            return f"body {x.name!r}: {x.shape} ({x.role}) vs {y.shape} ({y.role})"
        moved = float(np.linalg.norm(np.subtract(x.position, y.position)))
        if moved > 1e-9 or not np.allclose(x.rotation, y.rotation, atol=1e-9):
            return f"body {x.name!r} is {moved * 1e3:.1f} mm apart (or turned)"
    return ""


def load_runs(args: Sequence[str]) -> list[Run]:
    """The runs named by command-line arguments: each a run directory (``run.json`` + ``run.npz``),
    or a results directory followed by a case id or a unique prefix of one. ConfigError otherwise."""
    runs, i = [], 0
    while i < len(args):
        path = Path(args[i])
        if (path / "run.json").is_file():
            runs.append(Run.load(path))
            i += 1
        elif (path / "runs").is_dir():
            if i + 1 >= len(args):
                raise ConfigError(f"{path}: a results directory: give a case id after it")
            runs.append(Run.load(run_folder_of(path, args[i + 1]), root=path))
            i += 2
        else:
            raise ConfigError(f"{path}: neither a run directory (run.json, run.npz) nor a results directory (runs/)")
    return runs
