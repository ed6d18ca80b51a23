"""Any other installed QP solver, through ``qpsolvers.solve_problem`` (qpsolvers' own adapter
converts the dense problem for the solver, each period).

The problem goes over with its active collision rows only (``Problem.to_qpsolvers``), with the
solver's default settings.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solvers.qp.backend import Backend
from solvers.qp.problem import Problem

__all__ = ["QpsolversBackend"]

Array = NDArray[np.float64]


class QpsolversBackend(Backend):
    """The QP through qpsolvers' adapter of ``solver``.

    Args:
        problem: A problem of the shape to solve.
        solver: A qpsolvers backend name (one of ``qpsolvers.available_solvers``).
    """

    name = "qpsolvers"

    def __init__(self, problem: Problem, solver: str) -> None:
        super().__init__(problem)
        self.solver = solver

    def _solve(self, problem: Problem) -> Array | None:
        import qpsolvers

        solution = qpsolvers.solve_problem(problem.to_qpsolvers(), self.solver)
        return solution.x if solution.found else None
