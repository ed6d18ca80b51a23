"""Target objects and obstacles backed by python-fcl, and link-object distances.

The robot's links are capsules (``Robot.links``). A :class:`World` holds bodies (each a target
object or an obstacle) and precomputes, once, the link-body pairs that can matter: every moving link
against every body, except the hand link against target objects (the hand must touch them). Fixed
links (the base column) are not paired; a body that overlaps one is rejected at construction.

Distances are signed (negative = penetration depth) as FCL's GJK/EPA gives them, accurate to about
1e-6 m. Witness points are in the base frame; the normal points from the link towards the body.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import fcl
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from . import sdf
from .checks import as_vector, require_positive
from .errors import ConfigError, ValueRangeError
from .robot import Robot

__all__ = ["Sphere", "Box", "Cylinder", "Capsule", "Body", "Distances", "World", "Shape", "body_distance"]

Array = NDArray[np.float64]
Role = Literal["target", "obstacle"]


@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` [m] centred on the body's position."""

    radius: float

    def geometry(self) -> Any:
        return fcl.Sphere(require_positive(self.radius, "sphere.radius"))

    def half_extent(self) -> Array:
        return np.full(3, self.radius)


@dataclass(frozen=True)
class Box:
    """Box of edge lengths ``size`` (x, y, z) [m] centred on the body's position."""

    size: tuple[float, float, float]

    def geometry(self) -> Any:
        s = as_vector(self.size, 3, "box.size")
        for i, x in enumerate(s):
            require_positive(x, f"box.size[{i}]")
        return fcl.Box(*s)

    def half_extent(self) -> Array:
        return np.asarray(self.size, dtype=float) / 2


@dataclass(frozen=True)
class Cylinder:
    """Cylinder of ``radius`` and ``height`` [m] along the body's z axis, centred on its position."""

    radius: float
    height: float

    def geometry(self) -> Any:
        return fcl.Cylinder(
            require_positive(self.radius, "cylinder.radius"), require_positive(self.height, "cylinder.height")
        )

    def half_extent(self) -> Array:
        return np.array([self.radius, self.radius, self.height / 2])


@dataclass(frozen=True)
class Capsule:
    """Capsule of ``radius`` and segment ``length`` [m] along the body's z axis, centred on its position."""

    radius: float
    length: float

    def geometry(self) -> Any:
        return fcl.Capsule(
            require_positive(self.radius, "capsule.radius"),
            require_positive(self.length, "capsule.length", allow_zero=True),
        )

    def half_extent(self) -> Array:
        return np.array([self.radius, self.radius, self.length / 2 + self.radius])


Shape = Sphere | Box | Cylinder | Capsule


@dataclass(frozen=True)
class Body:
    """A rigid object of the scene.

    Attributes:
        name: Unique name.
        shape: Its geometry.
        position: Centre in the base frame [m].
        rotation: Rotation matrix (3x3) of the body frame in the base frame.
        role: "target" (the hand works on it) or "obstacle".
    """

    name: str
    shape: Shape
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    role: Role = "obstacle"

    @staticmethod
    def from_rpy(name: str, shape: Shape, position: Any, rpy_deg: Any = (0, 0, 0), role: Role = "obstacle") -> Body:
        """Body with rotation from roll-pitch-yaw angles [deg] about fixed x, y, z."""
        R = Rotation.from_euler("xyz", as_vector(rpy_deg, 3, f"{name}.rpy_deg"), degrees=True).as_matrix()
        p = as_vector(position, 3, f"{name}.position")
        return Body(name, shape, tuple(p.tolist()), tuple(map(tuple, R.tolist())), role)

    def aabb(self) -> tuple[Array, Array]:
        """Axis-aligned bounding box (lower, upper) corners [m]."""
        R = np.asarray(self.rotation)
        e = np.abs(R) @ self.shape.half_extent()
        p = np.asarray(self.position)
        return p - e, p + e


