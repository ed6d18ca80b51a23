"""A serial kinematic chain: every joint is a fixed transform followed by a rotation about, or a
translation along, its own axis; fixed joints are folded into the transforms.

Frames. Frame 0 is joint 1's frame (the base transform from the world); frame k (k = 1..n) is
frame k-1 moved by joint k and carried by the fixed transform to joint k+1's frame (for k = n, to
the tip, the hand). So joint k turns about (or slides along) ``axes[k-1]`` expressed in frame k-1,
through frame k-1's origin, and frame k moves with joints 1..k only::

    F_0 = B,    F_k = F_{k-1} M_k(q_k + offset_k) C_k

A standard DH table is the case B = I, every axis z, C_k = Tz(d_k) Tx(a_k) Rx(alpha_k), and the
frames are then the DH frames (bit for bit the same arithmetic as a DH product). A URDF chain is
B = origin of joint 1, C_k = origin of joint k+1 (C_n = the fixed transforms to the tip): its
frame k is joint k+1's frame, whose origin is the joint's position. The URDF frame of the link
moved by joint k (the joint's child) is ``F_k C_k^-1``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .dh import DHTable, cross
from .errors import ShapeError, ValueRangeError

__all__ = ["Chain", "JOINT_KINDS", "MAX_JOINTS", "rpy_matrix", "transform"]

Array = NDArray[np.float64]

JOINT_KINDS = ("revolute", "prismatic")
MAX_JOINTS = 64
"""Most moving joints of a chain (files are untrusted: a chain of thousands would stall every step)."""
_Z = np.array([0.0, 0.0, 1.0])
_RIGID_TOL = 1e-9  # a fixed transform's rotation must be orthonormal to this


def rpy_matrix(rpy: Sequence[float]) -> Array:
    """Rotation matrix (3, 3) of roll, pitch, yaw [rad] about the fixed x, y, z axes (URDF's
    convention): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(x) for x in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> Array:
    """Homogeneous transform (4, 4) of a translation [m] and roll-pitch-yaw angles [rad] (URDF's origin)."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


_SNAP = 1e-14  # fixed-transform entries this close to 0 or +-1 are made exact (cos(pi/2) = 6e-17)


def _snapped(T: Any) -> Array:
    """T with entries within _SNAP of 0 or +-1 made exact: a sparse CasADi graph for URDF-style
    origins (rpy of pi/2), at a change below 1e-14. DH chains keep their entries as computed."""
    M = np.array(T, dtype=float)
    M[np.abs(M) < _SNAP] = 0.0
    ones = np.abs(np.abs(M) - 1.0) < _SNAP
    M[ones] = np.sign(M[ones])
    return M


def _rigid(T: Any, name: str) -> Array:
    M = np.array(T, dtype=float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ShapeError(f"{name}: expected a finite 4x4 homogeneous transform, got shape {M.shape}")
    R = M[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > _RIGID_TOL or np.linalg.det(R) < 0 or np.any(M[3] != (0, 0, 0, 1)):
        raise ValueRangeError(f"{name}: expected a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return M


@dataclass(frozen=True, eq=False)
class Chain:
    """The joints of a serial arm (see the module docstring for the frames).

    Attributes:
        base: B, the world -> joint 1 frame transform, (4, 4).
        axes: Each joint's unit axis in its own frame (frame k-1), (n, 3).
        prismatic: True for a prismatic joint (q in m), False for a revolute one (q in rad), (n,).
        offsets: Added to q before the motion [rad or m], (n,).
        after: C_k, the fixed transform from joint k's moved frame to joint k+1's frame (the last:
            to the tip), (n, 4, 4).
        joint_names: One name per joint.
        dh: The DH table the chain was built from, if any (the CasADi twin then uses its closed form).
    """

    base: Array
    axes: Array
    prismatic: NDArray[np.bool_]
    offsets: Array
    after: Array
    joint_names: tuple[str, ...]
    dh: DHTable | None = None

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if n == 0:
            raise ShapeError("joints: expected at least one moving joint, got none")
        if n > MAX_JOINTS:
            raise ShapeError(f"joints: expected at most {MAX_JOINTS} moving joints, got {n}")
        axes = np.array(self.axes, dtype=float).reshape(-1, 3) if np.size(self.axes) else np.zeros((0, 3))
        if axes.shape != (n, 3) or not np.all(np.isfinite(axes)):
            raise ShapeError(f"axes: expected {n} finite 3-vectors, got shape {np.shape(self.axes)}")
        norms = np.linalg.norm(axes, axis=1)
        if np.any(norms < 1e-9):
            bad = int(np.argmin(norms))
            raise ValueRangeError(f"axes[{bad}] ({self.joint_names[bad]}): expected a non-zero axis, got {axes[bad]}")
        fields = {
            "base": _rigid(self.base, "base"),
            "axes": axes / norms[:, None],
            "prismatic": np.array(self.prismatic, dtype=bool).reshape(n),
            "offsets": np.array(self.offsets, dtype=float).reshape(n),
            "after": np.stack([_rigid(C, f"after[{k}]") for k, C in enumerate(np.asarray(self.after, float))]),
        }
        if fields["after"].shape != (n, 4, 4):
            raise ShapeError(f"after: expected {n} transforms, got {len(fields['after'])}")
        for key, value in fields.items():
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "joint_names", tuple(str(x) for x in self.joint_names))

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_dh(cls, dh: DHTable) -> Chain:
        """The chain of a standard DH table (revolute joints about z; frames = DH frames)."""
        ca, sa = np.cos(dh.alpha), np.sin(dh.alpha)
        C = np.zeros((dh.dof, 4, 4))
        C[:, 0, 0] = 1.0
        C[:, 0, 3] = dh.a
        C[:, 1, 1], C[:, 1, 2] = ca, -sa
        C[:, 2, 1], C[:, 2, 2] = sa, ca
        C[:, 2, 3] = dh.d
        C[:, 3, 3] = 1.0
        return cls(
            base=np.eye(4),
            axes=np.tile(_Z, (dh.dof, 1)),
            prismatic=np.zeros(dh.dof, bool),
            offsets=np.asarray(dh.offset, float),
            after=C,
            joint_names=tuple(f"joint{k + 1}" for k in range(dh.dof)),
            dh=dh,
        )

    @classmethod
    def from_joints(
        cls,
        origins: Sequence[Any],
        axes: Sequence[Sequence[float]],
        kinds: Sequence[str] | None = None,
        tip: Any = None,
        names: Sequence[str] | None = None,
    ) -> Chain:
        """The chain of URDF-style joints: joint k's ``origins[k]`` (4, 4) is the transform from the
        previous joint's child frame (for joint 1: the world) to joint k's frame, ``axes[k]`` its axis
        in that frame, ``kinds[k]`` "revolute" (default) or "prismatic"; ``tip`` the transform from
        the last joint's child frame to the hand (identity by default)."""
        n = len(origins)
        kinds = list(kinds) if kinds is not None else ["revolute"] * n
        for k, kind in enumerate(kinds):
            if kind not in JOINT_KINDS:
                raise ValueRangeError(f"kinds[{k}]: expected one of {', '.join(JOINT_KINDS)}, got {kind!r}")
        if len(kinds) != n or len(axes) != n:
            raise ShapeError(f"origins, axes, kinds: expected as many entries each, got {n}, {len(axes)}, {len(kinds)}")
        if n == 0:
            raise ShapeError("origins: expected at least one moving joint, got none")
        after = [*(_snapped(o) for o in origins[1:]), np.eye(4) if tip is None else _snapped(tip)]
        return cls(
            base=_snapped(origins[0]),
            axes=np.asarray(axes, float),
            prismatic=np.array([k == "prismatic" for k in kinds]),
            offsets=np.zeros(n),
            after=np.stack(after),
            joint_names=tuple(names) if names is not None else tuple(f"joint{k + 1}" for k in range(n)),
        )

    # -- properties ---------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Number of moving joints."""
        return len(self.joint_names)

    @functools.cached_property
    def _about_z(self) -> bool:
        """Every joint revolute about z with B = I: the DH fast path."""
        return bool(
            not self.prismatic.any() and np.array_equal(self.axes, np.tile(_Z, (self.dof, 1))) and _is_eye(self.base)
        )

    def joint_origins(self) -> tuple[list[Array], Array]:
        """The URDF form: each joint's origin (its offset folded in) and the tip transform."""
        out = []
        for k in range(self.dof):
            O = (self.base if k == 0 else self.after[k - 1]) @ self.motion_matrix(k, self.offsets[k])
            out.append(O)
        return out, self.after[-1].copy()

    def motion_matrix(self, k: int, value: float) -> Array:
        """The transform (4, 4) of joint k (0-based) at position ``value`` [rad or m]."""
        M = np.eye(4)
        if self.prismatic[k]:
            M[:3, 3] = self.axes[k] * value
        else:
            M[:3, :3] = _rotations(self.axes[k : k + 1], np.array([value], float))[0]
        return M

    # -- numpy kinematics ---------------------------------------------------------------------
    def frames(self, q: Array) -> Array:
        """Transforms of frames 0..n, (..., n+1, 4, 4), for checked joint values q (..., n)."""
        theta = q + self.offsets
        if self._about_z:
            ct, st = np.cos(theta), np.sin(theta)
            M = np.zeros(theta.shape + (4, 4))
            M[..., 0, 0] = ct
            M[..., 0, 1] = -st
            M[..., 1, 0] = st
            M[..., 1, 1] = ct
            M[..., 2, 2] = 1.0
            M[..., 3, 3] = 1.0
        else:
            M = np.broadcast_to(np.eye(4), theta.shape + (4, 4)).copy()
            rev = ~self.prismatic
            if rev.any():
                M[..., rev, :3, :3] = _rotations(self.axes[rev], theta[..., rev])
            for j in np.flatnonzero(self.prismatic):
                M[..., j, :3, 3] = theta[..., j, None] * self.axes[j]
        A = M @ self.after
        first = A[..., 0, :, :] if _is_eye(self.base) else self.base @ A[..., 0, :, :]
        out = [np.broadcast_to(self.base, A.shape[:-3] + (4, 4)), first]
        for k in range(1, self.dof):
            out.append(out[-1] @ A[..., k, :, :])
        return np.stack(out, axis=-3)

    def world_axes(self, T: Array) -> Array:
        """Each joint's axis in the world, (..., n, 3), from the frames T (..., n+1, 4, 4)."""
        if self._about_z:
            return T[..., : self.dof, :3, 2]
        return np.einsum("...kij,kj->...ki", T[..., : self.dof, :3, :3], self.axes)

    def point_jacobians(self, T: Array, attach: Sequence[int] | NDArray[np.int_], points: Array) -> Array:
        """Position Jacobians (..., P, 3, n) of points (..., P, 3) [m] rigidly attached to frames
        ``attach`` (P,) (index k moves with joints 1..k), from the frames T.

        Column j is ``w_j x (p - o_j)`` for a revolute joint and ``w_j`` for a prismatic one (w_j,
        o_j: joint j's world axis and a point on it), zero for the joints after the point's frame.
        """
        n = self.dof
        w = self.world_axes(T)  # (..., n, 3)
        o = T[..., :n, :3, 3]
        cols = cross(w[..., None, :, :], points[..., :, None, :] - o[..., None, :, :])  # (..., P, n, 3)
        if self.prismatic.any():
            cols = np.where(self.prismatic[:, None], np.broadcast_to(w[..., None, :, :], cols.shape), cols)
        mask = np.arange(n)[None, :] < np.asarray(attach)[:, None]  # (P, n)
        cols = cols * mask[..., None]
        return np.swapaxes(cols, -1, -2)

    def angular_jacobian(self, T: Array) -> Array:
        """Angular velocity Jacobian (..., 3, n) [1/s per unit joint rate] of the tip (world axes)."""
        w = self.world_axes(T)
        if self.prismatic.any():
            w = w * ~self.prismatic[:, None]
        return np.swapaxes(w, -1, -2)


def _is_eye(T: Array) -> bool:
    return bool(np.array_equal(T, np.eye(4)))


def _rotations(axes: Array, theta: Array) -> Array:
    """Rotations (..., k, 3, 3) about unit ``axes`` (k, 3) by ``theta`` (..., k): R = c I + s K + (1 - c) a a^T."""
    c, s = np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]
    K = np.zeros((len(axes), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = axes[:, 2], -axes[:, 1], axes[:, 0]
    aa = axes[:, :, None] * axes[:, None, :]
    return c * np.eye(3) + s * K + (1.0 - c) * aa
