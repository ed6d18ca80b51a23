"""Motion: how a body of a dynamic scene moves (docs/scenarios.md, "Moving and emerging bodies").

A body moves with a constant velocity v [m/s] (``p(t) = p0 + v t``) or along a path of its own
(any hand path type with a duration and a time scaling, started at ``start`` [s]: ``p(t)`` is the
path's point at ``t - start``, held at the path's ends before and after), and optionally turns at a
constant rate omega [rad/s] about world axes through its centre (``R(t) = exp([omega] t) R0``).
Poses are closed forms of t: no integration, the same numbers on every call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..checks import as_vector
from ..errors import ValueRangeError

__all__ = ["Motion", "MAX_SPEED", "MAX_TURN_RATE"]

Array = NDArray[np.float64]
MAX_SPEED = 10.0
"""Largest body speed of a constant-velocity motion [m/s]."""
MAX_TURN_RATE = 4 * np.pi
"""Largest body rotation rate [rad/s] (720 deg/s)."""


@dataclass(frozen=True)
class Motion:
    """A body's motion (see the module docstring).

    Attributes:
        velocity: Constant velocity [m/s] (3,), or None when the body follows ``path``.
        path: A :class:`~redopt.trajectory.Trajectory` (position(t), velocity(t), duration) the body's
            centre follows, or None.
        start: Time [s] at which the path starts (>= 0).
        angular_velocity: Constant rotation rate about world axes [rad/s] (3,).
    """

    velocity: tuple[float, float, float] | None = None
    path: Any = None
    start: float = 0.0
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if (self.velocity is None) == (self.path is None):
            raise ValueRangeError("motion: give exactly one of velocity or path")
        if self.velocity is not None:
            v = as_vector(self.velocity, 3, "velocity")
            if float(np.linalg.norm(v)) > MAX_SPEED:
                raise ValueRangeError(f"velocity: {v.tolist()} is faster than {MAX_SPEED:g} m/s")
            object.__setattr__(self, "velocity", tuple(v.tolist()))
        w = as_vector(self.angular_velocity, 3, "angular_velocity")
        if float(np.linalg.norm(w)) > MAX_TURN_RATE:
            raise ValueRangeError(f"angular_velocity: {w.tolist()} rad/s is faster than {MAX_TURN_RATE:.4g} rad/s")
        object.__setattr__(self, "angular_velocity", tuple(w.tolist()))
        if not (np.isfinite(self.start) and self.start >= 0):
            raise ValueRangeError(f"start: expected a time >= 0 [s], got {self.start!r}")

    @property
    def turns(self) -> bool:
        """Whether the body rotates."""
        return any(x != 0.0 for x in self.angular_velocity)

    def position(self, p0: Array, t: float) -> Array:
        """The centre [m] (3,) at time t [s] of a body whose centre is ``p0`` at t = 0 (a path's
        own points replace p0)."""
        if self.velocity is not None:
            return np.asarray(p0, dtype=float) + np.asarray(self.velocity) * float(t)
        return np.asarray(self.path.position(float(t) - self.start), dtype=float)  # held outside the path's times

    def linear_velocity(self, t: float) -> Array:
        """The centre's velocity [m/s] (3,) at time t."""
        if self.velocity is not None:
            return np.asarray(self.velocity, dtype=float)
        return np.asarray(self.path.velocity(float(t) - self.start), dtype=float)

    def rotation(self, R0: Array, t: float) -> Array:
        """The rotation (3, 3) at time t of a body whose rotation is ``R0`` at t = 0."""
        R0 = np.asarray(R0, dtype=float)
        if not self.turns:
            return R0.copy()
        from scipy.spatial.transform import Rotation  # on first use: scipy.spatial is slow to import

        return Rotation.from_rotvec(np.asarray(self.angular_velocity) * float(t)).as_matrix() @ R0
