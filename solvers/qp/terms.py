"""The QP's per-period terms as expressions of the geometry kernel: one compiled call gives the
kinematics, the objective's index gradient, the joint dampers' bounds and the collision rows (each
piece's formulas live with the piece: ``RedundancyObjective.symbolic``, ``JointDampers.symbolic``,
``CollisionDampers.symbolic``).

``qp_terms(...)`` is a :class:`~redopt.geometry.kernel.KernelTerms` whose parameter vector is
``PARAMS`` (the settings and the AMSI damping: a settings grid shares one compile). Its outputs
(``GeometryKernel.terms``):

| name | shape | meaning |
| --- | --- | --- |
| task_rows | (m, dof) | J, the task rows of the 6-row hand Jacobian [m/rad, rad/rad] |
| gram | (m, m) | J J^T (for the pseudo-inverse's damping, ``manipulability.damping``) |
| index_gradient | (dof,) | grad AMSIP (product mode), grad omega (Eq. (14)), or 0 for no objective |
| lower, upper | (dof,) | the joint dampers' bounds on q_dot [rad/s] |
| rows | (3 K, dof) | n^T J_p of each active collision row, 0 where inactive |
| bound | (3 K,) | its right-hand side [m/s] (``INACTIVE_BOUND`` where inactive) |
| active | (3 K,) | 1 where the row is active, else 0 |

(``rows``, ``bound`` and ``active`` only with collision rows.)
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt.amsip_gradient import potential_groups
from redopt.geometry.kernel import KernelTerms
from redopt.scenario import Scenario
from solvers.qp.collision_dampers import CollisionDampers
from solvers.qp.joint_dampers import JointDampers
from solvers.qp.redundancy_objective import RedundancyObjective

__all__ = ["PARAMS", "qp_terms", "qp_params"]

PARAMS = ("lambda2", "sigma", "influence", "safety", "gain", "joint_influence", "joint_margin", "joint_gain")
"""The parameter vector: AMSI's damping lambda^2, AMSIP's sigma [m], the collision dampers' d_i,
d_s [m] and xi [m/s], the joint dampers' rho_i, rho_s [rad] and xi_q [rad/s]."""


def qp_terms(scenario: Scenario, objective: RedundancyObjective, pairs: bool, collisions: bool) -> KernelTerms:
    """The terms of the QP of ``scenario`` (see the module docstring): ``pairs``, whether the
    kernel's world has the scenario's pairs (AMSIP's potential); ``collisions``, whether to make
    the collision rows."""
    robot = scenario.robot
    groups = potential_groups(scenario.world, scenario.potential.exempt_target_links) if pairs else None

    def build(q: Any, p: Any, sym: dict[str, Any]) -> dict[str, tuple[Any, tuple[int, ...]]]:
        lam2, sigma, d_i, d_s, xi, rho_i, rho_s, xi_q = (p[i] for i in range(len(PARAMS)))
        n, J = robot.dof, sym["task_jacobian"]
        m = J.shape[0]
        lower, upper = JointDampers.symbolic(robot, q, rho_i, rho_s, xi_q)
        out: dict[str, tuple[Any, tuple[int, ...]]] = {
            "task_rows": (J, (m, n)),
            "gram": (ca.mtimes(J, J.T), (m, m)),
            "index_gradient": (objective.symbolic(q, lam2, sigma, sym, groups), (n,)),
            "lower": (lower, (n,)),
            "upper": (upper, (n,)),
        }
        K = sym["distance"].shape[0]
        if pairs and collisions and K:
            rows, bound, active = CollisionDampers.symbolic(sym, d_i, d_s, xi)
            out |= {"rows": (rows, (3 * K, n)), "bound": (bound, (3 * K,)), "active": (active, (3 * K,))}
        return out

    return KernelTerms(len(PARAMS), build)


def qp_params(
    sigma: float, collisions: tuple[float, float, float], joints: tuple[float, float, float]
) -> NDArray[np.float64]:
    """The parameter vector ``PARAMS`` (lambda^2 = 0) from AMSIP's sigma [m] and the dampers'
    ``params``."""
    return np.array([0.0, sigma, *collisions, *joints], dtype=float)
