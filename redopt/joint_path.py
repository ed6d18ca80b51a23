"""A hand path that is the forward kinematics of a joint path: the hand follows r_n(q(s)) where
q(s) runs through joint waypoints (e.g. a planner's collision-free path, a problem's
certificate), straight in joint space between them.

On each segment the joints move along the straight line with a quintic smooth step (zero
velocity and acceleration at every waypoint), and each segment's share of the path parameter s is
its time at the joints' speed limits (the largest |dq_j| / v_j of the segment), so that one time
scaling of the whole path moves every segment at the same fraction of the limits. Between
waypoints the configuration is q(s) exactly, so a path certified clear at every s is clear at
every time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ShapeError, ValueRangeError
from .robot import Robot, freeze
from .trajectory import HandPath

__all__ = ["JointPath", "JointOrientation", "segment_knots"]

Array = NDArray[np.float64]


def segment_knots(waypoints: Array, velocity_limit: Array) -> Array:
    """The path parameter s in [0, 1] at each waypoint (N,): cumulative segment times at the speed
    limits, normalised (ValueRangeError if no joint moves)."""
    times = np.max(np.abs(np.diff(waypoints, axis=0)) / velocity_limit, axis=1)
    if not np.all(times > 0):
        raise ValueRangeError("joints.q_deg: consecutive waypoints must differ")
    cumulative = np.r_[0.0, np.cumsum(times)]
    return cumulative / cumulative[-1]


@dataclass(frozen=True)
class JointPath(HandPath):
    """The hand point of ``robot`` along the joint waypoints ``waypoints`` (N >= 2, dof) [rad]."""

    robot: Robot = field(repr=False, compare=False)
    waypoints: tuple[tuple[float, ...], ...]
    _q: Array = field(init=False, repr=False, compare=False)
    _knots: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        Q = np.asarray(self.waypoints, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.robot.dof or len(Q) < 2:
            raise ShapeError(
                f"joints.q_deg: expected at least 2 waypoints of {self.robot.dof} joints, got shape {Q.shape}"
            )
        knots = segment_knots(Q, np.asarray(self.robot.velocity_limit, float))
        freeze(Q, knots)
        object.__setattr__(self, "_q", Q)
        object.__setattr__(self, "_knots", knots)

    @property
    def knots(self) -> Array:
        """The path parameter at each waypoint (N,), from 0 to 1."""
        return self._knots

    def _local(self, s: Array) -> tuple[NDArray[np.int_], Array, Array]:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        k = np.clip(np.searchsorted(self._knots, s, side="right") - 1, 0, len(self._knots) - 2)
        width = self._knots[k + 1] - self._knots[k]
        return k, (s - self._knots[k]) / width, width

    def configuration(self, s: Any) -> Array:
        """q(s) [rad], shape s.shape + (dof,)."""
        k, u, _ = self._local(s)
        blend = u**3 * (10 - 15 * u + 6 * u * u)
        return self._q[k] + blend[..., None] * (self._q[k + 1] - self._q[k])

    def configuration_derivative(self, s: Any) -> Array:
        """dq/ds [rad], shape s.shape + (dof,)."""
        k, u, width = self._local(s)
        rate = 30 * u**2 * (1 - u) ** 2 / width
        return rate[..., None] * (self._q[k + 1] - self._q[k])

    def position(self, s: Array) -> Array:
        return self.robot.hand_position(self.configuration(s))

    def derivative(self, s: Array) -> Array:
        q, dq = self.configuration(s), self.configuration_derivative(s)
        J = self.robot.hand_jacobian(q)
        return np.einsum("...ij,...j->...i", J, dq)


@dataclass(frozen=True)
class JointOrientation:
    """A pose task's target rotation along a :class:`JointPath`: the hand's own rotation at q(s),
    so that the certified configurations track the pose exactly (the ``rotation`` and ``rate``
    of :class:`redopt.orientation.OrientationPath`)."""

    path: JointPath

    def rotation(self, s: Any) -> Array:
        """R_n(q(s)) (..., 3, 3)."""
        return self.path.robot.hand_pose(self.path.configuration(s))[..., :3, :3]

    def rate(self, s: Any) -> Array:
        """The hand's world angular velocity per unit s (..., 3): the angular rows of the hand
        Jacobian times dq/ds."""
        q, dq = self.path.configuration(s), self.path.configuration_derivative(s)
        J = self.path.robot.hand_jacobian(q, rows="pose")[..., 3:, :]
        return np.einsum("...ij,...j->...i", J, dq)
