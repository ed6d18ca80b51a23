"""Batched forward kinematics and position Jacobians from a standard DH table.

Every function accepts joint angles q of shape (dof,) or (..., dof) [rad] and returns arrays with
the same leading dimensions; the only Python loop runs over the joints, never over the batch.

Standard DH (Craig's "distal" convention as in Spong): the transform of link k is
``A_k = Rz(q_k + offset_k) Tz(d_k) Tx(a_k) Rx(alpha_k)`` and frame k is ``A_1 ... A_k``; frame 0 is
the base. Joint k rotates about the z axis of frame k-1, so a point rigidly attached to frame k is
moved by joints 1..k only.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .checks import as_vector
from .errors import ShapeError

__all__ = ["DHTable", "frames", "point_jacobians", "cross"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DHTable:
    """Standard DH parameters of a chain of revolute joints.

    Attributes:
        d: Offsets along the previous z axis [m], one per joint.
        a: Lengths along the new x axis [m], one per joint.
        alpha: Twists about the new x axis [rad], one per joint.
        offset: Joint angle offsets added to q [rad], one per joint (zeros by default).
    """

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    offset: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.d)
        if n == 0:
            raise ShapeError("DHTable.d: expected at least one joint, got an empty table")
        offset = self.offset if len(self.offset) else (0.0,) * n
        for field in ("a", "alpha"):
            if len(getattr(self, field)) != n:
                raise ShapeError(
                    f"DHTable.{field}: expected {n} entries (as many as DHTable.d), got {len(getattr(self, field))}"
                )
        if len(offset) != n:
            raise ShapeError(f"DHTable.offset: expected {n} entries or none, got {len(offset)}")
        for field, values in (("d", self.d), ("a", self.a), ("alpha", self.alpha), ("offset", offset)):
            object.__setattr__(self, field, tuple(as_vector(values, n, f"DHTable.{field}").tolist()))

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.d)


def frames(dh: DHTable, q: Array) -> Array:
    """Homogeneous transforms of the base and of every DH frame, shape (..., dof+1, 4, 4).

    ``q`` must already be a checked float array of shape (..., dof) [rad].
    """
    theta = q + np.asarray(dh.offset)
    ct, st = np.cos(theta), np.sin(theta)
    Rz = np.zeros(theta.shape + (4, 4))
    Rz[..., 0, 0] = ct
    Rz[..., 0, 1] = -st
    Rz[..., 1, 0] = st
    Rz[..., 1, 1] = ct
    Rz[..., 2, 2] = 1.0
    Rz[..., 3, 3] = 1.0
    A = Rz @ _fixed_parts(dh)  # A_k = Rz(theta_k) Tz(d_k) Tx(a_k) Rx(alpha_k)
    out = [np.broadcast_to(np.eye(4), A.shape[:-3] + (4, 4)), A[..., 0, :, :]]
    for k in range(1, dh.dof):
        out.append(out[-1] @ A[..., k, :, :])
    return np.stack(out, axis=-3)


@functools.cache
def _fixed_parts(dh: DHTable) -> Array:
    """The joint-independent factors Tz(d) Tx(a) Rx(alpha) of every link, shape (dof, 4, 4)."""
    ca, sa = np.cos(dh.alpha), np.sin(dh.alpha)
    C = np.zeros((dh.dof, 4, 4))
    C[:, 0, 0] = 1.0
    C[:, 0, 3] = dh.a
    C[:, 1, 1], C[:, 1, 2] = ca, -sa
    C[:, 2, 1], C[:, 2, 2] = sa, ca
    C[:, 2, 3] = dh.d
    C[:, 3, 3] = 1.0
    C.setflags(write=False)
    return C


def cross(u: Array, v: Array) -> Array:
    """Cross product over the last axis (size 3), broadcasting; cheaper than np.cross for small arrays."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack((u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0), axis=-1)


def point_jacobians(T: Array, attach: Sequence[int] | NDArray[np.int_], points: Array) -> Array:
    """Position Jacobians of points rigidly attached to DH frames, shape (..., P, 3, dof).

    Args:
        T: Frames from :func:`frames`, shape (..., dof+1, 4, 4).
        attach: For each of the P points, the index k of the frame it moves with (0 = base).
        points: Positions of the points in the base frame [m], shape (..., P, 3).

    Column j of point p is ``z_j x (p - o_j)`` for j < k_p and zero otherwise [m/rad].
    """
    n = T.shape[-3] - 1
    z = T[..., :n, :3, 2]  # (..., n, 3): axis of joint j+1
    o = T[..., :n, :3, 3]
    cols = cross(z[..., None, :, :], points[..., :, None, :] - o[..., None, :, :])  # (..., P, n, 3)
    mask = np.arange(n)[None, :] < np.asarray(attach)[:, None]  # (P, n)
    cols = cols * mask[..., None]
    return np.swapaxes(cols, -1, -2)
