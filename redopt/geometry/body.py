"""Body: a rigid object of the scene (a target object or an obstacle), checked at construction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from ..checks import as_vector
from ..errors import RedoptError, UnknownNameError, ValueRangeError
from .shapes import Shape
from .shapes.shape import Array

__all__ = ["Body", "Role", "MAX_DISTANCE"]

Role = Literal["target", "obstacle"]
ROLES = ("target", "obstacle")
MAX_DISTANCE = 100.0
"""Farthest body centre (and path point) from the base [m]."""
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

    Raises ValueRangeError on a bad dimension, position or rotation and UnknownNameError on an
    unknown role (the message starts with the field name).
    """

    name: str
    shape: Shape
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] = _IDENTITY
    role: Role = "obstacle"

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
        object.__setattr__(self, "position", tuple(p.tolist()))
        object.__setattr__(self, "rotation", tuple(map(tuple, R.tolist())))

    @staticmethod
    def from_rpy(name: str, shape: Shape, position: Any, rpy_deg: Any = (0, 0, 0), role: Role = "obstacle") -> Body:
        """Body with rotation from roll-pitch-yaw angles [deg] about fixed x, y, z."""
        R = Rotation.from_euler("xyz", as_vector(rpy_deg, 3, "rpy_deg"), degrees=True).as_matrix()
        return Body(name, shape, position, tuple(map(tuple, R.tolist())), role)

    def aabb(self) -> tuple[Array, Array]:
        """Axis-aligned bounding box (lower, upper) corners [m]."""
        R = np.asarray(self.rotation)
        e = np.abs(R) @ self.shape.half_extent()
        p = np.asarray(self.position)
        return p - e, p + e
