"""Sphere: SDF |p| - r; the closest segment point in closed form."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import fcl
import numpy as np

from ..segment import segment_closest
from .shape import Array, Dimension, Shape, Sym, circle, unit

__all__ = ["Sphere"]


@dataclass(frozen=True)
class Sphere(Shape):
    """Sphere of ``radius`` [m] centred on the body's position."""

    radius: float
    kind: ClassVar[str] = "sphere"
    dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("radius"),)

    @property
    def params(self) -> tuple[float, ...]:
        return (self.radius,)

    def half_extent(self) -> Array:
        return np.full(3, self.radius)

    @staticmethod
    def sdf(p: Array, params: Array) -> Array:
        return np.linalg.norm(p, axis=-1) - params[..., 0]

    @staticmethod
    def grad(p: Array, params: Array) -> Array:
        return unit(np.asarray(p, dtype=float))

    @staticmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        return ca.norm_2(p) - params[0]

    @staticmethod
    def closest_point(a: Array, b: Array) -> Array:
        return segment_closest(a, b, np.zeros(3))

    @staticmethod
    def closest_point_symbolic(a: Sym, b: Sym) -> Sym:
        ab = b - a
        return ca.fmin(ca.fmax(-ca.dot(a, ab) / ca.fmax(ca.dot(ab, ab), 1e-300), 0), 1)

    def fcl_geometry(self) -> Any:
        return fcl.Sphere(self.radius)

    def outline(self) -> list[Array]:
        r = self.radius
        rings = [circle(r * np.sin(v), r * np.cos(v)) for v in np.linspace(0, np.pi, 7)[1:-1]]
        meridians = [
            circle(r) @ np.array([[np.cos(u), np.sin(u), 0], [0, 0, 1], [0, 0, 0]])
            for u in np.linspace(0, np.pi, 6)[:-1]
        ]
        return rings + meridians

    def mesh(self) -> Any:
        import trimesh

        return trimesh.creation.icosphere(subdivisions=3, radius=self.radius)

    def coal_geometry(self) -> Any:
        import coal

        return coal.Sphere(self.radius)

    def mujoco_geom(self) -> dict[str, Any]:
        import mujoco

        return {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "size": [self.radius, 0.0, 0.0]}
