"""Damped-least-squares inverse kinematics of the hand task, batched: the hand position
(:func:`solve_position`) or, for a robot whose task has angular rows, the hand pose
(:func:`solve_task`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .orientation import orientation_error

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["IKResult", "solve_position", "solve_task"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """Result of :func:`solve_position` and :func:`solve_task`: q (..., dof) [rad], the hand
    position error (...) [m] (its task rows), converged (...), and the orientation error (...)
    [rad] (the norm of the task's angular rows of the rotation vector of R_d R^T; 0 for a
    position task)."""

    q: Array
    error: Array
    converged: NDArray[np.bool_]
    angle_error: Array = field(default_factory=lambda: np.zeros(()))


def solve_position(
    robot: Robot,
    target: Any,
    q_init: Any,
    iterations: int = 50,
    tol: float = 1e-6,
    damping: float = 0.01,
    max_step: float = 0.3,
) -> IKResult:
    """Move the hand of every configuration of ``q_init`` (..., dof) onto ``target`` (..., 3) [m].

    Each iteration takes ``dq = J^T (J J^T + damping^2 I)^-1 e`` (e the task-row hand error),
    scaled so that no joint moves more than ``max_step`` [rad], then clipped to the joint limits.
    Stops when every error is below ``tol`` [m] or after ``iterations``. Vectorised over the batch.
    Only the linear task rows count (a pose task's orientation is ignored: see :func:`solve_task`).
    """
    q = np.array(robot.check_q(q_init, "q_init"), dtype=float, copy=True)
    target = np.broadcast_to(np.asarray(target, dtype=float), q.shape[:-1] + (3,))
    rows = [r for r in robot.task_rows if r < 3]
    eye = np.eye(len(rows))
    for done in range(iterations + 1):
        T = robot.fk(q)
        e = (target - T[..., -1, :3, 3])[..., rows]
        err = np.linalg.norm(e, axis=-1)
        if done == iterations or np.all(err < tol):
            break
        J = robot.jacobians_from_frames(T, rows)
        G = J @ np.swapaxes(J, -1, -2) + damping**2 * eye
        dq = (np.swapaxes(J, -1, -2) @ np.linalg.solve(G, e[..., None]))[..., 0]
        scale = np.maximum(1.0, np.max(np.abs(dq), axis=-1, keepdims=True) / max_step)
        active = (err >= tol)[..., None]
        q = np.where(active, np.clip(q + dq / scale, robot.lower, robot.upper), q)
    return IKResult(q, err, err < tol, np.zeros_like(err))


def solve_task(
    robot: Robot,
    target: Any,
    q_init: Any,
    rotation: Any = None,
    iterations: int = 50,
    tol: float = 1e-6,
    angle_tol: float | None = None,
    damping: float = 0.01,
    max_step: float = 0.3,
) -> IKResult:
    """Move the hand of every configuration of ``q_init`` (..., dof) onto the task target: the
    position ``target`` (..., 3) [m] and, when the robot's task has angular rows, the rotation
    ``rotation`` (..., 3, 3) (world-aligned; required then).

    The error is the task error of :func:`redopt.task.task_error`: the position error and the
    orientation error (the rotation vector of R_d R^T [rad], world frame), in the task rows. Each
    iteration takes ``dq = J^T (J J^T + damping^2 I)^-1 e`` with J the task rows of the hand
    Jacobian, scaled so that no joint moves more than ``max_step`` [rad], then clipped to the joint
    limits. A configuration has converged when its position error is below ``tol`` [m] and its
    orientation error below ``angle_tol`` [rad] (default: ``tol``). Stops when every one has, or
    after ``iterations``. A position task gives exactly :func:`solve_position` (``rotation`` unused).
    """
    if not robot.orientation_rows:
        return solve_position(robot, target, q_init, iterations, tol, damping, max_step)
    if rotation is None:
        raise ValueError("solve_task: a pose task needs the target rotation")
    atol = tol if angle_tol is None else angle_tol
    q = np.array(robot.check_q(q_init, "q_init"), dtype=float, copy=True)
    batch = q.shape[:-1]
    target = np.broadcast_to(np.asarray(target, dtype=float), batch + (3,))
    R_target = np.broadcast_to(np.asarray(rotation, dtype=float), batch + (3, 3))
    rows = list(robot.task_rows)
    linear = [i for i, r in enumerate(rows) if r < 3]
    angular = [i for i, r in enumerate(rows) if r >= 3]
    eye = np.eye(len(rows))
    for done in range(iterations + 1):
        T = robot.fk(q)
        e6 = np.concatenate((target - T[..., -1, :3, 3], orientation_error(R_target, T[..., -1, :3, :3])), axis=-1)
        e = e6[..., rows]
        err = np.linalg.norm(e[..., linear], axis=-1)
        angle = np.linalg.norm(e[..., angular], axis=-1)
        ok = (err < tol) & (angle < atol)
        if done == iterations or np.all(ok):
            break
        J = robot.jacobians_from_frames(T, rows)
        G = J @ np.swapaxes(J, -1, -2) + damping**2 * eye
        dq = (np.swapaxes(J, -1, -2) @ np.linalg.solve(G, e[..., None]))[..., 0]
        scale = np.maximum(1.0, np.max(np.abs(dq), axis=-1, keepdims=True) / max_step)
        q = np.where(~ok[..., None], np.clip(q + dq / scale, robot.lower, robot.upper), q)
    return IKResult(q, err, ok, angle)
