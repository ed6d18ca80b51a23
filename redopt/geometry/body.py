"""Body: a rigid object of the scene (a target object or an obstacle), checked at construction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..checks import as_vector
from ..errors import RedoptError, UnknownNameError, ValueRangeError
from .motion import Motion
from .shapes import Shape
from .shapes.shape import Array

__all__ = ["Body", "Role", "MAX_DISTANCE", "MAX_VISIBLE_FROM"]

Role = Literal["target", "obstacle"]
ROLES = ("target", "obstacle")
MAX_DISTANCE = 100.0
"""Farthest body centre (and path point) from the base [m]."""
MAX_VISIBLE_FROM = 3600.0
"""Latest ``visible_from`` time [s]."""
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Body:
    """A rigid object of the scene.

    Attributes:
        name: Unique name (within a world).
        shape: Its geometry.
        position: Centre in the base frame [m], within ``MAX_DISTANCE`` of the base.
        rotation: Rotation matrix (3x3) of the body frame in the base frame.
        role: "target" (the hand works on it) or "obstacle".
        motion: How it moves (:class:`~redopt.geometry.motion.Motion`), or None for a static body;
            ``position`` and ``rotation`` are then its pose at t = 0.
        visible_from: Time [s] from which a resolver may see it (0: from the start).

    Raises ValueRangeError on a bad dimension, position or rotation and UnknownNameError on an
    unknown role (the message starts with the field name).
    """

    name: str
    shape: Shape
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] = _IDENTITY
    role: Role = "obstacle"
    motion: Motion | None = None
    visible_from: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise ValueRangeError(f"shape: expected a Shape (Sphere, Box, ...), got {type(self.shape).__name__}")
        try:
            p = as_vector(self.position, 3, "position")
        except RedoptError as e:
            raise ValueRangeError(str(e)) from e
        if float(np.linalg.norm(p)) > MAX_DISTANCE:
            raise ValueRangeError(
                f"position: {p.tolist()} is more than {MAX_DISTANCE:g} m from the base; "
                "expected a body within reach of the scene"
            )
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise ValueRangeError(f"rotation: expected a 3x3 matrix of finite numbers, got {self.rotation!r}")
        if self.role not in ROLES:
            raise UnknownNameError(f"role: unknown value {self.role!r}; valid: {', '.join(ROLES)}")
        if self.motion is not None and not isinstance(self.motion, Motion):
            raise ValueRangeError(f"motion: expected a Motion or None, got {type(self.motion).__name__}")
        vf = self.visible_from
        if not isinstance(vf, int | float) or not (0.0 <= float(vf) <= MAX_VISIBLE_FROM):
            raise ValueRangeError(f"visible_from: expected a time in [0, {MAX_VISIBLE_FROM:g}] s, got {vf!r}")
        object.__setattr__(self, "visible_from", float(vf))
        object.__setattr__(self, "position", tuple(p.tolist()))
        object.__setattr__(self, "rotation", tuple(map(tuple, R.tolist())))

    @staticmethod
    def from_rpy(
        name: str,
        shape: Shape,
        position: Any,
        rpy_deg: Any = (0, 0, 0),
        role: Role = "obstacle",
        motion: Motion | None = None,
        visible_from: float = 0.0,
    ) -> Body:
        """Body with rotation from roll-pitch-yaw angles [deg] about fixed x, y, z."""
        rpy = as_vector(rpy_deg, 3, "rpy_deg")
        if not np.any(rpy):  # most bodies: no rotation, and no scipy.spatial (slow to import) to load
            R = np.eye(3)
        else:
            from scipy.spatial.transform import Rotation

            R = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
        return Body(name, shape, position, tuple(map(tuple, R.tolist())), role, motion, visible_from)

    @property
    def dynamic(self) -> bool:
        """Whether it moves or emerges (visible only from some t > 0)."""
        return self.motion is not None or self.visible_from > 0.0

    def pose_at(self, t: float) -> tuple[Array, Array]:
        """(centre (3,) [m], rotation (3, 3)) at time t [s]: its motion's, else its fixed pose."""
        p0, R0 = np.asarray(self.position, dtype=float), np.asarray(self.rotation, dtype=float)
        if self.motion is None:
            return p0, R0
        return self.motion.position(p0, t), self.motion.rotation(R0, t)

    def velocity_at(self, t: float) -> Array:
        """Its centre's velocity [m/s] (3,) at time t (zero for a static body)."""
        return np.zeros(3) if self.motion is None else self.motion.linear_velocity(t)

    def placed(self, position: Any, rotation: Any) -> Body:
        """A static copy at the given pose (no motion, visible from the start)."""
        R = tuple(map(tuple, np.asarray(rotation, dtype=float).tolist()))
        return Body(self.name, self.shape, tuple(np.asarray(position, dtype=float).tolist()), R, self.role)

    def at(self, t: float) -> Body:
        """A static copy at its pose at time t [s]."""
        if self.motion is None:
            return Body(self.name, self.shape, self.position, self.rotation, self.role)
        return self.placed(*self.pose_at(t))

    def aabb(self) -> tuple[Array, Array]:
        """Axis-aligned bounding box (lower, upper) corners [m]."""
        R = np.asarray(self.rotation)
        e = np.abs(R) @ self.shape.half_extent()
        p = np.asarray(self.position)
        return p - e, p + e
