"""The QP's bounds: joint speed limits and joint-limit velocity dampers on q_dot, a box on delta.

For joint j with distance rho to its upper limit (rho = q_max - q_j) and rho_l to its lower one::

    ub_j = min(v_max, xi_q (rho - rho_s) / (rho_i - rho_s))    if rho < rho_i, else v_max
    lb_j = -min(v_max, xi_q (rho_l - rho_s) / (rho_i - rho_s))  if rho_l < rho_i, else -v_max

(rad, rad/s), then clipped to [-v_max, v_max] with lb_j <= ub_j: a joint beyond a limit (rho < 0)
gets a bound that drives it back, and the QP stays feasible (the velocity damper, as in NEO; see
docs/resolvers.md). The slack has the finite box +-``SLACK_BOUND`` m/s.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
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
        self._n = n
        lb = np.r_[np.zeros(n), np.full(slacks, -SLACK_BOUND)]
        ub = np.r_[np.zeros(n), np.full(slacks, SLACK_BOUND)]
        self._record = Bounds(lb=lb, ub=ub)

    @property
    def record(self) -> Bounds:
        """The arrays :meth:`compute` fills."""
        return self._record

    @property
    def params(self) -> tuple[float, float, float]:
        """(rho_i [rad], rho_s [rad], xi_q [rad/s]), the parameters of :meth:`symbolic`."""
        return self.influence, self.margin, self.gain

    @staticmethod
    def symbolic(robot: Robot, q: Any, influence: Any, margin: Any, gain: Any) -> tuple[Any, Any]:
        """SX (lower, upper) bounds on q_dot (dof x 1) [rad/s] at q (the module docstring's
        formulas; the settings numbers or symbols)."""
        lower, upper = ca.DM(np.asarray(robot.lower, dtype=float)), ca.DM(np.asarray(robot.upper, dtype=float))
        vmax = ca.DM(np.asarray(robot.velocity_limit, dtype=float))
        up, down = upper - q, q - lower
        u = ca.if_else(up < influence, ca.fmin(vmax, gain * (up - margin) / (influence - margin)), vmax)
        d = ca.if_else(down < influence, ca.fmin(vmax, gain * (down - margin) / (influence - margin)), vmax)
        u = ca.fmin(ca.fmax(u, -vmax), vmax)
        return ca.fmin(ca.fmax(-d, -vmax), u), u

    def compute(self, lower: Array, upper: Array) -> Bounds:
        """The bounds from :meth:`symbolic`'s values (dof,) [rad/s] (the slack's box stays)."""
        lb, ub = self._record
        lb[: self._n] = lower
        ub[: self._n] = upper
        return self._record
