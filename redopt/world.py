"""Target objects and obstacles backed by python-fcl, and link-object distances.

The robot's links are capsules (``Robot.links``). A :class:`World` holds bodies (each a target
object or an obstacle) and precomputes, once, the link-body pairs that can matter: every moving link
against every body, except the hand link against target objects (the hand must touch them). Fixed
links (the base column) are not paired; a body that overlaps one is rejected at construction.

Distances are signed (negative = penetration depth) and exact: the SDFs of ``redopt.sdf`` along each
link's axis segment, the numbers of ``distances_batch(method="analytic")`` and of the compiled kernel.
FCL's GJK/EPA is not used for link-body pairs: it never returns (native code, no signal stops it) on
some deep, symmetric penetrations, e.g. a sphere centred on the hand (a link's end point), a
zero-length capsule there, or a large cylinder around a link. Witness points are in the base frame;
the normal points from the link towards the body.

Bodies are checked at construction (ConfigError): sizes in (0, 10] m (``MAX_SIZE``), centres within
100 m of the base (``MAX_DISTANCE``), at most 64 bodies (``MAX_BODIES``). A World is immutable once
built (read-only arrays, attributes cannot be rebound).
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
from .robot import ReadOnly, Robot, freeze

__all__ = [
    "Sphere",
    "Box",
    "Cylinder",
    "Capsule",
    "Body",
    "Distances",
    "World",
    "Shape",
    "body_distance",
    "MAX_SIZE",
    "MAX_DISTANCE",
    "MAX_BODIES",
]

Array = NDArray[np.float64]
Role = Literal["target", "obstacle"]
MAX_SIZE = 10.0
"""Largest body dimension (radius, edge, height, length) [m]."""
MAX_DISTANCE = 100.0
"""Farthest body centre (and path point) from the base [m]."""
MAX_BODIES = 64
"""Most bodies of a world."""


def _check_size(value: float, name: str, *, allow_zero: bool = False) -> float:
    """``value`` [m] if finite and in (0, MAX_SIZE] ([0, MAX_SIZE] with ``allow_zero``), else ValueRangeError."""
    v = require_positive(value, name, allow_zero=allow_zero)
    if v > MAX_SIZE:
        raise ValueRangeError(f"{name}: expected at most {MAX_SIZE:g} m, got {v:g}")
    return v


@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` [m] centred on the body's position."""

    radius: float

    def check(self) -> None:
        """ValueRangeError unless the radius is in (0, 10] m."""
        _check_size(self.radius, "sphere.radius")

    def geometry(self) -> Any:
        return fcl.Sphere(require_positive(self.radius, "sphere.radius"))

    def half_extent(self) -> Array:
        return np.full(3, self.radius)


