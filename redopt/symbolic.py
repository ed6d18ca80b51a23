"""CasADi-symbolic twin of the kinematics and of AMSI, built from the same DH table as the numpy
code (for receding-horizon resolvers). Works with ``casadi.SX`` or ``casadi.MX`` column vectors.

AMSI here is the smooth closed form ``w_i = sqrt(e_r(1M_i 1M_i^T))`` with r the point's structural
rank (docs/method.md section 3) and the exact pseudo-inverse ``J^T (J J^T)^-1``: no SVD, so CasADi can
differentiate it. It equals the numpy ``amsi(mode="structural")`` wherever the numpy damping is
inactive (smallest singular value of J_n above ``DAMPING_EPS``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from .chain import Chain
    from .robot import Robot

__all__ = [
    "frames",
    "hand_position",
    "hand_rotation",
    "point_positions",
    "hand_jacobian",
    "task_jacobian",
    "angular_jacobian",
    "point_jacobians",
    "amsi",
    "omega",
]

Sym = Any  # casadi.SX or casadi.MX


def frames(robot: Robot, q: Sym) -> list[Sym]:
    """4x4 transforms of the chain's frames 0..dof (the twin of ``Chain.frames``)."""
    chain = robot.chain
    if chain.dh is None:
        return _chain_frames(chain, q)
    dh = chain.dh
    T = ca.SX.eye(4) if isinstance(q, ca.SX) else ca.MX.eye(4)
    out = [T]
    for k in range(dh.dof):
        th = q[k] + dh.offset[k]
        ct, st = ca.cos(th), ca.sin(th)
        ca_, sa = float(np.cos(dh.alpha[k])), float(np.sin(dh.alpha[k]))
        A = ca.vertcat(
            ca.horzcat(ct, -st * ca_, st * sa, dh.a[k] * ct),
            ca.horzcat(st, ct * ca_, -ct * sa, dh.a[k] * st),
            ca.horzcat(0, sa, ca_, dh.d[k]),
            ca.horzcat(0, 0, 0, 1),
        )
        T = ca.mtimes(T, A)
        out.append(T)
    return out


def _chain_frames(chain: Chain, q: Sym) -> list[Sym]:
    """F_0 = B, F_k = F_{k-1} M_k(q_k + offset_k) C_k (see :mod:`redopt.chain`)."""
    T = type(q)(ca.DM(chain.base))
    out = [T]
    for k in range(chain.dof):
        x = q[k] + float(chain.offsets[k])
        a = [float(v) for v in chain.axes[k]]
        M = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
        if chain.prismatic[k]:
            for i in range(3):
                M[i][3] = a[i] * x if a[i] else 0.0
        else:
            c, s = ca.cos(x), ca.sin(x)
            K = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
            for i in range(3):
                for j in range(3):
                    term = c if i == j else 0.0
                    if K[i][j]:
                        term = term + K[i][j] * s
                    if a[i] * a[j]:
                        term = term + a[i] * a[j] * (1 - c)
                    M[i][j] = term
        T = ca.mtimes(ca.mtimes(T, ca.vertcat(*[ca.horzcat(*row) for row in M])), ca.DM(chain.after[k]))
        out.append(T)
    return out


def task_jacobian(robot: Robot, q: Sym, rows: Sequence[int] | None = None, T: list[Sym] | None = None) -> Sym:
    """The task rows (or ``rows``) of the 6-row hand Jacobian (m x dof): linear rows by algorithmic
    differentiation, angular rows the joints' world axes (zero for prismatic joints). ``T``: the
    frames of q (:func:`frames`) when the caller has them."""
    rows = list(robot.task_rows if rows is None else rows)
    T = frames(robot, q) if T is None else T
    linear = ca.jacobian(T[-1][:3, 3], q)
    if max(rows) < 3:
        return linear[rows, :]
    return ca.vertcat(linear, angular_jacobian(robot, T, q))[rows, :]


