"""Hand orientation targets of a pose task and the orientation error.

An :class:`OrientationPath` gives the target rotation along the hand path's parameter s in
[0, 1]: constant, or rotations at chosen s values joined by slerp (the shortest rotation between
neighbours, at a constant angular velocity within each piece). Rotations are world-aligned
matrices; angular velocities are world-frame vectors [rad per unit s, or rad/s once timed].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .chain import rpy_matrix
from .errors import ShapeError, ValueRangeError

__all__ = ["OrientationPath", "orientation_error", "rotation_angle"]

Array = NDArray[np.float64]


def orientation_error(R_target: Array, R: Array) -> Array:
    """The rotation vector (..., 3) [rad] of ``R_target R^T``: the world-frame rotation that turns R
    onto the target (its norm is the angle between them, in [0, pi])."""
    E = np.asarray(R_target) @ np.swapaxes(np.asarray(R), -1, -2)
    if E.shape == (3, 3):  # one pair (the law's, at every RK4 stage): scalar arithmetic, no scipy objects
        return _rotvec(E)
    from scipy.spatial.transform import Rotation  # on first use: scipy.spatial is slow to import

    flat = E.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(E.shape[:-2] + (3,))


def _rotvec(E: Array) -> Array:
    """The rotation vector (3,) of one rotation matrix: its unit quaternion by Shepperd's method
    (the largest of 1 + trace and the diagonal's pivots, as scipy's ``from_matrix``), w >= 0, then
    angle 2 atan2(|v|, w) along v (a series for small angles)."""
    (a, b, c), (d, e, f), (g, h, i) = E.tolist()
    tr = a + e + i
    pivot = max(tr, a, e, i)
    if pivot == tr:
        w, x, y, z = 1.0 + tr, h - f, c - g, d - b
    elif pivot == a:
        w, x, y, z = h - f, 1.0 + a - e - i, b + d, c + g
    elif pivot == e:
        w, x, y, z = c - g, b + d, 1.0 - a + e - i, f + h
    else:
        w, x, y, z = d - b, c + g, f + h, 1.0 - a - e + i
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0:
        norm = -norm
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    s = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(s, w)
    scale = angle / s if angle > 1e-3 else 2.0 + angle * angle / 12.0 + 7.0 * angle**4 / 2880.0
    return np.array((scale * x, scale * y, scale * z))


def rotation_angle(R_target: Array, R: Array) -> Array:
    """The angle (...) [rad] between rotations, in [0, pi]."""
    return np.linalg.norm(orientation_error(R_target, R), axis=-1)


@dataclass(frozen=True, eq=False)
class OrientationPath:
    """Target rotations at path parameters ``s`` (K,), 0 = s_0 < ... < s_K-1 = 1, slerped between.

    Attributes:
        s: Path parameters of the key rotations, (K,); one key (K = 1) is a constant target.
        rotations: The key rotations, (K, 3, 3).
    """

    s: Array
    rotations: Array
    _rates: Array = field(init=False, repr=False)  # world angular velocity per unit s of each piece, (K-1, 3)

    def __post_init__(self) -> None:
        s = np.array(self.s, dtype=float).reshape(-1)
        R = np.array(self.rotations, dtype=float).reshape(-1, 3, 3) if np.size(self.rotations) else np.zeros((0, 3, 3))
        if len(s) == 0 or len(R) != len(s):
            raise ShapeError(f"orientations: expected as many rotations as path parameters, got {len(R)} and {len(s)}")
        if len(s) > 1 and not (s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) > 0)):
            raise ValueRangeError(f"orientation_s: expected increasing values from 0 to 1, got {s.tolist()}")
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max() if len(R) else 0.0
        if not np.all(np.isfinite(R)) or err > 1e-6 or np.any(np.linalg.det(R) < 0):
            raise ValueRangeError("orientations: expected rotation matrices")
        from scipy.spatial.transform import Rotation  # on first use: scipy.spatial is slow to import

        rot = Rotation.from_matrix(R)
        R = rot.as_matrix()  # re-orthonormalised
        rates = np.zeros((max(len(s) - 1, 1), 3))
        if len(s) > 1:
            rates = (rot[1:] * rot[:-1].inv()).as_rotvec() / np.diff(s)[:, None]
        for name, value in (("s", s), ("rotations", R), ("_rates", rates)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def constant(cls, R: Any) -> OrientationPath:
        """A constant target rotation (3, 3)."""
        return cls(np.zeros(1), np.asarray(R, float)[None])

    @classmethod
    def from_rpy_deg(cls, rpy_deg: Sequence[Sequence[float]], s: Sequence[float] | None = None) -> OrientationPath:
        """Key rotations from roll-pitch-yaw angles [deg] (URDF's convention, fixed axes x, y, z), at
        path parameters ``s`` (default evenly spaced over [0, 1])."""
        keys = np.asarray(rpy_deg, float).reshape(-1, 3)
        ss = np.linspace(0.0, 1.0, len(keys)) if s is None else np.asarray(s, float)
        if len(keys) == 1 and s is None:
            ss = np.zeros(1)
        return cls(ss, np.stack([rpy_matrix(np.deg2rad(k)) for k in keys]))

    def _piece(self, s: Array) -> tuple[NDArray[np.int_], Array]:
        s = np.clip(np.asarray(s, float), 0.0, 1.0)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, max(len(self.s) - 2, 0))
        return i, s - self.s[i]

    def rotation(self, s: Any) -> Array:
        """The target rotation (..., 3, 3) at path parameters s (...)."""
        s = np.asarray(s, float)
        if len(self.s) == 1:
            return np.broadcast_to(self.rotations[0], s.shape + (3, 3)).copy()
        from scipy.spatial.transform import Rotation

        i, ds = self._piece(s)
        step = Rotation.from_rotvec((self._rates[i] * ds[..., None]).reshape(-1, 3)).as_matrix()
        return step.reshape(s.shape + (3, 3)) @ self.rotations[i]

    def rate(self, s: Any) -> Array:
        """dR/ds as a world angular velocity (..., 3) [rad per unit s] (constant within each piece)."""
        s = np.asarray(s, float)
        if len(self.s) == 1:
            return np.zeros(s.shape + (3,))
        return self._rates[self._piece(s)[0]]