@dataclass(frozen=True)
class Box:
    """Box of edge lengths ``size`` (x, y, z) [m] centred on the body's position."""

    size: tuple[float, float, float]

    def check(self) -> None:
        """ValueRangeError unless every edge is in (0, 10] m."""
        for i, x in enumerate(as_vector(self.size, 3, "box.size")):
            _check_size(x, f"box.size[{i}]")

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

    def check(self) -> None:
        """ValueRangeError unless radius and height are in (0, 10] m."""
        _check_size(self.radius, "cylinder.radius")
        _check_size(self.height, "cylinder.height")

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

    def check(self) -> None:
        """ValueRangeError unless the radius is in (0, 10] m and the length in [0, 10] m."""
        _check_size(self.radius, "capsule.radius")
        _check_size(self.length, "capsule.length", allow_zero=True)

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
class World(ReadOnly):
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
        if not isinstance(self.bodies, tuple):
            object.__setattr__(self, "bodies", tuple(self.bodies))
        if len(self.bodies) > MAX_BODIES:
            raise ConfigError(f"{self.source}: bodies: expected at most {MAX_BODIES} bodies, got {len(self.bodies)}")
        names = [b.name for b in self.bodies]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"{self.source}: bodies: duplicate names {dup}; every body needs its own name")
        for b in self.bodies:
            try:
                b.shape.check()
                p = as_vector(b.position, 3, "position")
                R = np.asarray(b.rotation, dtype=float)
                if R.shape != (3, 3) or not np.all(np.isfinite(R)):
                    raise ValueRangeError(f"rotation: expected a finite 3x3 matrix, got {b.rotation!r}")
            except ValueRangeError as e:
                raise ConfigError(f"{self.source}: body {b.name!r}: {e}") from e
            if float(np.linalg.norm(p)) > MAX_DISTANCE:
                raise ConfigError(
                    f"{self.source}: body {b.name!r}: position {p.tolist()} is more than {MAX_DISTANCE:g} m "
                    "from the base; expected a body within reach of the scene"
                )
        links = self.robot.links
        self._link_start = np.array([l.start for l in links], dtype=int)
        self._link_end = np.array([l.end for l in links], dtype=int)
        self._link_radius = np.array([l.radius for l in links])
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
        self._sdf_groups = self._build_sdf_groups(self.pairs, self._pair_link)
        self._check_base_clear()
        freeze(*vars(self).values())
        for group in self._sdf_groups.values():
            freeze(group)
        self._frozen = True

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
        fixed = [(li, bi) for li, link in enumerate(self.robot.links) if link.fixed for bi in range(len(self.bodies))]
        if not fixed:
            return
        link_index = np.array([li for li, _ in fixed], dtype=int)
        groups = self._build_sdf_groups(tuple(fixed), link_index)
        ends = self._ends(self.robot.fk(np.zeros(self.robot.dof)))
        d = self._narrow(ends, groups, link_index, np.arange(len(fixed)))[0]
        for k in np.flatnonzero(d <= 0):
            li, bi = fixed[k]
            raise ConfigError(
                f"{self.source}: body {self.bodies[bi].name!r} overlaps the robot's fixed link "
                f"{self.robot.links[li].name!r} (signed distance {d[k]:.3f} m); move it clear of the base"
            )

    def _ends(self, T: Array) -> Array:
        """Segment ends (..., L, 2, 3) of the link capsules from the frames T (..., dof+1, 4, 4)."""
        O = T[..., :3, 3]
        return np.stack((O[..., self._link_start, :], O[..., self._link_end, :]), axis=-2)

    def _narrow(
        self, ends: Array, groups: dict[str, Any], pair_link: NDArray[np.int_], todo: NDArray[np.int_]
    ) -> tuple[Array, Array, Array, Array]:
        """Exact distances of pairs ``todo`` at one configuration, segment ends (L, 2, 3): signed
        distance (k,), closest axis point (k, 3), unit normal link -> body (k, 3) and the body's
        signed distance at that axis point (k,), by the SDFs of redopt.sdf."""
        k = len(todo)
        d_body, s, normal = np.empty(k), np.empty(k), np.empty((k, 3))
        where = np.full(len(pair_link), -1)
        where[todo] = np.arange(k)
        # every kind's pairs in one golden-section search (one loop, not one per kind): the
        # evaluator applies each kind's SDF to its slice of the stacked segments
        parts: list[tuple[str, Array, Array, Array, NDArray[np.int_], NDArray[np.int_]]] = []
        for kind, (ks, R, c, params) in groups.items():
            pos = where[ks]
            sel = pos >= 0
            if np.any(sel):
                parts.append((kind, R[sel], c[sel], params[sel], pos[sel], pair_link[ks[sel]]))
        if not parts:
            return np.empty(0), np.empty((0, 3)), np.empty((0, 3)), np.empty(0)
        Rk = np.concatenate([part[1] for part in parts])
        ck = np.concatenate([part[2] for part in parts])
        out = np.concatenate([part[4] for part in parts])
        li = np.concatenate([part[5] for part in parts])
        a = np.einsum("ki,kij->kj", ends[li, 0] - ck, Rk)  # segment ends in the body frames
        b = np.einsum("ki,kij->kj", ends[li, 1] - ck, Rk)
        bounds = np.cumsum([0] + [len(part[4]) for part in parts])
        slices = [slice(int(bounds[i]), int(bounds[i + 1])) for i in range(len(parts))]
        kinds = [(part[0], part[3], sl) for part, sl in zip(parts, slices, strict=True)]

        def evaluate(x: Array, grad: bool = False) -> Array:
            res = np.empty(x.shape if grad else x.shape[:-1])
            for kind, pk, sl in kinds:
                xs = x[..., sl, :]
                if kind == "sphere":
                    v = sdf.sphere_grad(xs) if grad else sdf.sphere_sdf(xs, pk[:, 0])
                elif kind == "box":
                    v = sdf.box_grad(xs, pk) if grad else sdf.box_sdf(xs, pk)
                elif kind == "cylinder":
                    v = (sdf.cylinder_grad if grad else sdf.cylinder_sdf)(xs, pk[:, 0], pk[:, 1])
                else:
                    v = (sdf.capsule_grad if grad else sdf.capsule_sdf)(xs, pk[:, 0], pk[:, 1])
                if grad:
                    res[..., sl, :] = v
                else:
                    res[..., sl] = v
            return res

        if len(kinds) == 1 and kinds[0][0] == "sphere":  # closed form
            sk = sdf.segment_closest(a, b, np.zeros(3))
            dk = evaluate(a + sk[:, None] * (b - a))
        else:
            dk, sk = sdf.segment_argmin(evaluate, a, b)
            for kind, _, sl in kinds:  # spheres: the exact closest point instead of the search's
                if kind == "sphere":
                    sk[sl] = sdf.segment_closest(a[sl], b[sl], np.zeros(3))
            dk = evaluate(a + sk[:, None] * (b - a))
        n = -np.einsum("kij,kj->ki", Rk, evaluate(a + sk[:, None] * (b - a), grad=True))  # towards the body
        none = np.linalg.norm(n, axis=1) < 0.5  # the axis point is a centre: any direction across the link
        if np.any(none):
            n[none] = _across(ends[li[none], 1] - ends[li[none], 0])
        d_body[out], s[out], normal[out] = dk, sk, n
        li = pair_link[todo]
        A, B = ends[li, 0], ends[li, 1]
        axis = A + s[:, None] * (B - A)
        return d_body - self._link_radius[li], axis, normal, d_body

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
        ends = self._ends(self.robot.fk(q) if frames is None else frames)
        K = len(self.pairs)
        gap = self._aabb_gaps(ends)
        exact = gap <= cutoff
        dist = gap.copy()
        on_link = np.full((K, 3), np.nan)
        on_body = np.full((K, 3), np.nan)
        normal = np.full((K, 3), np.nan)
        on_axis = np.full((K, 3), np.nan)
        todo = np.flatnonzero(exact)
        if todo.size:
            d, axis, n, d_body = self._narrow(ends, self._sdf_groups, self._pair_link, todo)
            dist[todo], normal[todo], on_axis[todo] = d, n, axis
            on_link[todo] = axis + self._link_radius[self._pair_link[todo], None] * n
            on_body[todo] = axis + d_body[:, None] * n
        return Distances(dist, on_link, on_body, normal, exact, on_axis)

    def _aabb_gaps(self, ends: Array) -> Array:
        """Gap between each pair's capsule AABB and body AABB [m] (0 when they overlap), from
        segment ends (..., L, 2, 3); shape (..., K)."""
        r = self._link_radius[:, None]
        lo = ends.min(axis=-2) - r
        hi = ends.max(axis=-2) + r
        li, bi = self._pair_link, self._pair_body
        sep = np.maximum(0.0, np.maximum(lo[..., li, :] - self._body_hi[bi], self._body_lo[bi] - hi[..., li, :]))
        return np.linalg.norm(sep, axis=-1)

    def distances_batch(
        self, Q: Any, cutoff: float = np.inf, method: Literal["broad", "fcl", "analytic"] = "broad"
    ) -> Array:
        """Signed distances (..., K) of a batch of configurations (..., dof), e.g. a GA population.

        ``method="broad"`` (default; ``"fcl"`` is its old name, kept for callers): the exact SDF
        distances, except that pairs whose capsule and body AABBs are more than ``cutoff`` apart
        carry that gap (a lower bound), as in :meth:`distances`. ``method="analytic"``: the exact
        SDF distances of every pair (``cutoff`` is not used). Both are fully vectorised."""
        if method not in ("broad", "fcl", "analytic"):
            raise ValueRangeError(f"method: expected 'broad', 'fcl' or 'analytic', got {method!r}")
        out = self._analytic(Q)
        if method == "analytic" or not np.isfinite(cutoff):
            return out
        gaps = self._aabb_gaps(self._ends(self.robot.fk(self.robot.check_q(Q))))
        return np.where(gaps <= cutoff, out, gaps)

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

    def _build_sdf_groups(
        self, pairs: tuple[tuple[int, int], ...], pair_link: NDArray[np.int_]
    ) -> dict[str, tuple[NDArray[np.int_], Array, Array, Array]]:
        """Per shape type: pair indices, body rotations and centres, and shape parameters."""
        groups: dict[str, list[int]] = {}
        for k, (_, bi) in enumerate(pairs):
            groups.setdefault(type(self.bodies[bi].shape).__name__.lower(), []).append(k)
        out = {}
        for kind, ks in groups.items():
            bodies = [self.bodies[pairs[k][1]] for k in ks]
            shapes: list[Any] = [b.shape for b in bodies]
            if kind == "sphere":
                params = np.array([[s.radius] for s in shapes], dtype=float)
            elif kind == "box":
                params = np.array([s.half_extent() for s in shapes], dtype=float)
            elif kind == "cylinder":
                params = np.array([[s.radius, s.height / 2] for s in shapes], dtype=float)
            else:
                params = np.array([[s.radius, s.length / 2] for s in shapes], dtype=float)
            R = np.array([b.rotation for b in bodies], dtype=float)
            c = np.array([b.position for b in bodies], dtype=float)
            out[kind] = (np.array(ks, dtype=int), R, c, params)
        return out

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


def _across(axis: Array) -> Array:
    """Unit vectors (k, 3) perpendicular to the link axes (k, 3) (any unit vector for a zero axis)."""
    helper = np.where(
        (np.abs(axis[:, :1]) < 0.9 * np.linalg.norm(axis, axis=1, keepdims=True)), [[1.0, 0, 0]], [[0, 1.0, 0]]
    )
    v = np.cross(helper, axis)
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-15, v / np.maximum(n, 1e-300), [[1.0, 0, 0]])
