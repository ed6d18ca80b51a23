"""solvers.qp.hierarchy: the QP's pieces as strict priority levels, against closed forms and
scipy's bounded least squares on constructed problems (no resolver, no scene)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from solvers.qp.backend import SOLVED
from solvers.qp.hierarchy import Hierarchy
from solvers.qp.problem import Problem

N, M = 5, 2


def _problem(rng, rows: int = 3, box: float = 1e3) -> Problem:
    """A problem in x = (q_dot, delta): task [J I] x = b, bounds +-box on q_dot, ``rows`` inactive
    collision rows (0 x <= 1e9), objective target l."""
    J = rng.normal(size=(M, N))
    A = np.hstack([J, np.eye(M)])
    size = N + M
    lb = np.concatenate([np.full(N, -box), np.full(M, -1e9)])
    ub = -lb
    G = np.zeros((rows, size))
    return Problem(
        N,
        M,
        np.eye(size),
        np.zeros(size),
        rng.normal(size=N),
        A,
        rng.normal(size=M),
        lb,
        ub,
        G,
        np.full(rows, 1e9),
        np.zeros(rows, bool),
    )


def _solve(p: Problem) -> np.ndarray:
    x, status = Hierarchy(p).solve(p)
    assert status == SOLVED and x is not None
    return x


def test_with_nothing_active_it_is_the_pseudo_inverse_plus_the_null_space_objective(rng):
    for _ in range(5):
        p = _problem(rng)
        J = p.A[:, :N]
        Jp = np.linalg.pinv(J)
        x = _solve(p)
        np.testing.assert_allclose(x[:N], Jp @ p.b + (np.eye(N) - Jp @ J) @ p.l, atol=1e-9)
        np.testing.assert_allclose(x[N:], 0.0, atol=1e-9)  # the task is met: no part of it left over


def test_a_lower_level_never_degrades_a_higher_one(rng):
    """A box the task cannot be met in: level 2's residual is scipy's bounded least squares
    optimum, and whatever level 3 asks for (three targets l) leaves it and the box as they are."""
    p = _problem(rng, box=0.05)
    p.b[:] = 10.0 * p.b / np.linalg.norm(p.b)  # far more than 0.05 rad/s can give
    J = p.A[:, :N]
    best = lsq_linear(J, p.b, bounds=(-0.05, 0.05), tol=1e-12).cost * 2  # |J x - b|^2 at the optimum

    for _ in range(3):
        p.l[:] = rng.normal(scale=5.0, size=N)
        x = _solve(p)
        assert np.all(np.abs(x[:N]) <= 0.05 + 1e-9)  # level 1 holds
        residual = float(np.sum((J @ x[:N] - p.b) ** 2))
        assert residual == pytest.approx(best, rel=1e-6)  # level 2 as good as it can be, whatever l
        np.testing.assert_allclose(x[N:], p.b - J @ x[:N], atol=1e-12)  # delta: the unmet task


def test_the_objective_moves_only_within_the_higher_levels_optima(rng):
    """A met task: different l give different q_dot, each meeting the task exactly."""
    p = _problem(rng)
    J = p.A[:, :N]
    a = _solve(p)[:N]
    p.l[:] = -p.l
    b = _solve(p)[:N]
    assert np.linalg.norm(a - b) > 1e-3
    np.testing.assert_allclose(J @ a, p.b, atol=1e-9)
    np.testing.assert_allclose(J @ b, p.b, atol=1e-9)


def test_an_infeasible_first_level_is_relaxed_in_least_squares(rng):
    """Two collision rows that contradict each other (a x <= -1 and -a x <= -1): their violation
    is minimised in least squares (a x = 0), and the task is then met as well as it can be on
    that plane (the closed form: min |J x - b| over a x = 0)."""
    p = _problem(rng, rows=2)
    a = rng.normal(size=N)
    p.G[0, :N], p.G[1, :N] = a, -a
    p.h[:] = -1.0
    x = _solve(p)[:N]
    assert a @ x == pytest.approx(0.0, abs=1e-9)
    J = p.A[:, :N]
    Z = np.linalg.svd(a[None])[2][1:].T  # a basis of the plane a x = 0
    y = np.linalg.lstsq(J @ Z, p.b, rcond=None)[0]
    assert np.sum((J @ x - p.b) ** 2) == pytest.approx(np.sum((J @ Z @ y - p.b) ** 2), abs=1e-9)