@dataclass(frozen=True)
class Distances:
    """Signed distances of every link-body pair of a :class:`World` at one configuration.

    Attributes:
        distance: (K,) signed distance [m], negative = penetration depth.
        on_link: (K, 3) witness point on the link capsule [m].
        on_body: (K, 3) witness point on the body [m].
        normal: (K, 3) unit vector from the link towards the body (for d < 0, the direction
            that separates them).
        exact: (K,) False where the broad phase skipped the pair (its AABB gap exceeded the
            cutoff); there ``distance`` is that gap, a lower bound, and the points are NaN.
        on_axis: (K, 3) the point of the link's axis segment closest to ``on_body`` [m]. Take
            distance derivatives at this point: a capsule is symmetric about its axis, so a joint
            that spins the link about its axis moves ``on_link`` but not the distance.
    """

    distance: Array
    on_link: Array
    on_body: Array
    normal: Array
    exact: NDArray[np.bool_]
    on_axis: Array


@dataclass
class World:
    """Bodies around a robot, and the link-body pairs whose distances are computed.

    Args:
        robot: The robot whose links are paired with the bodies.
        bodies: Target objects and obstacles.
        source: File the world came from, for error messages.
    """

    robot: Robot
    bodies: tuple[Body, ...]
    source: str = "<world>"
    pairs: tuple[tuple[int, int], ...] = field(init=False)

    def __post_init__(self) -> None:
        names = [b.name for b in self.bodies]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"{self.source}: bodies: duplicate names {dup}; every body needs its own name")
        self._geoms: list[Any] = []  # FCL objects need their geometries kept alive
        self._body_objs = []
        for b in self.bodies:
            try:
                g = b.shape.geometry()
            except ValueRangeError as e:
                raise ConfigError(f"{self.source}: body {b.name!r}: {e}") from e
            self._geoms.append(g)
            self._body_objs.append(
                fcl.CollisionObject(g, fcl.Transform(np.asarray(b.rotation), np.asarray(b.position)))
            )
        links = self.robot.links
        self._link_start = np.array([l.start for l in links], dtype=int)
        self._link_end = np.array([l.end for l in links], dtype=int)
        self._link_radius = np.array([l.radius for l in links])
        # a capsule joins two origins of one rigid body: its length and its pose in the body's
        # frame (the link's end frame) are the same at every q, so find them once at q = 0
        T0 = self.robot.fk(np.zeros(self.robot.dof))
        self._link_local = np.empty((len(links), 4, 4))
        self._link_objs = []
        for li, l in enumerate(links):
            p0, p1 = T0[l.start, :3, 3], T0[l.end, :3, 3]
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = _rotation_z_to(p1 - p0), (p0 + p1) / 2
            self._link_local[li] = np.linalg.solve(T0[l.end], pose)
            capsule = fcl.Capsule(max(l.radius, 1e-9), float(np.linalg.norm(p1 - p0)))
            self._link_objs.append(fcl.CollisionObject(capsule, fcl.Transform()))
        self._request = _REQUEST
        self._check_base_clear()
        self.pairs = tuple(
            (li, bi)
            for li, link in enumerate(links)
            if not link.fixed
            for bi, body in enumerate(self.bodies)
            if not (link.is_hand and body.role == "target")
        )
        self._pair_link = np.array([p[0] for p in self.pairs], dtype=int)
        self.paired_links = np.unique(self._pair_link)
        """Indices of the links that have at least one pair, ascending."""
        self._pair_body = np.array([p[1] for p in self.pairs], dtype=int)
        lo, hi = zip(*(b.aabb() for b in self.bodies), strict=True) if self.bodies else ((), ())
        self._body_lo = np.array(lo).reshape(-1, 3)
        self._body_hi = np.array(hi).reshape(-1, 3)
        self._build_sdf_groups()

    @property
    def pair_names(self) -> tuple[str, ...]:
        """ "link/body" for every pair, in the order of :class:`Distances` arrays."""
        return tuple(f"{self.robot.links[li].name}/{self.bodies[bi].name}" for li, bi in self.pairs)

    @property
    def targets(self) -> tuple[Body, ...]:
        return tuple(b for b in self.bodies if b.role == "target")

    @property
    def obstacles(self) -> tuple[Body, ...]:
        return tuple(b for b in self.bodies if b.role == "obstacle")

    def _check_base_clear(self) -> None:
        q = np.zeros(self.robot.dof)
        self._place_links(self.robot.fk(q))
        for li, link in enumerate(self.robot.links):
            if not link.fixed:
                continue
            for bi, body in enumerate(self.bodies):
                d = self._pair_distance(li, bi)[0]
                if d <= 0:
                    raise ConfigError(
                        f"{self.source}: body {body.name!r} overlaps the robot's fixed link {link.name!r} "
                        f"(signed distance {d:.3f} m); move it clear of the base"
                    )

    def _place_links(self, T: Array) -> Array:
        """Move the link capsules to the frames T (dof+1, 4, 4); return segment ends (L, 2, 3)."""
        poses = T[self._link_end] @ self._link_local  # (L, 4, 4)
        for obj, P in zip(self._link_objs, poses, strict=True):
            obj.setTransform(fcl.Transform(P[:3, :3], P[:3, 3]))
        O = T[:, :3, 3]
        return np.stack((O[self._link_start], O[self._link_end]), axis=1)

    def _pair_distance(self, li: int, bi: int) -> tuple[float, Array, Array]:
        res = fcl.DistanceResult()
        d = fcl.distance(self._link_objs[li], self._body_objs[bi], self._request, res)
        return float(d), np.asarray(res.nearest_points[0], float), np.asarray(res.nearest_points[1], float)

    def distances(self, q: Any, cutoff: float = np.inf, frames: Array | None = None) -> Distances:
        """Signed distances of all pairs at configuration q (dof,).

        ``cutoff`` [m]: the broad phase (capsule AABB against body AABB) skips the narrow phase of
        pairs whose AABB gap exceeds it; those are marked ``exact=False``. ``frames``: the FK of q
        (``robot.fk(q)``) when the caller has it already.
        """
        q = self.robot.check_q(q)
        if q.ndim != 1:
            raise ValueRangeError(
                f"q: World.distances takes one configuration (dof,), got shape {q.shape}; use distances_batch"
            )
        ends = self._place_links(self.robot.fk(q) if frames is None else frames)
        K = len(self.pairs)
        dist = np.empty(K)
        on_link = np.full((K, 3), np.nan)
        on_body = np.full((K, 3), np.nan)
        gap = self._aabb_gaps(ends)
        exact = gap <= cutoff
        for k, (li, bi) in enumerate(self.pairs):
            if not exact[k]:
                dist[k] = gap[k]
                continue
            dist[k], on_link[k], on_body[k] = self._pair_distance(li, bi)
        normal = on_body - on_link
        norm = np.linalg.norm(normal, axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            normal = np.where(norm > 1e-12, normal / norm, np.nan)
        # FCL's witness points of a penetrating pair run from the body into the link: flip so that
        # the normal always points the way the body lies from the link
        normal = np.where((dist < 0)[:, None], -normal, normal)
        a, b = ends[self._pair_link, 0], ends[self._pair_link, 1]
        ab = b - a
        s = np.clip(np.sum((on_body - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
        return Distances(dist, on_link, on_body, normal, exact, a + s[:, None] * ab)

    def _aabb_gaps(self, ends: Array) -> Array:
        """Gap between each pair's capsule AABB and body AABB [m] (0 when they overlap), from
        segment ends (..., L, 2, 3); shape (..., K)."""
        r = self._link_radius[:, None]
        lo = ends.min(axis=-2) - r
        hi = ends.max(axis=-2) + r
        li, bi = self._pair_link, self._pair_body
        sep = np.maximum(0.0, np.maximum(lo[..., li, :] - self._body_hi[bi], self._body_lo[bi] - hi[..., li, :]))
        return np.linalg.norm(sep, axis=-1)

    def distances_batch(self, Q: Any, cutoff: float = np.inf, method: Literal["fcl", "analytic"] = "fcl") -> Array:
        """Signed distances (..., K) of a batch of configurations (..., dof), e.g. a GA population.

        ``method="fcl"``: kinematics and the broad phase are vectorised, FCL's narrow phase is
        called per pair and configuration; pairs skipped by ``cutoff`` carry their AABB gap, as in
        :meth:`distances`. ``method="analytic"``: exact SDF distances of redopt.sdf, fully
        vectorised (about 3x faster on a 90-individual population, and exact where FCL's GJK is
        not, e.g. a segment parallel to a box face); ``cutoff`` is not used."""
        if method == "analytic":
            return self._analytic(Q)
        if method != "fcl":
            raise ValueRangeError(f"method: expected 'fcl' or 'analytic', got {method!r}")
        Q = self.robot.check_q(Q)
        flat = Q.reshape(-1, self.robot.dof)
        T = self.robot.fk(flat)  # (B, dof+1, 4, 4)
        poses = T[:, self._link_end] @ self._link_local  # (B, L, 4, 4)
        O = T[..., :3, 3]
        ends = np.stack((O[:, self._link_start], O[:, self._link_end]), axis=2)  # (B, L, 2, 3)
        gaps = self._aabb_gaps(ends)  # (B, K)
        out = gaps.copy()
        todo = gaps <= cutoff
        objs, bodies, pairs = self._link_objs, self._body_objs, self.pairs
        for b in np.flatnonzero(todo.any(axis=1)):
            for obj, P in zip(objs, poses[b], strict=True):
                obj.setTransform(fcl.Transform(P[:3, :3], P[:3, 3]))
            for k in np.flatnonzero(todo[b]):
                li, bi = pairs[k]
                out[b, k] = fcl.distance(objs[li], bodies[bi], self._request, fcl.DistanceResult())
        return out.reshape(Q.shape[:-1] + (len(self.pairs),))

    def _analytic(self, Q: Any) -> Array:
        Q = self.robot.check_q(Q)
        O = self.robot.fk(Q)[..., :3, 3]  # (..., dof+1, 3)
        out = np.empty(Q.shape[:-1] + (len(self.pairs),))
        for kind, (ks, R, c, params) in self._sdf_groups.items():
            li = self._pair_link[ks]
            # segment ends in each pair's body frame: (p - c) R
            a = np.einsum("...ki,kij->...kj", O[..., self._link_start[li], :] - c, R)
            b = np.einsum("...ki,kij->...kj", O[..., self._link_end[li], :] - c, R)
            if kind == "sphere":
                d = sdf.segment_point_distance(a, b, np.zeros(3)) - params[:, 0]
            elif kind == "box":
                d = sdf.segment_min(lambda p, h=params: sdf.box_sdf(p, h), a, b)
            elif kind == "cylinder":
                d = sdf.segment_min(lambda p, h=params: sdf.cylinder_sdf(p, h[:, 0], h[:, 1]), a, b)
            else:
                d = sdf.segment_min(lambda p, h=params: sdf.capsule_sdf(p, h[:, 0], h[:, 1]), a, b)
            out[..., ks] = d - self._link_radius[li]
        return out

    def point_distances(self, points: Array, body_index: NDArray[np.int_]) -> tuple[Array, Array]:
        """Signed distances [m] of points (k, 3) to bodies ``body_index`` (k,) by their exact SDFs,
        and unit normals (k, 3) from each point towards its body (minus the SDF gradient)."""
        d = np.empty(len(points))
        n = np.empty((len(points), 3))
        step = 1e-7
        E = np.vstack([np.eye(3), -np.eye(3)]) * step
        for bi in np.unique(body_index):
            sel = np.flatnonzero(body_index == bi)
            body = self.bodies[bi]
            R, c = np.asarray(body.rotation), np.asarray(body.position)
            local = (points[sel] - c) @ R
            f = _shape_sdf(body.shape)
            d[sel] = f(local)
            vals = f(local[:, None, :] + E[None])  # (k, 6)
            grad = (vals[:, :3] - vals[:, 3:]) / (2 * step)
            grad /= np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
            n[sel] = -grad @ R.T
        return d, n

    def _build_sdf_groups(self) -> None:
        """Per shape type: pair indices, body rotations and centres, and shape parameters."""
        groups: dict[str, list[int]] = {}
        for k, (_, bi) in enumerate(self.pairs):
            groups.setdefault(type(self.bodies[bi].shape).__name__.lower(), []).append(k)
        self._sdf_groups = {}
        for kind, ks in groups.items():
            bodies = [self.bodies[self.pairs[k][1]] for k in ks]
            shapes: list[Any] = [b.shape for b in bodies]
            if kind == "sphere":
                params = np.array([[s.radius] for s in shapes])
            elif kind == "box":
                params = np.array([s.half_extent() for s in shapes])
            elif kind == "cylinder":
                params = np.array([[s.radius, s.height / 2] for s in shapes])
            else:
                params = np.array([[s.radius, s.length / 2] for s in shapes])
            R = np.array([b.rotation for b in bodies], dtype=float)
            c = np.array([b.position for b in bodies], dtype=float)
            self._sdf_groups[kind] = (np.array(ks), R, c, params)

    def pair_mask(self, exclude_target_links: tuple[str, ...] = ()) -> NDArray[np.bool_]:
        """(K,) True for the pairs kept when the named links' pairs with target objects are left out."""
        names = {l.name for l in self.robot.links}
        unknown = sorted(set(exclude_target_links) - names)
        if unknown:
            raise ConfigError(f"{self.source}: unknown link name(s) {unknown}; links: {', '.join(sorted(names))}")
        return np.array(
            [
                not (self.robot.links[li].name in exclude_target_links and self.bodies[bi].role == "target")
                for li, bi in self.pairs
            ],
            dtype=bool,
        )

    def link_clearance(self, distance: Array, mask: NDArray[np.bool_] | None = None) -> Array:
        """Per-link minimum of pair distances (..., K) over the (masked) pairs of each link, shape
        (..., L'), one column per link that keeps at least one pair, in ascending link order."""
        keep = np.ones(len(self.pairs), bool) if mask is None else mask
        cols = [
            distance[..., keep & (self._pair_link == li)].min(axis=-1)
            for li in self.paired_links
            if np.any(keep & (self._pair_link == li))
        ]
        return np.stack(cols, axis=-1) if cols else np.zeros(distance.shape[:-1] + (0,))


def _shape_sdf(shape: Shape) -> Any:
    """The SDF of a shape in its own frame, points (..., 3) -> (...)."""
    if isinstance(shape, Sphere):
        return lambda p: sdf.sphere_sdf(p, shape.radius)
    if isinstance(shape, Box):
        half = shape.half_extent()
        return lambda p: sdf.box_sdf(p, half)
    if isinstance(shape, Cylinder):
        return lambda p: sdf.cylinder_sdf(p, shape.radius, shape.height / 2)
    return lambda p: sdf.capsule_sdf(p, shape.radius, shape.length / 2)


_REQUEST = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)


def _fcl_object(body: Body) -> Any:
    return fcl.CollisionObject(
        body.shape.geometry(), fcl.Transform(np.asarray(body.rotation), np.asarray(body.position))
    )


def body_distance(a: Body, b: Body) -> tuple[float, Array, Array]:
    """Signed distance between two bodies [m] (negative = penetration depth) and the witness
    points on a and on b (base frame)."""
    res = fcl.DistanceResult()
    d = fcl.distance(_fcl_object(a), _fcl_object(b), _REQUEST, res)
    return float(d), np.asarray(res.nearest_points[0], float), np.asarray(res.nearest_points[1], float)


def _rotation_z_to(axis: Array) -> Array:
    """A rotation matrix whose z column is the unit vector along ``axis`` (identity for zero)."""
    n = float(np.linalg.norm(axis))
    if n < 1e-12:
        return np.eye(3)
    z = axis / n
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))
