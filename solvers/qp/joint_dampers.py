"""The QP's bounds: joint speed limits and joint-limit velocity dampers on q_dot, a box on delta.

For joint j with distance rho to its upper limit (rho = q_max - q_j) and rho_l to its lower one::

    ub_j = min(v_max, xi_q (rho - rho_s) / (rho_i - rho_s))    if rho < rho_i, else v_max
    lb_j = -min(v_max, xi_q (rho_l - rho_s) / (rho_i - rho_s))  if rho_l < rho_i, else -v_max

(rad, rad/s), then clipped to [-v_max, v_max] with lb_j <= ub_j: a joint beyond a limit (rho < 0)
gets a bound that drives it back, and the QP stays feasible (the velocity damper, as in NEO; see
docs/resolvers.md). The slack has the finite box +-``SLACK_BOUND`` m/s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redopt.robot import Robot
from solvers.qp.problem import Bounds

__all__ = ["JointDampers", "SLACK_BOUND"]

Array = NDArray[np.float64]

SLACK_BOUND = 1e3
"""[m/s] finite bound of the slack, for backends that need finite bounds."""


class JointDampers:
    """lb <= x <= ub for x = (q_dot, delta).

    Args:
        robot: The robot (joint limits [rad], speed limits v_max [rad/s]).
        slacks: Number m of task slacks.
        influence: rho_i [rad]: joints closer than this to a limit get a damper.
        margin: rho_s [rad]: the distance to a limit the damper keeps (< rho_i).
        gain: xi_q [rad/s]: joint speed toward the limit allowed at rho_i.
    """

    def __init__(self, robot: Robot, slacks: int, influence: float, margin: float, gain: float) -> None:
        self.influence, self.margin, self.gain = influence, margin, gain
        n = robot.dof
        self._lower, self._upper = robot.lower.tolist(), robot.upper.tolist()
        self._vmax = robot.velocity_limit.tolist()
        lb = np.r_[np.zeros(n), np.full(slacks, -SLACK_BOUND)]
        ub = np.r_[np.zeros(n), np.full(slacks, SLACK_BOUND)]
        self._record = Bounds(lb=lb, ub=ub)

    @property
    def record(self) -> Bounds:
        """The arrays :meth:`compute` fills."""
        return self._record

    def compute(self, q: Array) -> Bounds:
        """The bounds at q (n,) [rad]. Scalar arithmetic: cheaper than numpy calls for a few joints."""
        ri, rm, gain = self.influence, self.margin, self.gain
        lb, ub = self._record
        for j, (qj, lo, hi, v) in enumerate(zip(q.tolist(), self._lower, self._upper, self._vmax, strict=True)):
            up, down = hi - qj, qj - lo
            u = min(v, gain * (up - rm) / (ri - rm)) if up < ri else v
            d = min(v, gain * (down - rm) / (ri - rm)) if down < ri else v
            u = min(max(u, -v), v)
            ub[j], lb[j] = u, min(max(-d, -v), u)
        return self._record
