"""``hqp``: strict task priorities (Kanoun, Escande et al.): the QP resolver's limits, collision
dampers, hand task and redundancy objective (``solvers.qp``), solved as a hierarchy
(``solvers.qp.hierarchy``) instead of a weighted sum: joint limits and dampers first, then the hand
task, then the objective, each relaxed in least squares only where it cannot be met."""

from __future__ import annotations

from solvers.qp.backend import Backend
from solvers.qp.hierarchy import Hierarchy
from solvers.qp.problem import Problem
from solvers.qp.resolver import DamperIK

__all__ = ["HQP"]


class HQP(DamperIK):
    """Strict priorities: limits and collision dampers, then the hand task, then AMSIP's gradient."""

    name = "hqp"

    def make_solver(self, problem: Problem) -> Backend:
        return Hierarchy(problem)
