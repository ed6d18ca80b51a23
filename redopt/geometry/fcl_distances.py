"""The python-fcl distance backend: GJK/EPA between each link capsule and its body, the
independent reference for the exact SDFs.

It returns the :class:`Distances` record of the other backends. FCL is never used inside the
control loop: its GJK/EPA never returns (native code; no signal stops it) on some deep, symmetric
penetrations, e.g. a sphere centred on a link's end point or a large cylinder around a link, so
call it on separated configurations only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import fcl
import numpy as np
from numpy.typing import NDArray

from ..errors import ValueRangeError
from .body import Body
from .distances import Distances

if TYPE_CHECKING:
    from .world import World

__all__ = ["FCLDistances", "body_distance"]

Array = NDArray[np.float64]
_REQUEST = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)


class FCLDistances:
    """python-fcl distances of a world's pairs (see the module docstring).

    Args:
        world: The robot and bodies.
    """

    name = "fcl"

    def __init__(self, world: World) -> None:
        self.world = world
        self.pairs = world.pairs
        self._bodies = [_fcl_object(b) for b in world.bodies]
        self._moved = False

    def distances(self, q: Any, pairs: NDArray[np.int_] | None = None, poses: Any = None) -> Distances:
        """Signed distances at q (dof,) of every pair, or of the pairs ``pairs`` only (the others
        NaN and ``exact`` False). ``axis_s`` and ``normal`` come from FCL's witness points.
        ``poses`` (N, 3, 4): the bodies' poses of this call (``World.poses_at(t)``; rotation, then
        centre), else their own."""
        if poses is not None:
            P = np.asarray(poses, dtype=float)
            if P.shape != (len(self._bodies), 3, 4):
                raise ValueRangeError(f"poses: expected shape ({len(self._bodies)}, 3, 4), got {P.shape}")
            for obj, pose in zip(self._bodies, P, strict=True):
                obj.setTransform(fcl.Transform(pose[:, :3], pose[:, 3]))
            self._moved = True
        elif self._moved:  # back to the bodies' own poses
            self._bodies = [_fcl_object(b) for b in self.world.bodies]
            self._moved = False
        robot = self.world.robot
        q = robot.check_q(q)
        ends = robot.link_ends(robot.fk(q))
        K = len(self.pairs)
        dist, axis_s, normal = np.full(K, np.nan), np.full(K, np.nan), np.full((K, 3), np.nan)
        exact = np.zeros(K, dtype=bool)
        for k in range(K) if pairs is None else (int(x) for x in pairs):
            li, bi = self.pairs[k]
            a, b = ends[li]
            res = fcl.DistanceResult()
            dist[k] = fcl.distance(_capsule(a, b, robot.links[li].radius), self._bodies[bi], _REQUEST, res)
            on_link, on_body = np.asarray(res.nearest_points[0], float), np.asarray(res.nearest_points[1], float)
            ab = b - a
            axis_s[k] = np.clip(np.dot(on_link - a, ab) / max(float(np.dot(ab, ab)), 1e-300), 0.0, 1.0)
            gap = on_body - (a + axis_s[k] * ab)
            normal[k] = gap / max(float(np.linalg.norm(gap)), 1e-300)
            exact[k] = True
        return Distances(self.pairs, ends, dist, axis_s, normal, exact)


def _capsule(a: Array, b: Array, radius: float) -> Any:
    """The FCL capsule of the segment [a, b] and ``radius`` (a capsule's axis is its z axis)."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return fcl.CollisionObject(fcl.Capsule(max(radius, 1e-9), length), fcl.Transform(R, (a + b) / 2))


def _fcl_object(body: Body) -> Any:
    return fcl.CollisionObject(
        body.shape.fcl_geometry(), fcl.Transform(np.asarray(body.rotation), np.asarray(body.position))
    )


def body_distance(a: Body, b: Body) -> tuple[float, Array, Array]:
    """Signed distance between two bodies [m] by FCL (negative = penetration depth) and the witness
    points on a and on b (base frame)."""
    res = fcl.DistanceResult()
    d = fcl.distance(_fcl_object(a), _fcl_object(b), _REQUEST, res)
    return float(d), np.asarray(res.nearest_points[0], float), np.asarray(res.nearest_points[1], float)
