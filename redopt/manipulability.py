"""Hand manipulability, damped pseudo-inverse, null-space projector, first avoidance matrices,
avoidance ellipsoid volumes and AMSI (paper Eqs. 1, 4, 6, 14; docs/method.md section 3).

All functions are batched: q of shape (dof,) or (..., dof) [rad] gives results with the same
leading dimensions.

Damping. ``damped_pinv`` is ``J^T (J J^T + lambda^2 I)^-1`` with the variable damping of
Nakamura and Hanafusa / Maciejewski: ``lambda^2 = lambda_max^2 (1 - (s_min / eps)^2)`` when the
smallest singular value ``s_min`` of J is below ``eps`` and ``lambda = 0`` otherwise. Away from
singularities (``s_min >= eps``, which holds on almost all of the PA10's workspace for the defaults)
it is the exact Moore-Penrose inverse and the projector ``N = I - J^+ J`` is exactly symmetric,
idempotent and annihilated by J; near a singularity it stays bounded (joint speeds stay finite)
at the price of a hand error of order ``lambda^2 / s_min``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from .errors import UnknownNameError

if TYPE_CHECKING:
    from .robot import Robot

__all__ = [
    "DAMPING_EPS",
    "DAMPING_MAX",
    "VOLUME_MODES",
    "damped_pinv",
    "nullspace_projector",
    "omega",
    "avoidance_matrices",
    "avoidance_volumes",
    "amsi",
    "volumes_from_matrices",
    "elementary_symmetric",
    "damping",
    "avoidance_grams",
]

Array = NDArray[np.float64]
VolumeMode = Literal["structural", "nonzero_sv", "full_m"]
VOLUME_MODES: tuple[str, ...] = ("structural", "nonzero_sv", "full_m")

DAMPING_EPS = 0.02
"""Singular value [m/rad] below which the pseudo-inverse is damped."""
DAMPING_MAX = 0.02
"""Damping factor lambda_max [m/rad] reached at an exact singularity."""
NONZERO_TOL = 1e-9
"""Singular values [m/rad] above this count as nonzero in mode ``nonzero_sv``."""


def damping(G: Array, eps: float = DAMPING_EPS, lambda_max: float = DAMPING_MAX) -> Array:
    """lambda^2 (...) of the variable damping for Gram matrices G = J J^T (..., m, m).

    For m = 3, l_min >= det(G) / (tr(G) / 2)^2 proves s_min >= eps without an eigen-decomposition
    (l_2 l_3 <= (tr / 2)^2); only the configurations the bound cannot clear get ``eigvalsh``.
    """
    m = G.shape[-1]
    if G.shape == (3, 3):  # one Gram matrix: the same bound in scalar arithmetic (no numpy calls)
        (a, b, c), (_, e, f), (_, _, i) = G.tolist()
        det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
        if det >= eps**2 * ((a + e + i) / 2) ** 2:
            return np.zeros(())
    lam2 = np.zeros(G.shape[:-2])
    if m == 3:
        tr = np.trace(G, axis1=-2, axis2=-1)
        near = np.linalg.det(G) < eps**2 * (tr / 2) ** 2
    else:
        near = np.ones(G.shape[:-2], dtype=bool)
    if np.any(near):
        s2_min = np.maximum(np.linalg.eigvalsh(G[near])[..., 0], 0.0)
        lam2[near] = np.where(s2_min < eps**2, lambda_max**2 * (1.0 - s2_min / eps**2), 0.0)
    return lam2


def damped_pinv(J: Array, eps: float = DAMPING_EPS, lambda_max: float = DAMPING_MAX) -> Array:
    """Variable-damping pseudo-inverse of J (..., m, n), shape (..., n, m); see the module docstring."""
    G = J @ np.swapaxes(J, -1, -2)
    lam2 = damping(G, eps, lambda_max)
    if lam2.ndim == 0:  # one matrix: skip the identity when undamped (the common case)
        if lam2:
            G[np.diag_indices(G.shape[-1])] += lam2
        return np.asarray(np.linalg.solve(G, J).T, dtype=float)
    Gd = G + lam2[..., None, None] * np.eye(G.shape[-1])
    return np.swapaxes(np.linalg.solve(Gd, J), -1, -2)


def avoidance_grams(J_task: Array, J_points: Array, eps: float = DAMPING_EPS, lambda_max: float = DAMPING_MAX) -> Array:
    """``1M_i 1M_i^T`` (..., P, 3, 3) from the task Jacobian (..., m, n) and point Jacobians (..., P, 3, n).

    With N = I - J^T G_d^-1 J (G = J J^T, G_d = G + lambda^2 I), B_i = J_i J^T, C_i = J_i J_i^T and
    X_i = G_d^-1 B_i^T: ``J_i N N^T J_i^T = C_i - B_i X_i - lambda^2 X_i^T X_i`` (no n x n projector).
    """
    G = J_task @ np.swapaxes(J_task, -1, -2)
    lam2 = damping(G, eps, lambda_max)
    Gd = G + lam2[..., None, None] * np.eye(G.shape[-1])
    Jp_t = np.swapaxes(J_points, -1, -2)  # (..., P, n, 3)
    Bt = J_task[..., None, :, :] @ Jp_t  # B_i^T (..., P, m, 3)
    X = np.linalg.solve(Gd[..., None, :, :], Bt)
    A = J_points @ Jp_t - np.swapaxes(Bt, -1, -2) @ X
    if np.any(lam2):
        A = A - lam2[..., None, None, None] * (np.swapaxes(X, -1, -2) @ X)
    return A


def nullspace_projector(J: Array, eps: float = DAMPING_EPS, lambda_max: float = DAMPING_MAX) -> Array:
    """``N = I - J^+ J`` (..., n, n) with the damped pseudo-inverse (Eq. 1)."""
    n = J.shape[-1]
    return np.eye(n) - damped_pinv(J, eps, lambda_max) @ J


def omega(robot: Robot, q: Any) -> Array:
    """Hand manipulability ``sqrt(det(J_n J_n^T))`` (Eq. 14) [m^m/rad^m], shape (...)."""
    J = robot.task_jacobian(q)
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0))


def avoidance_matrices(robot: Robot, q: Any) -> Array:
    """First avoidance matrices ``1M_i = J_i (I - J_n^+ J_n)`` (Eq. 4), shape (..., P, 3, dof)."""
    J_hand, J_points = robot.hand_and_point_jacobians(q)
    N = nullspace_projector(J_hand)
    return J_points @ N[..., None, :, :]


def elementary_symmetric(A: Array, r: Array) -> Array:
    """r-th elementary symmetric polynomial of the eigenvalues of symmetric 3x3 matrices A (..., P, 3, 3).

    ``r`` has shape (P,) with entries 0..3: e_0 = 1, e_1 = tr A, e_2 = (tr(A)^2 - |A|_F^2) / 2,
    e_3 = det A. For A = M M^T of rank r this is the squared product of M's nonzero singular values.
    Only the orders present in ``r`` are computed.
    """
    r = np.asarray(r)
    tr = np.trace(A, axis1=-2, axis2=-1)
    orders = set(r.tolist())
    if len(orders) == 1:  # one rank for every point (the PA10: 2, 2): no masking
        return _e_r(A, tr, orders.pop())
    out = np.ones_like(tr)
    for order in sorted(orders):
        out = np.where(r == order, _e_r(A, tr, order), out)
    return out


def _e_r(A: Array, tr: Array, order: int) -> Array:
    if order == 0:
        return np.ones_like(tr)
    if order == 1:
        return tr
    if order == 2:
        return 0.5 * (tr * tr - np.sum(A * A, axis=(-2, -1)))
    return np.linalg.det(A)


def volumes_from_matrices(M: Array, ranks: Array, mode: str = "structural", task_dim: int = 3) -> Array:
    """Ellipsoid volumes (no ball constant) of avoidance matrices M (..., P, 3, n), shape (..., P).

    Modes (docs/method.md section 3):
      ``structural``: product of the first r_i singular values, r_i the point's structural rank,
        computed as ``sqrt(e_r(M M^T))`` (smooth, no SVD);
      ``nonzero_sv``: product of the singular values above NONZERO_TOL (discontinuous where a
        singular value vanishes);
      ``full_m``: product of the first ``task_dim`` singular values (zero for a partial ellipsoid).
    """
    if mode == "structural":
        A = M @ np.swapaxes(M, -1, -2)
        return np.sqrt(np.maximum(elementary_symmetric(A, ranks), 0.0))
    return _svd_volumes(M, mode, task_dim)


def _svd_volumes(M: Array, mode: str, task_dim: int) -> Array:
    if mode not in VOLUME_MODES:
        raise UnknownNameError(f"mode: unknown volume mode {mode!r}; valid modes: {', '.join(VOLUME_MODES)}")
    s = np.linalg.svd(M, compute_uv=False)
    if mode == "nonzero_sv":
        return np.prod(np.where(s > NONZERO_TOL, s, 1.0), axis=-1)
    return np.prod(s[..., :task_dim], axis=-1)


def avoidance_volumes(robot: Robot, q: Any, mode: VolumeMode | str = "structural") -> Array:
    """Avoidance manipulability ellipsoid volume w_i of each avoidance point, shape (..., P)."""
    if mode != "structural":
        return volumes_from_matrices(avoidance_matrices(robot, q), robot.ranks, mode, len(robot.task_rows))
    J_hand, J_points = robot.hand_and_point_jacobians(q)
    A = avoidance_grams(J_hand, J_points)
    return np.sqrt(np.maximum(elementary_symmetric(A, robot.ranks), 0.0))


def amsi(robot: Robot, q: Any, mode: VolumeMode | str = "structural", kernel: bool = True) -> Array:
    """Avoidance Manipulability Shape Index: the sum of the avoidance volumes, shape (...).

    One configuration (dof,) in mode ``structural`` runs the compiled kernel of
    :mod:`redopt.amsi_kernel` (the same value to round-off) where the damping is inactive and a C
    compiler exists; ``kernel=False``, batches and the other cases run the numpy code."""
    if kernel and mode == "structural":
        value = _compiled_amsi(robot, q)
        if value is not None:
            return value
    return avoidance_volumes(robot, q, mode).sum(axis=-1)


def _compiled_amsi(robot: Robot, q: Any) -> Any:
    """AMSI of one configuration by the compiled kernel, or None where the numpy code must run."""
    arr = np.asarray(q, dtype=float)
    if arr.shape != (robot.dof,):
        return None
    from .amsi_kernel import amsi_kernel

    f = amsi_kernel(robot, DAMPING_EPS)
    if f is None:
        return None
    value, bound, G = f(arr)
    a = float(value[0])
    if not math.isfinite(a):
        return None
    if bound[0] <= 1.0 or (math.isfinite(bound[0]) and not damping(G.copy())):  # the damping is inactive
        return np.float64(a)
    return None
