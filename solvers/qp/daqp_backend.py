"""DAQP (Arnström, Bemporad and Axehill, IEEE TAC 2022), a dual active-set solver for small dense
QPs, through its native interface ``daqp.solve``.

DAQP takes simple bounds on x first, then general rows lo <= a^T x <= up with a sense per row
(5: equality). Here: lb <= x <= ub, then the task rows (equalities), then every collision row,
inactive ones included (their bound 1e9, or 0 on zero rows, holds for every x): one fixed layout,
filled in place each period.
"""

from __future__ import annotations

import daqp
import numpy as np
from numpy.typing import NDArray

from solvers.qp.backend import Backend
from solvers.qp.problem import Problem

__all__ = ["DAQPBackend"]

Array = NDArray[np.float64]
_UNBOUNDED = -1e30  # DAQP's "no lower bound"
_EQUALITY = 5  # DAQP's sense of an equality row


class DAQPBackend(Backend):
    """The QP through ``daqp.solve``; exit flags >= 1 (optimal, soft-optimal) count as found."""

    name = "daqp"

    def __init__(self, problem: Problem) -> None:
        super().__init__(problem)
        nx, m, rows = problem.size, problem.m, problem.m + len(problem.h)
        self._m = m
        self._A = np.zeros((rows, nx))
        self._up = np.zeros(nx + rows)
        self._lo = np.full(nx + rows, _UNBOUNDED)
        self._sense = np.zeros(nx + rows, dtype=np.int32)
        self._sense[nx : nx + m] = _EQUALITY

    def _solve(self, problem: Problem) -> Array | None:
        nx, m = self.size, self._m
        A, up, lo = self._A, self._up, self._lo
        A[:m] = problem.A
        A[m:] = problem.G
        up[:nx], lo[:nx] = problem.ub, problem.lb
        up[nx : nx + m] = problem.b
        lo[nx : nx + m] = problem.b
        up[nx + m :] = problem.h
        x, _, exitflag, _ = daqp.solve(problem.P, problem.c, A, up, lo, self._sense)
        return np.asarray(x) if exitflag >= 1 else None
