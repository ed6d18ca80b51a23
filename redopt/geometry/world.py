"""World: the bodies around a robot and the link-body pairs whose distances matter.

The robot's links are capsules (``Robot.links``). A World pairs every moving link with every body,
except the hand link with target objects (the hand must touch them). Fixed links (the base column)
are not paired; a body that overlaps one is rejected at construction. Its distances are the exact
SDF distances of :class:`~redopt.geometry.sdf_distances.SDFDistances`; the other backends
(:class:`~redopt.geometry.fcl_distances.FCLDistances`, the compiled
:class:`~redopt.geometry.kernel.GeometryKernel`) return the same :class:`Distances` record.

A World holds at most ``MAX_BODIES`` bodies with distinct names, and is immutable once built
(read-only arrays, attributes cannot be rebound).

A world is ``dynamic`` when a body moves or emerges (``Body.motion``, ``Body.visible_from``). Its
bodies' poses at t are ``poses_at(t)`` ((N, 3, 4): rotation | centre per body); ``at(t)`` is the
static world of the bodies placed there (the same bodies, pairs and order), whose distances are
those of the scene at t; ``placed(poses)`` places them at any poses. A placed world keeps the
``dynamic`` flag of the world it came from, so that code built on it (the compiled kernel) takes
the poses as parameters; it is not checked against the fixed base links (a moving body may pass
the base column, which has no pairs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, ConfigNameError, ConfigRangeError, UnknownNameError, ValueRangeError
from ..robot import ReadOnly, Robot, freeze
from .body import Body
from .distances import Distances
from .pairs import Pairs
from .sdf_distances import SDFDistances, shape_groups

__all__ = ["World", "MAX_BODIES", "BATCH_METHODS"]

Array = NDArray[np.float64]
MAX_BODIES = 64
"""Most bodies of a world."""
BATCH_METHODS = ("broad", "analytic")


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
    dynamic: bool | None = None
    """Whether a body moves or emerges (None: computed from the bodies; a placed world keeps its origin's)."""
    placed_copy: bool = field(default=False, repr=False)
    """A world of ``at``/``placed`` (not checked against the fixed links)."""
    pairs: Pairs = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.bodies, tuple):
            object.__setattr__(self, "bodies", tuple(self.bodies))
        if len(self.bodies) > MAX_BODIES:
            raise ConfigRangeError(
                f"{self.source}: bodies: expected at most {MAX_BODIES} bodies, got {len(self.bodies)}"
            )
        for b in self.bodies:
            if not isinstance(b, Body):
                raise ConfigError(f"{self.source}: bodies: expected Body objects, got {type(b).__name__}")
        names = [b.name for b in self.bodies]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"{self.source}: bodies: duplicate names {dup}; every body needs its own name")
        links = self.robot.links
        kept = [
            (li, bi)
            for li, link in enumerate(links)
            if not link.fixed
            for bi, body in enumerate(self.bodies)
            if not (link.is_hand and body.role == "target")
        ]
        self.pairs = Pairs(
            link=np.array([li for li, _ in kept], dtype=int),
            body=np.array([bi for _, bi in kept], dtype=int),
            radius=np.array([links[li].radius for li, _ in kept], dtype=float),
            names=tuple(f"{links[li].name}/{self.bodies[bi].name}" for li, bi in kept),
        )
        if self.dynamic is None:
            self.dynamic = any(b.dynamic for b in self.bodies)
        self.dynamic = bool(self.dynamic)
        self._sdf = SDFDistances(self)
        if not self.placed_copy:
            self._check_base_clear()
        freeze(*vars(self).values(), self.pairs)
        self._frozen = True

    def poses_at(self, t: float) -> Array:
        """The bodies' poses at time t [s], (N, 3, 4): each body's rotation, then its centre [m]."""
        out = np.empty((len(self.bodies), 3, 4))
        for i, b in enumerate(self.bodies):
            c, R = b.pose_at(t)
            out[i, :, :3], out[i, :, 3] = R, c
        return out

    def poses(self) -> Array:
        """The bodies' poses as given (at t = 0), (N, 3, 4)."""
        out = np.empty((len(self.bodies), 3, 4))
        for i, b in enumerate(self.bodies):
            out[i, :, :3], out[i, :, 3] = b.rotation, b.position
        return out

    def placed(self, poses: Any, dynamic: bool | None = None) -> World:
        """This world with its bodies at ``poses`` (N, 3, 4) (static copies; same pairs and order),
        flagged ``dynamic`` (default: as this world)."""
        P = np.asarray(poses, dtype=float)
        if P.shape != (len(self.bodies), 3, 4):
            raise ValueRangeError(f"poses: expected shape ({len(self.bodies)}, 3, 4), got {P.shape}")
        bodies = tuple(b.placed(P[i, :, 3], P[i, :, :3]) for i, b in enumerate(self.bodies))
        flag = self.dynamic if dynamic is None else dynamic
        return World(self.robot, bodies, self.source, dynamic=flag, placed_copy=True)

    def at(self, t: float) -> World:
        """The scene at time t [s]: a static world of the bodies at their poses then (see the module
        docstring); this world itself when it is not dynamic."""
        if not self.dynamic:
            return self
        return World(self.robot, tuple(b.at(t) for b in self.bodies), self.source, dynamic=True, placed_copy=True)

    def _check_base_clear(self) -> None:
        fixed = [(li, bi) for li, link in enumerate(self.robot.links) if link.fixed for bi in range(len(self.bodies))]
        if not fixed:
            return
        link_index = np.array([li for li, _ in fixed], dtype=int)
        ends = self._sdf.ends(self.robot.fk(np.zeros(self.robot.dof)))
        d = self._sdf.narrow(ends, shape_groups(self, fixed), link_index, np.arange(len(fixed)))[0]
        for k in np.flatnonzero(d <= 0):
            li, bi = fixed[k]
            raise ConfigError(
                f"{self.source}: body {self.bodies[bi].name!r} overlaps the robot's fixed link "
                f"{self.robot.links[li].name!r} (signed distance {d[k]:.3f} m); move it clear of the base"
            )

    def distances(self, q: Any, cutoff: float = np.inf, frames: Array | None = None) -> Distances:
        """Signed distances of all pairs at configuration q (dof,), by the exact SDFs.

        ``cutoff`` [m]: the broad phase (capsule AABB against body AABB) skips the narrow phase of
        pairs whose AABB gap exceeds it; those are marked ``exact=False``. ``frames``: the FK of q
        (``robot.fk(q)``) when the caller has it already.
        """
        q = self.robot.check_q(q)
        if q.ndim != 1:
            raise ValueRangeError(
                f"q: World.distances takes one configuration (dof,), got shape {q.shape}; use distances_batch"
            )
        return self._sdf.distances(q, cutoff, frames)

    def distances_batch(self, Q: Any, cutoff: float = np.inf, method: Literal["broad", "analytic"] = "broad") -> Array:
        """Signed distances (..., K) of a batch of configurations (..., dof), e.g. a GA population.

        ``method="broad"`` (default): the exact SDF distances, except that pairs whose capsule and
        body AABBs are more than ``cutoff`` apart carry that gap (a lower bound), as in
        :meth:`distances`. ``method="analytic"``: the exact SDF distances of every pair (``cutoff``
        is not used). Both are fully vectorised."""
        if method not in BATCH_METHODS:
            raise UnknownNameError(f"method: unknown value {method!r}; valid: {', '.join(BATCH_METHODS)}")
        Q = self.robot.check_q(Q)
        out = self._sdf.batch(Q)
        if method == "analytic" or not np.isfinite(cutoff):
            return out
        gaps = self._sdf.aabb_gaps(self._sdf.ends(self.robot.fk(Q)))
        return np.where(gaps <= cutoff, out, gaps)

    def point_distances(self, points: Array, body_index: NDArray[np.int_]) -> tuple[Array, Array]:
        """Signed distances [m] of points (k, 3) to bodies ``body_index`` (k,) by their exact SDFs,
        and unit normals (k, 3) from each point towards its body."""
        return self._sdf.point_distances(points, body_index)

    def pair_mask(self, exclude_target_links: tuple[str, ...] = ()) -> NDArray[np.bool_]:
        """(K,) True for the pairs kept when the named links' pairs with target objects are left out."""
        names = {l.name for l in self.robot.links}
        unknown = sorted(set(exclude_target_links) - names)
        if unknown:
            raise ConfigNameError(f"{self.source}: unknown link name(s) {unknown}; links: {', '.join(sorted(names))}")
        return np.array(
            [
                not (self.robot.links[li].name in exclude_target_links and self.bodies[bi].role == "target")
                for li, bi in self.pairs
            ],
            dtype=bool,
        )
