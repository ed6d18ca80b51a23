"""The QP's hand task, an equality made soft by a slack delta (one per task row)::

    J q_dot + delta = r_dot_d + Kp (r_d - r)        [m/s]

J: the task rows of the hand position Jacobian [m/rad], r: the hand position [m], r_d and r_dot_d:
the target and its velocity; the right-hand side is the reference velocity r_dot_nd of
docs/method.md section 2. A pose task (``Robot.orientation_rows``) has J the task rows of the
6-row hand Jacobian (m x n: linear, then angular rows, world axes) and appends the angular rows of
``omega_d + Kp e_R`` [rad/s] (``redopt.task.task_velocity``: e_R the rotation vector of R_d R^T,
the same Kp), with a slack per row [m/s or rad/s].
With a slack weight w_s much larger than w_q the QP tracks first: without other active rows its
q_dot is J^T (J J^T + (w_q / w_s) I)^-1 (the right-hand side).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from redopt.resolver import Observation
from redopt.task import task_velocity
from solvers.qp.problem import Equalities

__all__ = ["HandTask"]

Array = NDArray[np.float64]


class HandTask:
    """The task rows A = [J I_m], b = (r_dot_d + Kp (r_d - r))[rows] (a pose task: also the
    angular rows of omega_d + Kp e_R).

    Args:
        dof: Number n of joints.
        rows: The task rows of the 6-row hand Jacobian (``Robot.task_rows``).
        kp: Hand gain Kp [1/s], of the position and the orientation error alike.
    """

    def __init__(self, dof: int, rows: Sequence[int], kp: float) -> None:
        self.rows = list(rows)
        self.kp = kp
        m = len(self.rows)
        self._n = dof
        self._pose = max(self.rows) >= 3
        self._all = self.rows == [0, 1, 2]
        A = np.zeros((m, dof + m))
        A[:, dof:] = np.eye(m)
        self._record = Equalities(A=A, b=np.zeros(m))

    @property
    def record(self) -> Equalities:
        """The arrays :meth:`compute` fills."""
        return self._record

    def compute(self, obs: Observation, J: Array, hand: Array, rotation: Array | None = None) -> Equalities:
        """The rows at obs.q, given J (m, n), the task rows of the hand Jacobian there, the hand
        position (3,) [m] and, for a pose task, the hand rotation (3, 3)."""
        rec = self._record
        rec.A[:, : self._n] = J
        if not self._pose:
            b = obs.target_velocity + self.kp * (obs.target - hand)
            rec.b[:] = b if self._all else b[self.rows]
            return rec
        if rotation is None:
            raise ValueError("HandTask.compute: a pose task needs the hand rotation")
        rec.b[:] = task_velocity(
            obs.robot,
            self.kp,
            hand,
            obs.target,
            obs.target_velocity,
            rotation,
            obs.target_rotation,
            obs.target_angular_velocity,
        )
        return rec
