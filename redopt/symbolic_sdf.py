"""CasADi-symbolic twins of ``redopt.sdf``: primitive SDFs and the capsule-body distance with its
closest axis point, by the same 9 samples and 16 golden-section steps, so that a compiled kernel
(``redopt.kernel``) gives the numbers of ``World.distances_batch(method="analytic")``.

Points are 3x1 ``casadi.SX`` in the body's frame; shape parameters are numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from .sdf import _GOLD, _SAMPLES, _STEPS

__all__ = ["sphere_sdf", "box_sdf", "cylinder_sdf", "capsule_sdf", "segment_min", "sdf_normal"]

Sym = Any  # casadi.SX
_FD_STEP = 1e-7  # [m], as World.point_distances


def sphere_sdf(p: Sym, radius: float) -> Sym:
    return ca.norm_2(p) - radius


def box_sdf(p: Sym, half: Sym) -> Sym:
    q = ca.fabs(p) - half
    return ca.norm_2(ca.fmax(q, 0)) + ca.fmin(ca.mmax(q), 0)


def cylinder_sdf(p: Sym, radius: float, half_height: float) -> Sym:
    dr = ca.sqrt(p[0] ** 2 + p[1] ** 2) - radius
    dz = ca.fabs(p[2]) - half_height
    return ca.sqrt(ca.fmax(dr, 0) ** 2 + ca.fmax(dz, 0) ** 2) + ca.fmin(ca.fmax(dr, dz), 0)


def capsule_sdf(p: Sym, radius: float, half_length: float) -> Sym:
    z = ca.fmin(ca.fmax(p[2], -half_length), half_length)
    return ca.sqrt(p[0] ** 2 + p[1] ** 2 + (p[2] - z) ** 2) - radius


def segment_min(f: Callable[[Sym], Sym], a: Sym, b: Sym) -> tuple[Sym, Sym]:
    """(min over s in [0, 1] of f(a + s (b - a)), the minimising s) for a convex SDF ``f``: the
    twin of ``sdf.segment_min`` (same samples, bracket and golden-section steps, same ties)."""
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


def sdf_normal(f: Callable[[Sym], Sym], p: Sym) -> Sym:
    """Unit normal (3x1, body frame) from p towards the body: minus the central-difference SDF
    gradient, as ``World.point_distances``."""
    grad = ca.vertcat(*[(f(p + _FD_STEP * e) - f(p - _FD_STEP * e)) / (2 * _FD_STEP) for e in _axes()])
    return -grad / ca.fmax(ca.norm_2(grad), 1e-12)


def _axes() -> list[ca.DM]:
    return [ca.DM([1.0, 0.0, 0.0]), ca.DM([0.0, 1.0, 0.0]), ca.DM([0.0, 0.0, 1.0])]
