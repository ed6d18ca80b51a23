"""Box: the exact SDF of an axis-aligned box in its own frame (Quilez's form)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import fcl
import numpy as np

from .shape import Array, Dimension, Shape, Sym, unit

__all__ = ["Box", "box_sdf", "box_grad", "box_sdf_symbolic", "box_segment_min_symbolic", "box_edges"]


def box_sdf(p: Array, half: Array) -> Array:
    """SDF of boxes of half extents ``half`` (k, 3) centred at the origin, points (..., k, 3)."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return outside + inside


def box_grad(p: Array, half: Array) -> Array:
    """Unit gradient of ``box_sdf``: towards the closest face inside, from the closest surface
    point outside."""
    p = np.asarray(p, dtype=float)
    sign = np.where(p >= 0, 1.0, -1.0)
    q = np.abs(p) - half
    outside = np.max(q, axis=-1, keepdims=True) > 0
    g_out = unit(sign * np.maximum(q, 0.0))
    face = np.argmax(q, axis=-1)[..., None]
    g_in = np.where(np.arange(3) == face, sign, 0.0)
    return np.where(outside, g_out, g_in)


def box_sdf_symbolic(p: Sym, half: Sym) -> Sym:
    """The CasADi twin of ``box_sdf`` (p and half 3x1)."""
    q = ca.fabs(p) - half
    return ca.norm_2(ca.fmax(q, 0)) + ca.fmin(ca.mmax(q), 0)


def box_segment_min_symbolic(a: Sym, b: Sym, half: Sym) -> tuple[Sym, Sym, Sym]:
    """(min over s in [0, 1] of ``box_sdf`` at a + s (b - a), the s, 1 where exact, else 0) for a
    segment (a, b, 3x1, box frame): outside the box, phi(s) = |p(s) - clip(p(s), -h, h)|^2 is convex
    and piecewise quadratic with breaks where a coordinate crosses +-h, so its derivative, monotone
    and piecewise linear, is 0 between the two neighbouring breaks (or ends) where it changes sign:
    the minimum in closed form. A segment that enters the box (phi = 0 at the minimum, or within
    1e-9 m of it) gets the flag 0."""
    d = b - a
    breaks = [ca.SX(0.0), ca.SX(1.0)]
    for i in range(3):
        for sign in (1.0, -1.0):
            s = ca.if_else(ca.fabs(d[i]) > 1e-300, (sign * half[i] - a[i]) / d[i], 0.0)
            breaks.append(ca.fmin(ca.fmax(s, 0.0), 1.0))

    def excess(s: Sym) -> Sym:
        p = a + s * d
        return p - ca.fmin(ca.fmax(p, -half), half)

    def slope(s: Sym) -> Sym:  # phi'(s) / 2
        return ca.dot(d, excess(s))

    s_lo, s_hi = ca.SX(-1.0), ca.SX(2.0)
    for s in breaks:
        g = slope(s)
        s_lo = ca.fmax(s_lo, ca.if_else(g <= 0, s, -1.0))
        s_hi = ca.fmin(s_hi, ca.if_else(g >= 0, s, 2.0))
    lo, hi = ca.fmax(s_lo, 0.0), ca.fmin(s_hi, 1.0)
    g_lo, g_hi = slope(lo), slope(hi)
    root = ca.if_else(g_hi - g_lo > 0, lo - g_lo * (hi - lo) / ca.fmax(g_hi - g_lo, 1e-300), lo)
    s_min = ca.if_else(s_lo < 0, 0.0, ca.if_else(s_hi > 1, 1.0, root))
    e = excess(s_min)
    distance = ca.sqrt(ca.dot(e, e))
    return distance, s_min, ca.if_else(distance > 1e-9, 1.0, 0.0)


def box_edges(half: Array) -> list[Array]:
    """The 12 edges (2, 3) of a box of half extents ``half`` centred at the origin."""
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    return [corners[[i, j]] for i in range(8) for j in range(i + 1, 8) if np.sum(corners[i] != corners[j]) == 1]


@dataclass(frozen=True)
class Box(Shape):
    """Box of edge lengths ``size`` (x, y, z) [m] centred on the body's position."""

    size: tuple[float, float, float]
    kind: ClassVar[str] = "box"
    dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("size", count=3),)

    @property
    def params(self) -> tuple[float, ...]:
        return tuple(float(x) for x in self.half_extent())

    def half_extent(self) -> Array:
        return np.asarray(self.size, dtype=float) / 2

    @staticmethod
    def sdf(p: Array, params: Array) -> Array:
        return box_sdf(p, params)

    @staticmethod
    def grad(p: Array, params: Array) -> Array:
        return box_grad(p, params)

    @staticmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        return box_sdf_symbolic(p, params)

    @staticmethod
    def segment_min_symbolic(a: Sym, b: Sym, params: Sym) -> tuple[Sym, Sym, Sym]:
        return box_segment_min_symbolic(a, b, params)

    def fcl_geometry(self) -> Any:
        return fcl.Box(*self.size)

    def outline(self) -> list[Array]:
        return box_edges(self.half_extent())

    def mesh(self) -> Any:
        import trimesh

        return trimesh.creation.box(extents=self.size)

    def coal_geometry(self) -> Any:
        import coal

        return coal.Box(*np.asarray(self.size, dtype=float))

    def mujoco_geom(self) -> dict[str, Any]:
        import mujoco

        return {"type": mujoco.mjtGeom.mjGEOM_BOX, "size": self.half_extent()}
