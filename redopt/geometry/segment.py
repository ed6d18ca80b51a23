"""Minimising a convex SDF along a segment: the capsule-body distance.

The SDF of a convex body is convex, and so is its restriction to a segment a + s (b - a),
s in [0, 1]; its minimum minus the capsule radius is the capsule-body signed distance (for a
penetrating capsule, minus the depth of its deepest axis point, which agrees in sign with FCL's
penetration depth). :func:`segment_argmin` takes 9 samples, then 16 golden-section steps on the
bracketing interval (an s resolution of about 1e-4 of the segment; the distance error, second
order at a smooth minimum, is far below FCL's). :func:`segment_argmin_symbolic` is its CasADi twin
(same samples, bracket, steps and ties), so that the compiled kernel gives the numbers of the numpy
backend. Batched over any leading shape.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "segment_closest",
    "segment_point_distance",
    "segment_min",
    "segment_argmin",
    "segment_argmin_symbolic",
    "sdf_normal_symbolic",
    "segment_segment_symbolic",
    "FD_STEP",
]

Array = NDArray[np.float64]
Sym = Any  # casadi.SX
_GOLD = (np.sqrt(5.0) - 1.0) / 2.0
_SAMPLES = 9
_STEPS = 16
FD_STEP = 1e-7
"""Central-difference step [m] of the point normals (World.point_distances, the kernel)."""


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


def segment_argmin_symbolic(f: Callable[[Sym], Sym], a: Sym, b: Sym) -> tuple[Sym, Sym]:
    """(min over s in [0, 1] of f(a + s (b - a)), the minimising s) for a convex SDF ``f``: the
    twin of :func:`segment_argmin` (same samples, bracket and golden-section steps, same ties)."""
    ab = b - a
    grid = [i / (_SAMPLES - 1) for i in range(_SAMPLES)]
    vals = [f(a + s * ab) for s in grid]
    best, s_best, lo, hi = vals[0], ca.SX(0.0), ca.SX(grid[0]), ca.SX(grid[1])
    for i in range(1, _SAMPLES):
        better = vals[i] < best
        best = ca.if_else(better, vals[i], best)
        s_best = ca.if_else(better, grid[i], s_best)
        lo = ca.if_else(better, grid[i - 1], lo)
        hi = ca.if_else(better, grid[min(i + 1, _SAMPLES - 1)], hi)
    x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
    f1, f2 = f(a + x1 * ab), f(a + x2 * ab)
    for _ in range(_STEPS):
        left = f1 < f2
        lo, hi = ca.if_else(left, lo, x1), ca.if_else(left, x2, hi)
        xn = ca.if_else(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
        fn = f(a + xn * ab)
        x1, x2, f1, f2 = (
            ca.if_else(left, xn, x2),
            ca.if_else(left, x1, xn),
            ca.if_else(left, fn, f2),
            ca.if_else(left, f1, fn),
        )
    s_golden = ca.if_else(f1 < f2, x1, x2)
    f_golden = ca.fmin(f1, f2)
    return ca.fmin(best, f_golden), ca.if_else(f_golden < best, s_golden, s_best)


def segment_segment_symbolic(p1: Sym, q1: Sym, p2: Sym, q2: Sym) -> tuple[Sym, Sym, Sym]:
    """(distance [m], s, t) between the segments p1 + s (q1 - p1) and p2 + t (q2 - p2), s, t in
    [0, 1], at a pair of closest points (the clamped closed form of Ericson, Real-Time Collision
    Detection, 5.1.9, without branches; either segment may be a point)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = ca.dot(d1, d1), ca.dot(d2, d2), ca.dot(d2, r)
    c, b = ca.dot(d1, r), ca.dot(d1, d2)
    tiny = 1e-300

    def clamp(x: Sym) -> Sym:
        return ca.fmin(ca.fmax(x, 0.0), 1.0)

    denom = a * e - b * b
    s = ca.if_else(denom > 1e-14 * a * e, clamp((b * f - c * e) / ca.fmax(denom, tiny)), 0.0)
    t = (b * s + f) / ca.fmax(e, tiny)
    t_in = clamp(t)
    s = ca.if_else(t == t_in, s, clamp((b * t_in - c) / ca.fmax(a, tiny)))
    # a point segment: the other's closest point to it
    s = ca.if_else(a > tiny, s, 0.0)
    t_in = ca.if_else(a > tiny, t_in, clamp(f / ca.fmax(e, tiny)))
    t_in = ca.if_else(e > tiny, t_in, 0.0)
    s = ca.if_else(ca.logic_and(e <= tiny, a > tiny), clamp(-c / ca.fmax(a, tiny)), s)
    return ca.norm_2(p1 + s * d1 - p2 - t_in * d2), s, t_in


def sdf_normal_symbolic(f: Callable[[Sym], Sym], p: Sym) -> Sym:
    """Unit normal (3x1, body frame) from p towards the body: minus the central-difference SDF
    gradient, as ``World.point_distances``."""
    grad = ca.vertcat(*[(f(p + FD_STEP * e) - f(p - FD_STEP * e)) / (2 * FD_STEP) for e in _axes()])
    return -grad / ca.fmax(ca.norm_2(grad), 1e-12)


def _axes() -> list[ca.DM]:
    return [ca.DM([1.0, 0.0, 0.0]), ca.DM([0.0, 1.0, 0.0]), ca.DM([0.0, 0.0, 1.0])]
