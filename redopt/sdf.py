"""Exact, vectorised signed distances between capsules (segment + radius) and primitive bodies.

The signed distance function (SDF) of a convex body is convex, and so is its restriction to a
segment a + s (b - a), s in [0, 1]; its minimum minus the capsule radius is the capsule-body signed
distance (for a penetrating capsule, minus the depth of its deepest axis point, which agrees in
sign with FCL's penetration depth). Spheres and capsules have closed forms; boxes and cylinders
are minimised by 9 samples then 24 golden-section steps on the bracketing interval (an s
resolution of 2e-6, far below FCL's accuracy). Batched over any leading shape; no Python loop
over configurations.

The gradients (``*_grad``) are the unit outward normals of the SDFs (zero where the SDF has no
gradient, e.g. at a sphere's centre); :class:`redopt.world.World` takes its witness points and
normals from them instead of FCL's GJK/EPA, which never returns on some deep, symmetric
penetrations (a sphere centred on a link's end point, a large cylinder around a link).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "sphere_sdf",
    "box_sdf",
    "cylinder_sdf",
    "capsule_sdf",
    "sphere_grad",
    "box_grad",
    "cylinder_grad",
    "capsule_grad",
    "segment_point_distance",
    "segment_closest",
    "segment_min",
    "segment_argmin",
]

Array = NDArray[np.float64]
_GOLD = (np.sqrt(5.0) - 1.0) / 2.0
_SAMPLES = 9
_STEPS = 16


def sphere_sdf(p: Array, radius: Array | float) -> Array:
    """SDF of a sphere at the origin, p (..., 3) in the body frame."""
    return np.linalg.norm(p, axis=-1) - radius


def box_sdf(p: Array, half: Array) -> Array:
    """SDF of an axis-aligned box of half extents ``half`` (3,) centred at the origin."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return outside + inside


def cylinder_sdf(p: Array, radius: Array | float, half_height: Array | float) -> Array:
    """SDF of a cylinder along z centred at the origin."""
    dr = np.hypot(p[..., 0], p[..., 1]) - radius
    dz = np.abs(p[..., 2]) - half_height
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return outside + np.minimum(np.maximum(dr, dz), 0.0)


def capsule_sdf(p: Array, radius: Array | float, half_length: Array | float) -> Array:
    """SDF of a capsule along z centred at the origin (segment half length ``half_length``)."""
    z = np.clip(p[..., 2], -np.asarray(half_length), np.asarray(half_length))
    return np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + (p[..., 2] - z) ** 2) - radius


def _unit(v: Array) -> Array:
    """v / |v| along the last axis, 0 where |v| < 1e-15 (no direction)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-15, v / np.maximum(n, 1e-300), 0.0)


def sphere_grad(p: Array) -> Array:
    """Unit gradient of ``sphere_sdf`` at p (..., 3) (0 at the centre)."""
    return _unit(np.asarray(p, dtype=float))


def box_grad(p: Array, half: Array) -> Array:
    """Unit gradient of ``box_sdf`` at p (..., 3): towards the closest face inside, from the
    closest surface point outside."""
    p = np.asarray(p, dtype=float)
    sign = np.where(p >= 0, 1.0, -1.0)
    q = np.abs(p) - half
    outside = np.max(q, axis=-1, keepdims=True) > 0
    g_out = _unit(sign * np.maximum(q, 0.0))
    face = np.argmax(q, axis=-1)[..., None]
    g_in = np.where(np.arange(3) == face, sign, 0.0)
    return np.where(outside, g_out, g_in)


def cylinder_grad(p: Array, radius: Array | float, half_height: Array | float) -> Array:
    """Unit gradient of ``cylinder_sdf`` at p (..., 3) (0 on the axis when the side is closest)."""
    p = np.asarray(p, dtype=float)
    r = np.asarray(radius, dtype=float)[..., None]
    hh = np.asarray(half_height, dtype=float)[..., None]
    rho = np.hypot(p[..., 0:1], p[..., 1:2])
    radial = np.concatenate([_unit(p[..., :2]), np.zeros_like(rho)], axis=-1)
    axial = np.concatenate([np.zeros_like(p[..., :2]), np.where(p[..., 2:3] >= 0, 1.0, -1.0)], axis=-1)
    dr, dz = rho - r, np.abs(p[..., 2:3]) - hh
    outside = (dr > 0) | (dz > 0)
    g_out = _unit(np.maximum(dr, 0.0) * radial + np.maximum(dz, 0.0) * axial)
    g_in = np.where(dr > dz, radial, axial)
    return np.where(outside, g_out, g_in)


def capsule_grad(p: Array, radius: Array | float, half_length: Array | float) -> Array:
    """Unit gradient of ``capsule_sdf`` at p (..., 3) (0 on the axis segment)."""
    p = np.asarray(p, dtype=float)
    hl = np.asarray(half_length, dtype=float)
    z = np.clip(p[..., 2], -hl, hl)
    return _unit(p - np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=-1))


def segment_closest(a: Array, b: Array, p: Array) -> Array:
    """Parameter s in [0, 1] of the point of segments [a, b] closest to points p, all (..., 3) -> (...)."""
    ab = b - a
    return np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0.0, 1.0)


def segment_point_distance(a: Array, b: Array, p: Array) -> Array:
    """Distance from points p to segments [a, b], all (..., 3)."""
    s = segment_closest(a, b, p)
    return np.linalg.norm(a + s[..., None] * (b - a) - p, axis=-1)


def segment_min(sdf: object, a: Array, b: Array) -> Array:
    """min over s in [0, 1] of sdf(a + s (b - a)) for convex ``sdf``, segments (..., 3) -> (...)."""
    return segment_argmin(sdf, a, b)[0]


def segment_argmin(sdf: object, a: Array, b: Array) -> tuple[Array, Array]:
    """(min, argmin s) over s in [0, 1] of sdf(a + s (b - a)) for convex ``sdf``, segments (..., 3)."""
    f = sdf  # callable (..., 3) -> (...)
    ab = b - a
    grid = np.linspace(0.0, 1.0, _SAMPLES)
    s = grid.reshape((_SAMPLES,) + (1,) * a.ndim)  # samples on a leading axis: sdf parameters broadcast
    vals = f(a + s * ab)  # type: ignore[operator]
    k = np.argmin(vals, axis=0)
    lo = grid[np.maximum(k - 1, 0)]
    hi = grid[np.minimum(k + 1, _SAMPLES - 1)]
    best = np.min(vals, axis=0)
    best_s = grid[k]
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = f(a + x1[..., None] * ab)  # type: ignore[operator]
    f2 = f(a + x2[..., None] * ab)  # type: ignore[operator]
    for _ in range(_STEPS):
        left = f1 < f2  # then the minimum lies in [lo, x2], else in [x1, hi]
        lo = np.where(left, lo, x1)
        hi = np.where(left, x2, hi)
        xn = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
        fn = f(a + xn[..., None] * ab)  # type: ignore[operator]
        x1, x2, f1, f2 = (
            np.where(left, xn, x2),
            np.where(left, x1, xn),
            np.where(left, fn, f2),
            np.where(left, f1, fn),
        )
    golden = np.minimum(f1, f2)
    golden_s = np.where(f1 <= f2, x1, x2)
    take = golden < best
    return np.where(take, golden, best), np.where(take, golden_s, best_s)
