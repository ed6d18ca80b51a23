"""Cylinder along its z axis: exact SDF of the radial and axial distances."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import fcl
import numpy as np

from ..segment import segment_segment_symbolic
from .shape import Array, Dimension, Shape, Sym, circle, unit

__all__ = ["Cylinder"]


@dataclass(frozen=True)
class Cylinder(Shape):
    """Cylinder of ``radius`` and ``height`` [m] along the body's z axis, centred on its position."""

    radius: float
    height: float
    kind: ClassVar[str] = "cylinder"
    dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("radius"), Dimension("height"))

    @property
    def params(self) -> tuple[float, ...]:
        return (self.radius, self.height / 2)

    def half_extent(self) -> Array:
        return np.array([self.radius, self.radius, self.height / 2])

    @staticmethod
    def sdf(p: Array, params: Array) -> Array:
        dr = np.hypot(p[..., 0], p[..., 1]) - params[..., 0]
        dz = np.abs(p[..., 2]) - params[..., 1]
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        return outside + np.minimum(np.maximum(dr, dz), 0.0)

    @staticmethod
    def grad(p: Array, params: Array) -> Array:
        p = np.asarray(p, dtype=float)
        r, hh = params[..., 0:1], params[..., 1:2]
        rho = np.hypot(p[..., 0:1], p[..., 1:2])
        radial = np.concatenate([unit(p[..., :2]), np.zeros_like(rho)], axis=-1)
        axial = np.concatenate([np.zeros_like(p[..., :2]), np.where(p[..., 2:3] >= 0, 1.0, -1.0)], axis=-1)
        dr, dz = rho - r, np.abs(p[..., 2:3]) - hh
        outside = (dr > 0) | (dz > 0)
        g_out = unit(np.maximum(dr, 0.0) * radial + np.maximum(dz, 0.0) * axial)
        g_in = np.where(dr > dz, radial, axial)
        return np.where(outside, g_out, g_in)

    @staticmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        dr = ca.sqrt(p[0] ** 2 + p[1] ** 2) - params[0]
        dz = ca.fabs(p[2]) - params[1]
        return ca.sqrt(ca.fmax(dr, 0) ** 2 + ca.fmax(dz, 0) ** 2) + ca.fmin(ca.fmax(dr, dz), 0)

    @staticmethod
    def segment_min_symbolic(a: Sym, b: Sym, params: Sym) -> tuple[Sym, Sym, Sym]:
        """The segment's distance to the axis segment minus the radius: a lower bound of the SDF
        along it everywhere, and its minimum wherever the axis point closest to the segment lies
        strictly between the caps and the segment's closest point is not inside (flag 1)."""
        cap = ca.vertcat(0.0, 0.0, params[1])
        distance, s, t = segment_segment_symbolic(a, b, -cap, cap)
        exact = ca.logic_and(ca.logic_and(t > 0, t < 1), distance >= params[0])
        return distance - params[0], s, ca.if_else(exact, 1.0, 0.0)

    def fcl_geometry(self) -> Any:
        return fcl.Cylinder(self.radius, self.height)

    def outline(self) -> list[Array]:
        h = self.height / 2
        rim = [circle(self.radius, z) for z in (-h, 0.0, h)]
        sides = [np.array([[x, y, -h], [x, y, h]]) for x, y in circle(self.radius, n=8)[:-1, :2]]
        return rim + sides

    def mesh(self) -> Any:
        import trimesh

        return trimesh.creation.cylinder(radius=self.radius, height=self.height, sections=32)

    def coal_geometry(self) -> Any:
        import coal

        return coal.Cylinder(self.radius, self.height)

    def mujoco_geom(self) -> dict[str, Any]:
        import mujoco

        return {"type": mujoco.mjtGeom.mjGEOM_CYLINDER, "size": [self.radius, self.height / 2, 0.0]}
