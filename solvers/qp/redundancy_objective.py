"""The QP's objective: track l in the joint velocity, keep the task slack small.

    1/2 w_q |q_dot - l|^2 + 1/2 w_s |delta|^2  =  1/2 x^T P x + c^T x + const,
    P = diag(w_q I_n, w_s I_m),  c = (-w_q l, 0)

with l = gain * grad I(q), capped at ``max_speed`` [rad/s], plus ``posture_gain`` (q0 - q): I is
AMSIP (docs/method.md section 3; its gradient from ``redopt.amsip_gradient``) or omega (Eq. (14)),
pushed up inside the null space of the task, since the heavy slack weight puts tracking first.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsip_gradient import _SQRT_EPS, combine_gradient_symbolic
from redopt.errors import ConfigError
from redopt.geometry.pairs import LinkGroups
from redopt.scenario import Scenario
from solvers.qp.problem import Objective

__all__ = ["RedundancyObjective"]

Array = NDArray[np.float64]


class RedundancyObjective:
    """The objective's P (fixed) and c = (-w_q l, 0), l computed at each configuration.

    Args:
        scenario: The scenario (its robot, world, potential and start posture q0).
        objective: "amsip", "omega" or "none": the index I whose gradient makes l.
        gain: k in l = k grad I [rad/s per unit of the index gradient].
        max_speed: Cap on |k grad I| [rad/s].
        posture_gain: Pull toward q0 [1/s] (0: off).
        velocity_weight: w_q [per (rad/s)^2].
        slack_weight: w_s [per (m/s)^2].
    """

    def __init__(
        self,
        scenario: Scenario,
        objective: Literal["amsip", "omega", "none"],
        gain: float,
        max_speed: float,
        posture_gain: float,
        velocity_weight: float,
        slack_weight: float,
    ) -> None:
        robot = scenario.robot
        n, m = robot.dof, len(robot.task_rows)
        if objective == "amsip" and scenario.potential.combine != "product":
            raise ConfigError("qp: objective 'amsip' supports the AMSIP combine mode 'product' only")
        self.scenario, self.objective = scenario, objective
        self.gain, self.max_speed, self.posture_gain = gain, max_speed, posture_gain
        self.velocity_weight = velocity_weight
        self._n = n
        P = np.diag(np.r_[np.full(n, velocity_weight), np.full(m, slack_weight)])
        self._record = Objective(P=P, c=np.zeros(n + m), l=np.zeros(n))

    @property
    def record(self) -> Objective:
        """The arrays :meth:`compute` fills."""
        return self._record

    @property
    def uses_index(self) -> bool:
        """Whether l has an index gradient (an objective and a positive gain)."""
        return self.objective != "none" and self.gain > 0

    def symbolic(self, q: Any, lambda2: Any, sigma: Any, sym: dict[str, Any], groups: LinkGroups | None) -> Any:
        """SX grad I (dof x 1) at q from a geometry kernel's expressions ``sym`` (``KernelTerms``):
        AMSIP (the smooth AMSI with the pseudo-inverse damping ``lambda2``, the potential of width
        ``sigma`` [m] over ``groups``, None: no pairs), omega, or 0."""
        robot = self.scenario.robot
        if self.objective == "amsip":
            a = symbolic.amsi(robot, q, sqrt_eps=_SQRT_EPS, damping2=lambda2)
            grad = ca.gradient(a, q)
            if groups is not None and len(groups):
                grad = combine_gradient_symbolic(sigma, a, grad, sym["distance"], sym["distance_gradient"], groups)
            return grad
        if self.objective == "omega":
            w = symbolic.omega(robot, q, sqrt_eps=1e-9)  # finite gradient at a singularity
            return ca.gradient(w, q)
        return ca.SX.zeros(robot.dof)

    def compute(self, q: Array, index_gradient: Array) -> Objective:
        """The objective at q (dof,) [rad] from grad I there (:meth:`symbolic`'s value)."""
        rec = self._record
        l = rec.l
        if self.uses_index:
            np.multiply(index_gradient, self.gain, out=l)
            norm = math.sqrt(float(l @ l))
            if norm > self.max_speed:
                l *= self.max_speed / norm
        else:
            l.fill(0.0)
        if self.posture_gain:
            l += self.posture_gain * (self.scenario.q0 - q)
        np.multiply(l, -self.velocity_weight, out=rec.c[: self._n])
        return rec
