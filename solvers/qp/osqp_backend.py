"""OSQP (Stellato et al., Math. Prog. Comp. 2020), an ADMM solver, through its native interface:
set up once with a fixed sparsity pattern, then updated and warm-started every period.

OSQP takes l <= A x <= u only. Rows: the task (l = u = b, m rows), every collision row (l = -inf,
3 K rows), the joint velocity bounds (n rows, identity). The slack has no row: it is bounded by the
task equality only, so a task that no bounded q_dot can meet gives a large slack here, not "no
solution". The task and collision blocks keep a full, fixed sparsity pattern (their zeros are
stored), so that each period updates the values only.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from solvers.qp.backend import Backend
from solvers.qp.problem import Problem

__all__ = ["OSQPBackend", "SETTINGS"]

Array = NDArray[np.float64]

SETTINGS = MappingProxyType(
    {
        "verbose": False,
        "warm_starting": True,
        "polishing": True,
        "eps_abs": 1e-7,
        "eps_rel": 1e-7,
        "max_iter": 20000,
    }
)
"""OSQP's settings here: tight tolerances and polished solutions, to agree with the active-set
backends."""
_FOUND = (1, 2)  # OSQP's status_val of "solved" and "solved inaccurate"


class OSQPBackend(Backend):
    """The QP through ``osqp.OSQP``, one solver object per run (it keeps the warm start)."""

    name = "osqp"

    def __init__(self, problem: Problem) -> None:
        import osqp  # imported on use, as qpsolvers in solvers.qp.resolver
        import scipy.sparse as sp

        super().__init__(problem)
        n, m, K = problem.n, problem.m, len(problem.h)
        rows, nx = m + K + n, problem.size
        self._m, self._K = m, K
        dense = np.zeros((rows, nx))
        dense[:m, :] = 1.0
        dense[m : m + K, :n] = 1.0
        dense[m + K :, :n] = np.eye(n)
        pattern = sp.csc_matrix(dense)
        # the flat index in a dense (rows, nx) matrix of every stored entry, in OSQP's Ax order
        cols = np.repeat(np.arange(nx), np.diff(pattern.indptr))
        self._index = pattern.indices * nx + cols
        self._full = np.zeros((rows, nx))
        self._full[m + K :, :n] = np.eye(n)
        self._Ax = np.empty(len(self._index))
        self._l = np.empty(rows)
        self._l[m : m + K] = -np.inf
        self._u = np.empty(rows)
        self._solver = osqp.OSQP()
        self._solver.setup(
            P=sp.csc_matrix(np.triu(problem.P)),
            q=problem.c,
            A=pattern.copy(),
            l=np.zeros(rows),
            u=np.zeros(rows),
            **SETTINGS,
        )

    def _solve(self, problem: Problem) -> Array | None:
        m, K, n = self._m, self._K, problem.n
        full, l, u = self._full, self._l, self._u
        full[:m] = problem.A
        full[m : m + K] = problem.G
        np.take(full, self._index, out=self._Ax)
        l[:m] = problem.b
        l[m + K :] = problem.lb[:n]
        u[:m] = problem.b
        u[m : m + K] = problem.h
        u[m + K :] = problem.ub[:n]
        self._solver.update(q=problem.c, Ax=self._Ax, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        if getattr(res.info, "status_val", None) not in _FOUND:
            return None
        return np.asarray(res.x)
