"""The QP's hand task, an equality made soft by a slack delta (one per task row)::

    J q_dot + delta = r_dot_d + Kp (r_d - r)        [m/s]

J: the task rows of the hand position Jacobian [m/rad], r: the hand position [m], r_d and r_dot_d:
the target and its velocity; the right-hand side is the reference velocity r_dot_nd of
docs/method.md section 2.
With a slack weight w_s much larger than w_q the QP tracks first: without other active rows its
q_dot is J^T (J J^T + (w_q / w_s) I)^-1 (r_dot_d + Kp (r_d - r)).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from redopt.resolver import Observation
from solvers.qp.problem import Equalities

__all__ = ["HandTask"]

Array = NDArray[np.float64]


class HandTask:
    """The task rows A = [J I_m], b = (r_dot_d + Kp (r_d - r))[rows].

    Args:
        dof: Number n of joints.
        rows: The task rows of the hand position (``Robot.task_rows``).
        kp: Hand position gain Kp [1/s].
    """

    def __init__(self, dof: int, rows: Sequence[int], kp: float) -> None:
        self.rows = list(rows)
        self.kp = kp
        m = len(self.rows)
        self._n = dof
        A = np.zeros((m, dof + m))
        A[:, dof:] = np.eye(m)
        self._record = Equalities(A=A, b=np.zeros(m))

    @property
    def record(self) -> Equalities:
        """The arrays :meth:`compute` fills."""
        return self._record

    def compute(self, obs: Observation, J: Array, hand: Array) -> Equalities:
        """The rows at obs.q, given J (m, n), the task rows of the hand Jacobian there, and the
        hand position (3,) [m]."""
        rec = self._record
        rec.A[:, : self._n] = J
        rec.b[:] = (obs.target_velocity + self.kp * (obs.target - hand))[self.rows]
        return rec
