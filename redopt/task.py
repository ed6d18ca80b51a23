"""The hand task: the commanded task-space velocity of the resolved-rate law (docs/method.md
section 2), for a position task and a pose task alike.

For a position task the task velocity is ``dr_d + Kp (r_d - r)``; a pose task appends
``omega_d + Kp e_R`` with e_R the rotation vector of R_d R^T (the world-frame rotation that turns
the hand onto its target). The task rows of the robot (``Robot.task_rows``) pick the entries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .orientation import orientation_error

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["task_velocity", "task_error"]

Array = NDArray[np.float64]


def task_error(
    robot: Robot, hand: Array, target: Array, R_hand: Array | None = None, R_target: Array | None = None
) -> Array:
    """The task error (m,): target - hand position [m] and, for a pose task, the orientation error [rad]."""
    if max(robot.task_rows) < 3:
        return (target - hand)[list(robot.task_rows)]
    if R_hand is None or R_target is None:
        raise ValueError("task_error: a pose task needs the hand rotation and its target")
    return np.concatenate((target - hand, orientation_error(R_target, R_hand)))[list(robot.task_rows)]


def task_velocity(
    robot: Robot,
    kp: float,
    hand: Array,
    target: Array,
    velocity: Array,
    R_hand: Array | None = None,
    R_target: Array | None = None,
    angular_velocity: Array | None = None,
) -> Array:
    """The commanded task velocity (m,): ``dr_d + Kp (r_d - r)`` [m/s] and, for a pose task,
    ``omega_d + Kp e_R`` [rad/s], in the robot's task rows."""
    if max(robot.task_rows) < 3:
        return (velocity + kp * (target - hand))[list(robot.task_rows)]
    if R_hand is None or R_target is None or angular_velocity is None:
        raise ValueError(
            "task_velocity: a pose task needs the hand rotation, its target and the target's angular velocity"
        )
    linear = velocity + kp * (target - hand)
    angular = angular_velocity + kp * orientation_error(R_target, R_hand)
    return np.concatenate((linear, angular))[list(robot.task_rows)]
