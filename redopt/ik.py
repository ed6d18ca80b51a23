"""Damped-least-squares inverse kinematics of the hand position, batched."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["IKResult", "solve_position"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """Result of :func:`solve_position`: q (..., dof) [rad], hand error (...) [m], converged (...)."""

    q: Array
    error: Array
    converged: NDArray[np.bool_]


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
    """
    q = np.array(robot.check_q(q_init, "q_init"), dtype=float, copy=True)
    target = np.broadcast_to(np.asarray(target, dtype=float), q.shape[:-1] + (3,))
    rows = list(robot.task_rows)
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
    return IKResult(q, err, err < tol)
