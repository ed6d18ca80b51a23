"""The standard DH table (one way to build a :class:`redopt.chain.Chain`) and the small vector
helpers of the kinematics.

Standard DH (Craig's "distal" convention as in Spong): the transform of link k is
``A_k = Rz(q_k + offset_k) Tz(d_k) Tx(a_k) Rx(alpha_k)`` and frame k is ``A_1 ... A_k``; frame 0 is
the base. Joint k rotates about the z axis of frame k-1, so a point rigidly attached to frame k is
moved by joints 1..k only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .checks import as_vector
from .errors import ShapeError

__all__ = ["DHTable", "cross"]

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


def cross(u: Array, v: Array) -> Array:
    """Cross product over the last axis (size 3), broadcasting; cheaper than np.cross for small arrays."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack((u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0), axis=-1)
