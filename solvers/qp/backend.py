"""What every QP backend adapter shares: one signature, ``solve(problem) -> Solution``, and the
status codes of a failure.

An adapter is built once per run for the problem's shape (``Backend(problem)``: buffers, a
solver's set-up) and then solves the problem of each period. It implements ``_solve``, which
returns x or None; the base turns an exception, a missing or a non-finite x into a status, so
that a backend's failure never leaves the control loop.
"""

from __future__ import annotations

import abc
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from solvers.qp.problem import Problem

__all__ = ["Backend", "Solution", "SOLVED", "NO_SOLUTION", "NON_FINITE", "RAISED"]

Array = NDArray[np.float64]

SOLVED = 0
"""The backend returned a finite x."""
NO_SOLUTION = 1
"""The backend reported no solution (infeasible, iteration limit, ...)."""
NON_FINITE = 2
"""The backend returned an x with NaN or infinite entries."""
RAISED = 3
"""The backend raised."""


class Solution(NamedTuple):
    """A backend's answer: x = (q_dot [rad/s], delta [m/s]) when found, else None, and the status
    (``SOLVED``, ``NO_SOLUTION``, ``NON_FINITE`` or ``RAISED``)."""

    x: Array | None
    status: int

    @property
    def found(self) -> bool:
        """Whether x is a finite solution."""
        return self.status == SOLVED


_NO_SOLUTION = Solution(None, NO_SOLUTION)
_NON_FINITE = Solution(None, NON_FINITE)
_RAISED = Solution(None, RAISED)


class Backend(abc.ABC):
    """A QP backend adapter, set up for problems of one shape.

    Args:
        problem: A problem of the shape to solve (its arrays may change between solves; its shape
            and the sparsity of its matrices may not).
    """

    name: ClassVar[str]

    def __init__(self, problem: Problem) -> None:
        self.size = problem.size

    def solve(self, problem: Problem) -> Solution:
        """Solve ``problem``; never raises."""
        try:
            x = self._solve(problem)
        except Exception:  # a backend's failure must not leave the control loop
            return _RAISED
        if x is None:
            return _NO_SOLUTION
        x = np.asarray(x, dtype=float)
        if not np.isfinite(x).all():
            return _NON_FINITE
        return Solution(x, SOLVED)

    @abc.abstractmethod
    def _solve(self, problem: Problem) -> Array | None:
        """x, or None when the backend reports no solution."""
