"""The QP of one control period as data: the rows each formulation piece returns, and the
:class:`Problem` assembled from them.

The decision variable is x = (q_dot, delta) (n joint velocities [rad/s], then m task slacks
[m/s], or [rad/s] on a pose task's angular rows)::

    min  1/2 x^T P x + c^T x
    s.t. A x = b,   G x <= h,   lb <= x <= ub

Every piece writes its rows into arrays it allocated once, and returns them as its record; the
:class:`Problem` built at ``reset`` holds those same arrays. Filling the pieces fills the problem:
nothing is copied or allocated per period, and the arrays of a record or problem are overwritten
by the next period (``Problem.copy`` keeps one).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import qpsolvers

__all__ = ["Objective", "Equalities", "Bounds", "Inequalities", "Problem"]

Array = NDArray[np.float64]


class Objective(NamedTuple):
    """1/2 x^T P x + c^T x, the expansion of 1/2 w_q |q_dot - l|^2 + 1/2 w_s |delta|^2 (constant
    dropped), and l itself: the joint velocity [rad/s] the null space is pulled toward."""

    P: Array
    c: Array
    l: Array


class Equalities(NamedTuple):
    """A x = b: the hand task J q_dot + delta = r_dot_d + Kp (r_d - r) [m/s], m rows (a pose
    task's angular rows: omega_d + Kp e_R [rad/s])."""

    A: Array
    b: Array


class Bounds(NamedTuple):
    """lb <= x <= ub: joint speed limits and dampers on q_dot [rad/s], a finite box on delta [m/s]."""

    lb: Array
    ub: Array


class Inequalities(NamedTuple):
    """G x <= h [m/s], the collision dampers. Rows with ``active`` False have G = 0 and h >= 0:
    they hold for every x, and a backend may drop them."""

    G: Array
    h: Array
    active: NDArray[np.bool_]


@dataclass(frozen=True)
class Problem:
    """The QP of one period (see the module docstring).

    Attributes:
        n: Number of joint velocities (the first n entries of x).
        m: Number of task rows, and of slacks (the last m entries of x).
        P, c, l: The objective (:class:`Objective`).
        A, b: The hand task (:class:`Equalities`).
        lb, ub: The bounds (:class:`Bounds`).
        G, h, active: The collision dampers (:class:`Inequalities`), 3 K rows for K link-body
            pairs: rows k, K + k and 2 K + k are pair k's closest axis point, segment start and
            segment end.
    """

    n: int
    m: int
    P: Array
    c: Array
    l: Array
    A: Array
    b: Array
    lb: Array
    ub: Array
    G: Array
    h: Array
    active: NDArray[np.bool_]

    @classmethod
    def assemble(cls, objective: Objective, task: Equalities, bounds: Bounds, collisions: Inequalities) -> Problem:
        """The problem that holds the pieces' arrays (not copies: it follows their updates)."""
        m, nx = task.A.shape
        P, c, l = objective
        G, h, active = collisions
        return cls(nx - m, m, P, c, l, task.A, task.b, bounds.lb, bounds.ub, G, h, active)

    @property
    def size(self) -> int:
        """Length n + m of x."""
        return self.n + self.m

    def copy(self) -> Problem:
        """A copy that later periods do not overwrite."""
        return copy.deepcopy(self)

    def to_qpsolvers(self) -> qpsolvers.Problem:
        """The same QP as a ``qpsolvers.Problem``, with the active collision rows only (None if
        there is none)."""
        any_active = bool(np.any(self.active))
        G = self.G[self.active] if any_active else None
        h = self.h[self.active] if any_active else None
        import qpsolvers  # imported on use, as in solvers.qp.resolver

        return qpsolvers.Problem(self.P, self.c, G, h, self.A, self.b, self.lb, self.ub)
