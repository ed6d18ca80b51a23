"""AMSI as compiled code: the numpy ``amsi(mode="structural")`` of :mod:`redopt.manipulability`
for one configuration, in one call of C compiled from CasADi (``redopt.compiled``, cached per
machine).

The kernel computes the same quantities as the numpy code (frames, geometric point Jacobians,
``1M_i 1M_i^T = C_i - B_i G^-1 B_i^T``, the elementary symmetric polynomial of each point's rank,
their square roots) with the exact pseudo-inverse, the case of no damping. It also returns
``eps^2 trace(G^-1)`` (G = J J^T), an upper bound of ``eps^2 / l_min(G)``: where it is at most 1
the smallest singular value of J is at least ``eps`` (the numpy damping's ``DAMPING_EPS``), the
damping is inactive and the kernel's value is the numpy value up to round-off. Where the bound
exceeds 1, the numpy damping of the kernel's G decides: 0, the kernel's value stands; else (near
a singularity, a NaN) the caller uses the numpy code. The values agree to round-off, not bit for
bit (the order of the sums differs); tests/test_amsi_kernel.py checks 1e-12 on random
configurations of every preset.

Kernels are built once per robot object and, within a process, shared by robots of the same
kinematics (a preset built twice); chains longer than ``MAX_KERNEL_DOF`` joints stay numpy.
"""

from __future__ import annotations

import hashlib
import weakref
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from . import symbolic
from .compiled import FastFunction, compiler, fast

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["MAX_KERNEL_DOF", "amsi_expressions", "amsi_kernel", "robot_key"]

MAX_KERNEL_DOF = 12
"""Longest chain whose AMSI is compiled (a longer one keeps the numpy path: its C would be large)."""

_BY_ROBOT: weakref.WeakKeyDictionary[Robot, tuple[float, FastFunction | None]] = weakref.WeakKeyDictionary()
_BY_KEY: dict[str, FastFunction] = {}


def robot_key(robot: Robot) -> str:
    """A hash of what AMSI depends on: the chain, the avoidance points and ranks, the task rows."""
    c = robot.chain
    h = hashlib.sha256()
    for a in (c.base, c.axes, c.prismatic.astype(float), c.offsets, c.after):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(repr((c.dh, robot.task_rows, [(p.frame, p.rank) for p in robot.points])).encode())
    return h.hexdigest()[:16]


def _cross(u: Any, v: Any) -> Any:
    return ca.vertcat(u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _cholesky_inverse(G: Any) -> Any:
    """L^-1 (m x m, lower triangular) of the Cholesky factor of the symmetric G = L L^T."""
    m = G.shape[0]
    L = [[ca.SX(0) for _ in range(m)] for _ in range(m)]
    for j in range(m):
        s = G[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, m):
            s = G[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    inv = [[ca.SX(0) for _ in range(m)] for _ in range(m)]
    for j in range(m):  # forward substitution of the unit vectors
        inv[j][j] = 1.0 / L[j][j]
        for i in range(j + 1, m):
            s = ca.SX(0)
            for k in range(j, i):
                s = s + L[i][k] * inv[k][j]
            inv[i][j] = -s / L[i][i]
    return ca.vertcat(*[ca.horzcat(*row) for row in inv])


def _e_r(A: Any, rank: int) -> Any:
    """The numpy ``elementary_symmetric`` of one 3x3 symmetric A for one order."""
    if rank == 1:
        return A[0, 0] + A[1, 1] + A[2, 2]
    if rank == 2:
        tr = A[0, 0] + A[1, 1] + A[2, 2]
        return 0.5 * (tr * tr - ca.sumsqr(A))
    return ca.det(A)


def amsi_expressions(robot: Robot, q: Any, eps: float) -> tuple[Any, Any, Any]:
    """SX (AMSI without damping, ``eps^2 trace((J J^T)^-1)``, G = J J^T) of q (dof x 1 SX); see the
    module docstring. AMSI is exact where the second is at most 1 (or the damping of G is 0)."""
    chain, n = robot.chain, robot.dof
    T = symbolic.frames(robot, q)
    origins = [T[k][:3, 3] for k in range(n + 1)]
    axes = [ca.mtimes(T[k][:3, :3], ca.DM(chain.axes[k])) if not chain._about_z else T[k][:3, 2] for k in range(n)]

    def point_jacobian(frame: int) -> Any:
        p = origins[frame]
        cols = []
        for j in range(n):
            if j >= frame:
                cols.append(ca.SX.zeros(3, 1))
            elif chain.prismatic[j]:
                cols.append(axes[j])
            else:
                cols.append(_cross(axes[j], p - origins[j]))
        return ca.horzcat(*cols)

    linear = point_jacobian(n)
    rows = list(robot.task_rows)
    if max(rows) < 3:
        J = linear[rows, :]
    else:
        angular = ca.horzcat(*[ca.SX.zeros(3, 1) if chain.prismatic[j] else axes[j] for j in range(n)])
        J = ca.vertcat(linear, angular)[rows, :]
    G = ca.mtimes(J, J.T)
    Linv = _cholesky_inverse(G)
    bound = eps**2 * ca.sumsqr(Linv)  # eps^2 trace(G^-1) >= eps^2 / l_min(G)
    total = ca.SX(0)
    for p in robot.points:
        Ji = point_jacobian(p.frame)
        Y = ca.mtimes(Linv, ca.mtimes(J, Ji.T))  # L^-1 B_i^T
        A = ca.mtimes(Ji, Ji.T) - ca.mtimes(Y.T, Y)
        total = total + ca.sqrt(ca.fmax(_e_r(A, p.rank), 0.0))
    return total, bound, G


def amsi_kernel(robot: Robot, eps: float) -> FastFunction | None:
    """The compiled kernel q (dof,) -> (AMSI (1,), bound (1,), G (m, m)) of ``robot`` with the
    damping threshold ``eps`` of the bound [m/rad], or None when there is no compiler, the chain is
    longer than ``MAX_KERNEL_DOF`` or the robot has no avoidance point."""
    known = _BY_ROBOT.get(robot)
    if known is not None and known[0] == eps:
        return known[1]
    kernel: FastFunction | None = None
    if compiler() is not None and robot.dof <= MAX_KERNEL_DOF and robot.points:
        key = f"{robot_key(robot)}_{hashlib.sha256(repr(float(eps)).encode()).hexdigest()[:6]}"
        kernel = _BY_KEY.get(key)
        if kernel is None:
            q = ca.SX.sym("q", robot.dof)
            a, bound, G = amsi_expressions(robot, q, eps)
            f = ca.Function(f"amsi_kernel_{key}", [q], [a, bound, G], ["q"], ["amsi", "bound", "gram"])
            kernel = fast(f, label=f"the AMSI kernel of {robot.name}")
            if not kernel.compiled:
                kernel = None
            else:
                _BY_KEY[key] = kernel
    _BY_ROBOT[robot] = (eps, kernel)
    return kernel
