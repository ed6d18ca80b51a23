"""A serial manipulator: a joint chain (:mod:`redopt.chain`; a DH table is one way to build it),
its limits, collision capsules, avoidance points and task (the presets are in :mod:`redopt.presets`).

A Robot is immutable once built: its arrays are read-only and its attributes cannot be rebound
(a plug-in that writes ``robot.lower[0] = 5`` gets an error instead of changing the next case).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .chain import Chain
from .checks import as_configuration, as_vector, require_positive
from .dh import DHTable
from .errors import ShapeError, ValueRangeError

__all__ = [
    "AvoidancePoint",
    "LinkCapsule",
    "Link",
    "TASK_ROWS",
    "Robot",
    "Visual",
    "freeze",
]

Array = NDArray[np.float64]

_SAME_POINT_TOL = 1e-9  # [m] frame origins closer than this at every sample coincide
_RANK_TOL = 1e-7  # [m/rad] singular values above this count for the structural rank
_RANK_SAMPLES = 24  # random configurations used to find structural ranks
TOOL_RADIUS = 0.02
"""[m] Radius of the capsule :meth:`Robot.with_tool` adds to a robot of link capsules."""


def _translation_z(length: float) -> Array:
    T = np.eye(4)
    T[2, 3] = length
    return T


@dataclass(frozen=True)
class AvoidancePoint:
    """An intermediate point of the chain whose avoidance ellipsoid enters AMSI.

    Attributes:
        name: e.g. "elbow".
        frame: Index of the DH frame whose origin it is (it moves with joints 1..frame).
        rank: Structural (generic) rank of its first avoidance matrix.
    """

    name: str
    frame: int
    rank: int


@dataclass(frozen=True)
class Link:
    """A collision capsule of the arm: a segment with a radius, each end a point fixed in a frame.

    Attributes:
        name: e.g. "forearm".
        start: Frame index of the proximal end point.
        end: Frame index of the distal end point; the capsule moves rigidly with this frame.
        radius: Capsule radius [m].
        fixed: True when no joint moves it (e.g. the base column).
        is_hand: True for a capsule that carries the hand (it may touch the target).
        points: The two end points in their frames (frame ``start``, frame ``end``) [m], (2, 3);
            zeros for a segment between two frame origins.
    """

    name: str
    start: int
    end: int
    radius: float
    fixed: bool
    is_hand: bool
    points: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class LinkCapsule:
    """A collision capsule given in the frame of an arm link (as a URDF's collision geometry is).

    Attributes:
        name: e.g. "link4".
        link: 0 for the base link (world-fixed), k for the link moved by joint k (1..dof); the
            fixed links after the last joint (flange, hand) belong to link dof.
        a, b: The segment's end points in that link's frame [m] (equal for a sphere).
        radius: [m], > 0.
    """

    name: str
    link: int
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Visual:
    """How a link looks (a URDF's ``<visual>``), for drawing only: a mesh file or a primitive shape.

    Attributes:
        link: The arm link it moves with, numbered as :attr:`LinkCapsule.link` (0: the base).
        origin: Its pose in that link's frame (the URDF frame of the link moved by joint ``link``;
            see :mod:`redopt.chain`), a 4x4 homogeneous transform as rows.
        file: The mesh file (a resolved absolute path, not read until drawn); "" for a primitive.
        scale: The mesh's scale factors along its own x, y, z.
        shape: "mesh", "box", "cylinder" or "sphere".
        size: [m] box (x, y, z); cylinder (radius, length) along its z; sphere (radius,); mesh ().
        color: The URDF material's r, g, b, a in 0..1, or None.
        name: The URDF link it belongs to.
        own: Whether the mesh file lies in the URDF's own folders (its folder, or the ROS package
            holding it: the nearest parent folder with a ``package.xml``): the viewer draws, and a
            recording carries, only such files unless asked to take any (``redopt show --any-mesh``).
    """

    link: int
    origin: tuple[tuple[float, float, float, float], ...]
    file: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    shape: str = "mesh"
    size: tuple[float, ...] = ()
    color: tuple[float, float, float, float] | None = None
    name: str = ""
    own: bool = True


def freeze(*values: Any) -> None:
    """Make numpy arrays read-only, in place: the given ones and those inside tuples, lists, dicts
    or objects' attributes (``__dict__`` and ``__slots__``) among them (one level), so that shared
    scenario data cannot be changed."""
    for v in values:
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
        elif isinstance(v, tuple | list):
            freeze(*(x for x in v if isinstance(x, np.ndarray)))
        elif isinstance(v, dict):
            freeze(*(x for x in v.values() if isinstance(x, np.ndarray | tuple)))
        elif v is not None and not isinstance(v, str | int | float):
            attrs = dict(getattr(v, "__dict__", {}))
            for klass in type(v).__mro__:
                slots = vars(klass).get("__slots__", ())
                for name in (slots,) if isinstance(slots, str) else slots:
                    if hasattr(v, name):
                        attrs[name] = getattr(v, name)
            freeze(*(x for x in attrs.values() if isinstance(x, np.ndarray)))


class ReadOnly:
    """Instances refuse attribute assignment once ``self._frozen`` is set (the end of ``__init__``)."""

    def __setattr__(self, key: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is read-only: cannot set {key!r}")
        super().__setattr__(key, value)

    def __delattr__(self, key: str) -> None:
        raise AttributeError(f"{type(self).__name__} is read-only: cannot delete {key!r}")


TASK_ROWS = {"position": (0, 1, 2), "pose": (0, 1, 2, 3, 4, 5)}
"""Task rows of the named tasks of a spatial arm in the 6-row hand Jacobian (linear x, y, z, then
angular x, y, z)."""


class Robot(ReadOnly):
    """A serial arm: its joint chain, limits, collision capsules, avoidance points and task.

    Args:
        name: Human-readable name.
        chain: The joints (:class:`redopt.chain.Chain`), or a standard DH table.
        lower, upper: Joint position limits [rad or m], each (dof,).
        velocity_limit: Joint speed limits [rad/s or m/s], (dof,).
        link_radii: One capsule radius [m] per segment between consecutive distinct frame origins
            (from the base to the hand), see :attr:`links`, or one radius for every segment; or None
            with ``capsules``.
        task_rows: Rows of the 6-row hand Jacobian (linear x, y, z, angular x, y, z) that form the
            task (docs/method.md section 2): (0, 1, 2) for a 3-D position task, (0, 1) for a
            planar arm, (0, ..., 5) for a pose task; see :meth:`with_task`.
        point_names: Names of the avoidance points, base to hand; default "joint<k>".
        link_names: Names of the segment capsules, base to hand; default "link<i>".
        capsules: Collision capsules given in link frames (a URDF's), instead of ``link_radii``.
        visuals: How the links look (a URDF's visual meshes), for the viewer only; kept as
            :attr:`visuals` (empty for the presets).
        files: The files the robot was read from (a URDF and its meshes), path to SHA-256 (the
            first 16 hex digits); kept as :attr:`files` (empty for the presets).

    The avoidance points are the distinct frame origins that move but are not the hand and that the
    task's self-motion can move: their structural ranks (the maximal ranks of 1M_i over random
    configurations, found once here) are at least 1.
    """

    def __init__(
        self,
        name: str,
        chain: Chain | DHTable,
        lower: Sequence[float],
        upper: Sequence[float],
        velocity_limit: Sequence[float],
        link_radii: Sequence[float] | float | None = None,
        task_rows: Sequence[int] = (0, 1, 2),
        point_names: Sequence[str] | None = None,
        link_names: Sequence[str] | None = None,
        capsules: Sequence[LinkCapsule] | None = None,
        visuals: Sequence[Visual] = (),
        files: Mapping[str, str] | None = None,
    ) -> None:
        self._spec = dict(
            name=name, chain=chain, lower=lower, upper=upper, velocity_limit=velocity_limit,
            link_radii=link_radii, point_names=point_names, link_names=link_names, capsules=capsules,
            visuals=visuals, files=files,
        )  # fmt: skip
        self.name = name
        self.chain = chain if isinstance(chain, Chain) else Chain.from_dh(chain)
        n = self.chain.dof
        self.lower = as_vector(lower, n, "lower")
        self.upper = as_vector(upper, n, "upper")
        if np.any(self.lower >= self.upper):
            raise ValueRangeError(
                f"lower, upper: each lower limit must be below its upper limit, got "
                f"lower={self.lower.tolist()} upper={self.upper.tolist()}"
            )
        self.velocity_limit = as_vector(velocity_limit, n, "velocity_limit")
        for i, v in enumerate(self.velocity_limit):
            require_positive(v, f"velocity_limit[{i}]")
        rows = tuple(int(r) for r in task_rows)
        if not rows or len(set(rows)) != len(rows) or not set(rows) <= set(range(6)):
            raise ValueRangeError(f"task_rows: expected distinct entries of 0..5, got {task_rows}")
        self.task_rows = rows
        self.visuals: tuple[Visual, ...] = tuple(visuals)
        """How the links look (:class:`Visual`, a URDF's visual meshes), for drawing only."""
        self.files: dict[str, str] = dict(files or {})
        """The files the robot was read from, path to SHA-256 (16 hex digits): a URDF first, then
        the meshes it names; empty for a robot built in code."""
        for i, v in enumerate(self.visuals):
            if not (isinstance(v, Visual) and isinstance(v.link, int | np.integer) and 0 <= v.link <= n):
                raise ValueRangeError(f"visuals[{i}]: expected a Visual on a link in [0, {n}], got {v!r}")

        groups, moving = self._origin_groups()
        hand_group = len(groups) - 1
        if capsules is None:
            self.links = self._segment_links(groups, moving, link_radii, link_names)
        elif link_radii is not None:
            raise ShapeError("link_radii, capsules: give one of them, not both")
        else:
            self.links = self._capsule_links(capsules)
        point_groups = [g for i, g in enumerate(groups) if moving[i] and i != hand_group]
        pnames = list(point_names) if point_names is not None else [f"joint{g[0] + 1}" for g in point_groups]
        if len(pnames) != len(point_groups):
            raise ShapeError(
                f"point_names: expected {len(point_groups)} names (frames {[g[0] for g in point_groups]}), "
                f"got {len(pnames)}"
            )
        self._attach = np.array([g[0] for g in point_groups], dtype=int)
        self._attach_all = np.concatenate([[n], self._attach]).astype(int)
        self._link_frames = np.array([(l.start, l.end) for l in self.links], dtype=int).reshape(-1, 2)
        self._link_points = np.array([l.points for l in self.links], dtype=float).reshape(-1, 2, 3)
        self._link_offsets = bool(np.any(self._link_points != 0))
        ranks = self._structural_ranks()
        # a point the self-motion cannot move (rank 0, e.g. the wrist under a pose task) is no avoidance point
        keep = np.flatnonzero(ranks > 0)
        self._attach = self._attach[keep]
        self._attach_all = np.concatenate([[n], self._attach]).astype(int)
        self.points: tuple[AvoidancePoint, ...] = tuple(
            AvoidancePoint(pnames[i], int(self._attach[j]), int(ranks[i])) for j, i in enumerate(keep)
        )
        self.ranks = np.array([p.rank for p in self.points], dtype=int)
        """Structural ranks of the avoidance points, (P,)."""
        freeze(*vars(self).values())
        self._frozen = True

    # -- construction helpers -------------------------------------------------------------
    def _samples(self, count: int) -> Array:
        rng = np.random.default_rng(12345)
        return rng.uniform(self.lower, self.upper, size=(count, self.dof))

    def _origin_groups(self) -> tuple[list[list[int]], list[bool]]:
        """Group consecutive frames whose origins coincide; flag groups that move."""
        O = self.chain.frames(self._samples(_RANK_SAMPLES))[..., :3, 3]  # (S, n+1, 3)
        groups: list[list[int]] = [[0]]
        for k in range(1, self.dof + 1):
            if np.max(np.linalg.norm(O[:, k] - O[:, groups[-1][0]], axis=-1)) < _SAME_POINT_TOL:
                groups[-1].append(k)
            else:
                groups.append([k])
        moving = [bool(np.ptp(O[:, g[0]], axis=0).max() > _SAME_POINT_TOL) for g in groups]
        if not moving[-1]:
            raise ValueRangeError("chain: the hand (last frame origin) does not move with any joint")
        return groups, moving

    @staticmethod
    def _segment_links(
        groups: list[list[int]],
        moving: list[bool],
        link_radii: Sequence[float] | float | None,
        link_names: Sequence[str] | None,
    ) -> tuple[Link, ...]:
        """Capsules on the segments between consecutive distinct frame origins."""
        radii = np.asarray(link_radii if link_radii is not None else (), dtype=float)
        if radii.ndim == 0:  # one radius for every segment
            radii = np.full(len(groups) - 1, float(radii))
        if radii.shape != (len(groups) - 1,):
            raise ShapeError(
                f"link_radii: expected {len(groups) - 1} radii (one per segment between distinct "
                f"frame origins {[g[0] for g in groups]}), got shape {radii.shape}"
            )
        for i, r in enumerate(radii):
            if not (np.isfinite(r) and r >= 0):
                raise ValueRangeError(f"link_radii[{i}]: expected a finite radius >= 0 [m], got {r}")
        lnames = list(link_names) if link_names is not None else [f"link{i + 1}" for i in range(len(radii))]
        if len(lnames) != len(radii):
            raise ShapeError(f"link_names: expected {len(radii)} names, got {len(lnames)}")
        return tuple(
            Link(
                name=lnames[i],
                start=groups[i][-1],
                end=groups[i + 1][0],
                radius=float(radii[i]),
                fixed=not moving[i + 1],
                is_hand=(i + 2 == len(groups)),
            )
            for i in range(len(radii))
        )

    def _capsule_links(self, capsules: Sequence[LinkCapsule]) -> tuple[Link, ...]:
        """Capsules given in link frames, expressed in the chain's frames (link k: frame k C_k^-1)."""
        n, chain = self.dof, self.chain
        if not capsules:
            raise ShapeError("capsules: expected at least one capsule")
        names = [c.name for c in capsules]
        if len(set(names)) != len(names):
            raise ValueRangeError(f"capsules: names must be distinct, got {names}")
        Q = self._samples(_RANK_SAMPLES)
        T = chain.frames(Q)
        links = []
        for i, c in enumerate(capsules):
            if not (isinstance(c.link, int | np.integer) and 0 <= c.link <= n):
                raise ValueRangeError(f"capsules[{i}].link: expected a link index in [0, {n}], got {c.link!r}")
            if not (np.isfinite(c.radius) and c.radius > 0):
                raise ValueRangeError(f"capsules[{i}].radius: expected a finite radius > 0 [m], got {c.radius}")
            to_frame = np.linalg.inv(chain.base if c.link == 0 else chain.after[c.link - 1])
            ends = []
            for field in ("a", "b"):
                p = as_vector(getattr(c, field), 3, f"capsules[{i}].{field}")
                ends.append(to_frame[:3, :3] @ p + to_frame[:3, 3])
            world = np.einsum("sij,ej->sei", T[:, c.link, :3, :3], np.array(ends)) + T[:, c.link, None, :3, 3]
            links.append(
                Link(
                    name=c.name,
                    start=c.link,
                    end=c.link,
                    radius=float(c.radius),
                    fixed=bool(np.ptp(world, axis=0).max() <= _SAME_POINT_TOL),
                    is_hand=c.link == n,
                    points=(tuple(ends[0].tolist()), tuple(ends[1].tolist())),
                )
            )
        return tuple(links)

    def _structural_ranks(self) -> Array:
        q = self._samples(_RANK_SAMPLES)
        J_task, J_points = self.hand_and_point_jacobians(q)
        # exact (undamped) projector onto the null space of the task Jacobian
        _, sv, Vt = np.linalg.svd(J_task)
        V_range = np.swapaxes(Vt[..., : len(self.task_rows), :], -1, -2)
        N = np.eye(self.dof) - V_range @ np.swapaxes(V_range, -1, -2)
        s = np.linalg.svd(J_points @ N[:, None], compute_uv=False)  # (S, P, 3)
        return (s > _RANK_TOL).sum(axis=-1).max(axis=0) if len(self._attach) else np.zeros(0, int)

    # -- public API -----------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Number of joints."""
        return self.chain.dof

    @property
    def task_dim(self) -> int:
        """Task dimension m (the number of task rows)."""
        return len(self.task_rows)

    @property
    def orientation_rows(self) -> tuple[int, ...]:
        """The task's angular rows (3, 4, 5 -> 0, 1, 2 of the angular velocity); empty for a position task."""
        return tuple(r - 3 for r in self.task_rows if r >= 3)

    @property
    def point_names(self) -> tuple[str, ...]:
        """Names of the avoidance points, base to hand."""
        return tuple(p.name for p in self.points)

    def with_task(self, task: str | Sequence[int]) -> Robot:
        """This robot with another task: "position" (its linear rows: 0, 1, 2, or 0, 1 for a planar
        arm), "pose" (those and the angular rows: all six, or x, y, yaw for a planar arm) or explicit
        rows of the 6-row hand Jacobian. The structural ranks are found again for the task."""
        if isinstance(task, str):
            if task not in TASK_ROWS:
                raise ValueRangeError(f"task: expected one of {', '.join(TASK_ROWS)}, got {task!r}")
            linear = tuple(r for r in self.task_rows if r < 3)
            rows = linear if task == "position" else linear + ((5,) if linear == (0, 1) else (3, 4, 5))
        else:
            rows = tuple(int(r) for r in task)
        if rows == self.task_rows:
            return self
        return Robot(**self._spec, task_rows=rows)  # type: ignore[arg-type]

    def with_tool(self, length: float, radius: float = TOOL_RADIUS) -> Robot:
        """This robot with a straight tool of ``length`` [m] on the flange, along the last frame's
        z axis; the hand (the task point) is the tool's tip. A DH chain whose last row has a = 0
        and alpha = 0 takes it as d_n + length (the same frames); any other chain as a translation
        after the tip. The hand's collision volume follows: a robot of segment capsules stretches
        its hand segment to the tip (its radius kept); a robot of link capsules gains a capsule
        "tool" of ``radius`` [m] from the flange to the tip."""
        require_positive(length, "tool length")
        chain = self.chain
        dh = chain.dh
        if dh is not None and dh.a[-1] == 0 and dh.alpha[-1] == 0:
            new_chain = Chain.from_dh(replace(dh, d=(*dh.d[:-1], dh.d[-1] + float(length))))
        else:
            after = np.array(chain.after)
            after[-1] = after[-1] @ _translation_z(float(length))
            new_chain = replace(chain, after=after, dh=None)
        spec = dict(self._spec, chain=new_chain, task_rows=self.task_rows)
        capsules = self._spec["capsules"]
        if capsules is not None:
            require_positive(radius, "tool radius")
            x, y, z = (float(v) for v in chain.after[-1][:3, 3])
            u, v, w = (float(v) for v in new_chain.after[-1][:3, 3])
            spec["capsules"] = [*capsules, LinkCapsule("tool", self.dof, (x, y, z), (u, v, w), float(radius))]  # type: ignore[misc]
        return Robot(**spec)  # type: ignore[arg-type]

    def check_q(self, q: Any, name: str = "q") -> Array:
        """``q`` as a float array (..., dof) [rad]; ShapeError / ValueRangeError otherwise."""
        return as_configuration(q, self.dof, name)

    def within_limits(self, q: Any) -> NDArray[np.bool_]:
        """True where every joint angle of q lies within [lower, upper], shape (...)."""
        q = self.check_q(q)
        return np.all((q >= self.lower) & (q <= self.upper), axis=-1)

    def fk(self, q: Any) -> Array:
        """Transforms of the chain's frames 0..dof (frame dof is the hand), (..., dof+1, 4, 4)."""
        return self.chain.frames(self.check_q(q))

    def frame_origins(self, q: Any) -> Array:
        """Origins of the chain's frames [m], shape (..., dof+1, 3)."""
        return self.fk(q)[..., :3, 3]

    def hand_position(self, q: Any) -> Array:
        """Hand (last frame origin) position [m], shape (..., 3)."""
        return self.fk(q)[..., -1, :3, 3]

    def hand_pose(self, q: Any) -> Array:
        """Hand pose: the transform (..., 4, 4) of the last frame (world-aligned rotation, position [m])."""
        return self.fk(q)[..., -1, :, :]

    def hand_jacobian(self, q: Any, rows: str = "position") -> Array:
        """Hand Jacobian: "position" (..., 3, dof) [m/rad], or "pose" (..., 6, dof), linear then
        angular velocity, both in world axes."""
        if rows not in TASK_ROWS:
            raise ValueRangeError(f"rows: expected one of {', '.join(TASK_ROWS)}, got {rows!r}")
        return self.jacobians_from_frames(self.fk(q), TASK_ROWS[rows])

    def task_jacobian(self, q: Any) -> Array:
        """The task rows of the hand Jacobian (..., m, dof)."""
        return self.jacobians_from_frames(self.fk(q), self.task_rows)

    def jacobians_from_frames(self, T: Array, rows: Sequence[int]) -> Array:
        """Rows ``rows`` of the 6-row hand Jacobian (..., len(rows), dof) from the frames T."""
        rows = list(rows)
        linear = self.chain.point_jacobians(T, [self.dof], T[..., -1:, :3, 3])[..., 0, :, :]
        if max(rows) < 3:
            return linear[..., rows, :]  # a copy, also for all three rows (its layout sets matmul's rounding)
        return np.concatenate((linear, self.chain.angular_jacobian(T)), axis=-2)[..., rows, :]

    def point_positions(self, q: Any) -> Array:
        """Avoidance point positions [m], shape (..., P, 3)."""
        return self.fk(q)[..., :3, 3][..., self._attach, :]

    def point_jacobians(self, q: Any) -> Array:
        """Avoidance point position Jacobians [m/rad], shape (..., P, 3, dof)."""
        return self.hand_and_point_jacobians(q)[1]

    def hand_and_point_jacobians(self, q: Any) -> tuple[Array, Array]:
        """Task Jacobian (..., m, dof) and avoidance point Jacobians (..., P, 3, dof) from one FK."""
        T = self.fk(q)
        J = self.chain.point_jacobians(T, self._attach_all, T[..., :3, 3][..., self._attach_all, :])
        J_points = J[..., 1:, :, :]
        if max(self.task_rows) < 3:
            return J[..., 0, :, :][..., self.task_rows, :], J_points
        J_task = np.concatenate((J[..., 0, :, :], self.chain.angular_jacobian(T)), axis=-2)[..., self.task_rows, :]
        return J_task, J_points

    def jacobian_at(self, q: Any, frame: int, point: Any) -> Array:
        """Position Jacobian (..., 3, dof) of a world point (..., 3) moving with ``frame``."""
        return self.jacobians_at(self.fk(q), [frame], np.asarray(point, dtype=float)[..., None, :])[..., 0, :, :]

    def jacobians_at(self, T: Array, frames: Sequence[int] | NDArray[np.int_], points: Array) -> Array:
        """Position Jacobians (..., P, 3, dof) of world points (..., P, 3) moving with ``frames`` (P,),
        from the frames T."""
        return self.chain.point_jacobians(T, frames, points)

    def link_ends(self, T: Array) -> Array:
        """World end points (..., L, 2, 3) [m] of the link capsules, from the frames T (..., dof+1, 4, 4)."""
        ends = T[..., :3, 3][..., self._link_frames, :]
        if self._link_offsets:
            R = T[..., :3, :3][..., self._link_frames, :, :]
            ends = ends + np.einsum("...ij,...j->...i", R, self._link_points)
        return ends

    def to_urdf(self, path: str | Path) -> Path:
        """Write this robot as a URDF file (joints, limits, capsules as cylinders with end spheres)
        that pinocchio, MuJoCo and yourdfpy load; see :func:`redopt.urdf_export.write_urdf`."""
        from .urdf_export import write_urdf

        return write_urdf(self, path)

    def random_configurations(self, rng: np.random.Generator, size: int | tuple[int, ...]) -> Array:
        """Configurations drawn uniformly within the joint limits, shape (size..., dof)."""
        shape = (size,) if isinstance(size, int) else tuple(size)
        return rng.uniform(self.lower, self.upper, size=shape + (self.dof,))

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, dof={self.dof}, points={self.point_names})"
