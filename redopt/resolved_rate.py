"""The resolved-rate law of Eq. (1) with the hand feedback of docs/method.md section 2:

    q_dot(t, q) = J_n^+(q) (r_dot_d(t) + Kp (r_d(t) - r_n(q))) + (I - J_n^+ J_n)(q) l(t, q)

built as a feedback law the simulator re-evaluates at every RK4 stage; the redundancy term l is
given by the resolver (held values, or a function of the stage's q). For a pose task (a robot
whose task has angular rows) J_n is the task rows of the 6-row hand Jacobian and the task velocity
appends ``omega_d(t) + Kp e_R``, e_R the rotation vector of R_d(t) R_n(q)^T
(:func:`redopt.task.task_velocity`, docs/method.md section 2).

Damping. By default J_n^+ is ``redopt.manipulability.damped_pinv``: the variable damping of
Nakamura and Hanafusa / Maciejewski, zero unless the smallest singular value of J_n falls below
``DAMPING_EPS`` (0.02 m/rad), then rising to ``DAMPING_MAX`` (0.02 m/rad) at a singularity
(docs/method.md, Damped pseudo-inverse). ``damping=lambda`` instead damps every configuration by a
constant lambda [m/rad]: J_n^T (J_n J_n^T + lambda^2 I)^-1, the damped least squares of Wampler
(1986) and Nakamura and Hanafusa (1986), whose hand error grows as lambda^2 / s_min^2.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .checks import require_positive
from .geometry import hand_kernel
from .manipulability import damped_pinv
from .resolver import Observation
from .task import task_velocity

__all__ = ["ResolvedRateLaw"]

Array = NDArray[np.float64]


class ResolvedRateLaw:
    """Eq. (1) as a feedback law over one control period.

    Args:
        obs: The observation of the period (target path access within the window).
        kp: Hand position (and, for a pose task, orientation) gain Kp [1/s].
        redundancy: l(t, q) [rad/s], or None for l = 0.
        task_offset: Subtracted from the task velocity [m/s, rad/s] (task rows), e.g. a QP's slack, so
            that the law gives up the same part of the task as the QP did.
        at_start: The law's value at (obs.t, obs.q) when the resolver has it already (e.g. a QP's
            q_dot, which satisfies the task equality); returned there without re-evaluation.
        damping: None for the variable damping of ``damped_pinv`` (the default, see the module
            docstring), or a constant damping factor lambda >= 0 [m/rad] (damped least squares);
            ValueRangeError for a negative or non-finite one.
    """

    def __init__(
        self,
        obs: Observation,
        kp: float,
        redundancy: Callable[[float, Array], Array] | None = None,
        task_offset: Array | None = None,
        at_start: Array | None = None,
        damping: float | None = None,
    ) -> None:
        self.obs = obs
        self.kp = kp
        self.redundancy = redundancy
        self.task_offset = task_offset
        self.at_start = at_start
        self.damping = None if damping is None else require_positive(damping, "damping", allow_zero=True)
        self._rows = list(obs.robot.task_rows)
        self._kernel = hand_kernel(obs.robot)
        self._all_rows = self._rows == [0, 1, 2]
        self._pose = bool(obs.robot.orientation_rows)

    def _pose_task(self, t: float, q: Array) -> tuple[Array, Array]:
        """A pose task's Jacobian (its task rows of the 6-row hand Jacobian) and task velocity at (t, q)."""
        hand, J6, R = self._kernel(q)
        obs = self.obs
        if t == obs.t and obs.target_rotation is not None and obs.target_angular_velocity is not None:
            r, v, R_d, w_d = obs.target, obs.target_velocity, obs.target_rotation, obs.target_angular_velocity
        else:
            r, v = obs.target_at(t)
            R_d, w_d = obs.orientation_at(t)
        return J6[self._rows], task_velocity(obs.robot, self.kp, hand, r, v, R, R_d, w_d)

    def __call__(self, t: float, q: Array) -> Array:
        if self.at_start is not None and t == self.obs.t and np.array_equal(q, self.obs.q):
            return self.at_start.copy()
        l = self.redundancy(t, q) if self.redundancy is not None else None  # before the kernel's buffers are read
        if self._pose:
            J, task = self._pose_task(t, q)
            Jp = damped_pinv(J) if self.damping is None else _constant_damping(J, self.damping)
        else:
            hand, J3 = self._kernel(q)
            J = J3 if self._all_rows else J3[self._rows]
            if t == self.obs.t:
                r, v = self.obs.target, self.obs.target_velocity
            else:
                r, v = self.obs.target_at(t)
            Jp = damped_pinv(J) if self.damping is None else _constant_damping(J, self.damping)
            task = (v + self.kp * (r - hand))[self._rows]
        if self.task_offset is not None:
            task = task - self.task_offset
        qdot = Jp @ task
        if l is not None:
            qdot = qdot + l - Jp @ (J @ l)
        return qdot


def _constant_damping(J: Array, damping: float) -> Array:
    """J^T (J J^T + lambda^2 I)^-1 for lambda = ``damping`` [m/rad], (n, m)."""
    G = J @ J.T
    G[np.diag_indices(G.shape[0])] += damping**2
    return np.asarray(np.linalg.solve(G, J).T, dtype=float)
