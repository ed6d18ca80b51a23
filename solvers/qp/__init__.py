"""The QP resolver (``qp``), its formulation pieces and its backend adapters.

Formulation (each piece returns its rows as a record of ``solvers.qp.problem``):
``RedundancyObjective`` (P, c), ``HandTask`` (A, b), ``JointDampers`` (lb, ub),
``CollisionDampers`` (G, h, active), assembled into a ``Problem``; ``QP.problem(obs)`` builds it
without solving. Backends (``solve(problem) -> Solution``): ``DAQPBackend``, ``OSQPBackend``,
``QpsolversBackend``.
"""

from solvers.qp.backend import NO_SOLUTION, NON_FINITE, RAISED, SOLVED, Backend, Solution
from solvers.qp.collision_dampers import CollisionDampers
from solvers.qp.daqp_backend import DAQPBackend
from solvers.qp.hand_task import HandTask
from solvers.qp.joint_dampers import JointDampers
from solvers.qp.osqp_backend import OSQPBackend
from solvers.qp.problem import Bounds, Equalities, Inequalities, Objective, Problem
from solvers.qp.qpsolvers_backend import QpsolversBackend
from solvers.qp.redundancy_objective import RedundancyObjective
from solvers.qp.resolver import NATIVE_BACKENDS, QP, installed_backends, make_backend

__all__ = [
    "QP",
    "installed_backends",
    "make_backend",
    "NATIVE_BACKENDS",
    "Problem",
    "Objective",
    "Equalities",
    "Bounds",
    "Inequalities",
    "RedundancyObjective",
    "HandTask",
    "JointDampers",
    "CollisionDampers",
    "Backend",
    "Solution",
    "SOLVED",
    "NO_SOLUTION",
    "NON_FINITE",
    "RAISED",
    "DAQPBackend",
    "OSQPBackend",
    "QpsolversBackend",
]