def angular_jacobian(robot: Robot, T: list[Sym], q: Sym) -> Sym:
    """The angular rows (3 x dof) of the hand Jacobian from the frames T of q: each revolute
    joint's world axis, zero for a prismatic joint (the twin of ``Chain.angular_jacobian``)."""
    cols = []
    for k in range(robot.dof):
        axis = ca.mtimes(T[k][:3, :3], ca.DM(robot.chain.axes[k]))
        cols.append(type(q).zeros(3, 1) if robot.chain.prismatic[k] else axis)
    return ca.horzcat(*cols)


def link_ends(robot: Robot, T: list[Sym]) -> list[tuple[Sym, Sym]]:
    """World end points (3x1 each) of every link capsule from the frames T (the twin of ``Robot.link_ends``)."""
    out = []
    for link in robot.links:
        ends = []
        for frame, p in zip((link.start, link.end), link.points, strict=True):
            o = T[frame][:3, 3]
            ends.append(o + ca.mtimes(T[frame][:3, :3], ca.DM(p)) if any(p) else o)
        out.append((ends[0], ends[1]))
    return out


def hand_position(robot: Robot, q: Sym) -> Sym:
    """Hand position (3x1) [m]."""
    return frames(robot, q)[-1][:3, 3]


def hand_rotation(robot: Robot, q: Sym) -> Sym:
    """Hand rotation (3x3), world-aligned (the rotation of ``Robot.hand_pose``)."""
    return frames(robot, q)[-1][:3, :3]


def point_positions(robot: Robot, q: Sym) -> list[Sym]:
    """Avoidance point positions, one 3x1 per point [m]."""
    T = frames(robot, q)
    return [T[p.frame][:3, 3] for p in robot.points]


def hand_jacobian(robot: Robot, q: Sym) -> Sym:
    """Hand position Jacobian (3 x dof) [m/rad], by CasADi's algorithmic differentiation."""
    return ca.jacobian(hand_position(robot, q), q)


def point_jacobians(robot: Robot, q: Sym) -> list[Sym]:
    """Avoidance point Jacobians, one 3 x dof per point [m/rad]."""
    return [ca.jacobian(p, q) for p in point_positions(robot, q)]


def omega(robot: Robot, q: Sym, sqrt_eps: float = 0.0) -> Sym:
    """Hand manipulability sqrt(det(J_n J_n^T) + sqrt_eps^2) (Eq. 14); ``sqrt_eps`` keeps the
    gradient finite at a singularity (0 = exact)."""
    J = task_jacobian(robot, q)
    return ca.sqrt(ca.det(ca.mtimes(J, J.T)) + sqrt_eps**2)


def _elementary_symmetric(A: Sym, r: int) -> Sym:
    if r == 0:
        return 1.0
    if r == 1:
        return ca.trace(A)
    if r == 2:
        return 0.5 * (ca.trace(A) ** 2 - ca.trace(ca.mtimes(A, A)))
    return ca.det(A)


def amsi(robot: Robot, q: Sym, sqrt_eps: float = 0.0, damping2: Sym | float = 0.0) -> Sym:
    """Smooth AMSI: sum of sqrt(e_r(M M^T) + sqrt_eps^2) over avoidance points.

    ``sqrt_eps`` [m^r/rad^r] keeps the gradient finite where a volume vanishes (0 = exact).
    ``damping2`` is lambda^2 of the pseudo-inverse J^T (J J^T + lambda^2 I)^-1 (a number or a
    symbol): pass the numpy damping (``manipulability.damping``) to match ``redopt.amsi`` exactly,
    singularities included.
    """
    J = task_jacobian(robot, q)
    m = len(robot.task_rows)
    N = ca.SX.eye(robot.dof) if isinstance(q, ca.SX) else ca.MX.eye(robot.dof)
    N = N - ca.mtimes(J.T, ca.solve(ca.mtimes(J, J.T) + damping2 * ca.DM.eye(m), J))
    total = 0
    for p, Ji in zip(robot.points, point_jacobians(robot, q), strict=True):
        M = ca.mtimes(Ji, N)
        total = total + ca.sqrt(_elementary_symmetric(ca.mtimes(M, M.T), p.rank) + sqrt_eps**2)
    return total
