"""The QP's pieces solved as a strict hierarchy (Kanoun et al. 2011, Escande et al. 2014) through
DAQP's hierarchical least squares (``daqp.solve`` with ``break_points``), in q_dot alone:

1. the joint bounds lb <= q_dot <= ub and the collision rows G q_dot <= h (inequalities);
2. the hand task J q_dot = b;
3. the redundancy objective q_dot = l (AMSIP's gradient, omega's, a posture pull, or 0).

Each level is met as well as it can be in the set of least-squares optima of the levels above: a
lower level never changes what a higher one achieves. A level that cannot be met (an infeasible
set of dampers, a task the bounds forbid) is relaxed to the least-squares minimum of its violation,
and the levels below work in what is left. With no bound or row active, level 2 and 3 give
q_dot = J^+ b + (I - J^+ J) l, the pseudo-inverse with the null-space gradient. The answer is
returned in the problem's layout x = (q_dot, delta) with delta = b - J q_dot, the part of the task
left unmet, so that the QP resolver's law, guard and fallback take it as they take the QP's.
"""

from __future__ import annotations

import daqp
import numpy as np
from numpy.typing import NDArray

from solvers.qp.backend import Backend
from solvers.qp.problem import Problem

__all__ = ["Hierarchy", "LEVELS", "PRIMAL_TOL"]

Array = NDArray[np.float64]
LEVELS = ("limits and dampers", "hand task", "redundancy objective")
"""The priority levels, highest first."""
_NONE = -1e30  # DAQP's "no bound"
_EQUALITY = 5  # DAQP's sense of an equality row
PRIMAL_TOL = 1e-10
"""DAQP's primal tolerance here: at its default (1e-6) an equality level is taken as met 1e-6 away
(the pseudo-inverse's answer differs by about that); at 1e-10 by 1e-10."""


class Hierarchy(Backend):
    """The problem as three strict levels, each relaxed in least squares when it cannot be met;
    exit flags >= 1 (optimal, soft-optimal) count as found."""

    name = "hierarchy"

    def __init__(self, problem: Problem) -> None:
        super().__init__(problem)
        n, m, r = problem.n, problem.m, len(problem.h)
        self._n, self._m, self._r = n, m, r
        rows = n + r + m + n
        self._A = np.zeros((rows, n))
        self._A[:n] = np.eye(n)  # level 1: the joint bounds as rows (every level's rows are relaxable)
        self._A[n + r + m :] = np.eye(n)  # level 3: q_dot = l
        self._up = np.zeros(rows)
        self._lo = np.full(rows, _NONE)
        self._sense = np.zeros(rows, dtype=np.int32)
        self._sense[n + r :] = _EQUALITY
        # an empty first level: no constraint is hard, so an infeasible level 1 is relaxed, not a failure
        self._breaks = np.array([0, n + r, n + r + m, rows], dtype=np.int32)

    def _solve(self, problem: Problem) -> Array | None:
        n, m, r = self._n, self._m, self._r
        A, up, lo = self._A, self._up, self._lo
        up[:n], lo[:n] = problem.ub[:n], problem.lb[:n]
        A[n : n + r] = problem.G[:, :n]
        up[n : n + r] = problem.h
        task = slice(n + r, n + r + m)
        A[task] = problem.A[:, :n]
        up[task] = lo[task] = problem.b
        up[n + r + m :] = lo[n + r + m :] = problem.l
        qdot, _, exitflag, _ = daqp.solve(None, None, A, up, lo, self._sense, self._breaks, primal_tol=PRIMAL_TOL)
        if exitflag < 1:
            return None
        qdot = np.asarray(qdot)
        return np.concatenate([qdot, problem.b - problem.A[:, :n] @ qdot])
