"""Rounded box: a box with edges and corners rounded by ``radius``; SDF box_sdf(p, h - r) - r.

The shape is the Minkowski sum of the inner box (half extents size/2 - radius) and a ball of
``radius``, so its SDF is exactly the inner box's minus the radius, convex like the box's. FCL has
no rounded box: its reference geometry is the convex hull of the inner box's corners swept by a
tessellated sphere (an inscribed polytope, at most ``radius * (1 - cos(pi / 16))`` inside the
true surface).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import fcl
import numpy as np

from ...errors import ValueRangeError
from .box import box_edges, box_grad, box_sdf, box_sdf_symbolic, box_segment_min_symbolic
from .shape import Array, Dimension, Shape, Sym

__all__ = ["RoundedBox"]

_TESSELLATION = 16  # points per half circle of the reference hull's corner spheres


@dataclass(frozen=True)
class RoundedBox(Shape):
    """Box of outer edge lengths ``size`` (x, y, z) [m] with edges and corners rounded by
    ``radius`` [m] (at most half the shortest edge; equal to it on all three: a sphere)."""

    size: tuple[float, float, float]
    radius: float
    kind: ClassVar[str] = "rounded_box"
    dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("size", count=3), Dimension("radius"))

    def check(self) -> None:
        limit = min(self.size) / 2
        if self.radius > limit:
            raise ValueRangeError(f"radius: expected at most half the shortest edge ({limit:g} m), got {self.radius:g}")

    @property
    def params(self) -> tuple[float, ...]:
        inner = self.half_extent() - self.radius
        return (*(float(x) for x in inner), self.radius)

    def half_extent(self) -> Array:
        return np.asarray(self.size, dtype=float) / 2

    @staticmethod
    def sdf(p: Array, params: Array) -> Array:
        return box_sdf(p, params[..., :3]) - params[..., 3]

    @staticmethod
    def grad(p: Array, params: Array) -> Array:
        return box_grad(p, params[..., :3])

    @staticmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        return box_sdf_symbolic(p, params[:3]) - params[3]

    @staticmethod
    def segment_min_symbolic(a: Sym, b: Sym, params: Sym) -> tuple[Sym, Sym, Sym]:
        distance, s, exact = box_segment_min_symbolic(a, b, params[:3])
        return distance - params[3], s, exact

    def fcl_geometry(self) -> Any:
        points = np.unique(np.round(self.corner_balls(), 12), axis=0)
        from scipy.spatial import ConvexHull  # on first use: scipy.spatial is slow to import

        hull = ConvexHull(points)
        faces = np.hstack([np.full((len(hull.simplices), 1), 3), hull.simplices]).ravel()
        return fcl.Convex(points, len(hull.simplices), faces)

    def outline(self) -> list[Array]:
        inner = self.half_extent() - self.radius
        lines = []
        for axis in range(3):  # each face: the inner box's face pushed out by the radius
            for sign in (-1.0, 1.0):
                offset = np.zeros(3)
                offset[axis] = sign * self.radius
                face = [e + offset for e in box_edges(inner) if np.all(np.sign(e[:, axis]) == sign)]
                lines += face
        return lines

    def corner_balls(self, n: int = _TESSELLATION) -> Array:
        """The inner box's 8 corners swept by a sphere of ``radius`` sampled with ``n`` points per
        half circle ((8 * 2n * (n + 1), 3) points; their hull lies inside the true surface)."""
        r = float(self.radius)
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 2 * n, endpoint=False), np.linspace(0, np.pi, n + 1))
        ball = r * np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1).reshape(-1, 3)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * (self.half_extent() - r)
        return (corners[:, None] + ball[None]).reshape(-1, 3)

    def hull_points(self) -> Array:
        return self.corner_balls()

    def coal_geometry(self) -> Any:
        """A box of the inner size swept by a sphere of the radius: exactly the shape."""
        import coal

        r = float(self.radius)
        box = coal.Box(*(np.asarray(self.size, dtype=float) - 2 * r))
        box.setSweptSphereRadius(r)
        return box
