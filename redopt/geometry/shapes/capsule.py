"""Capsule along its z axis (a segment of half length l/2 swept by a sphere): SDF to the segment minus r."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import fcl
import numpy as np

from ..segment import segment_segment_symbolic
from .shape import Array, Dimension, Shape, Sym, circle, unit

__all__ = ["Capsule", "capsule_trimesh"]


@dataclass(frozen=True)
class Capsule(Shape):
    """Capsule of ``radius`` and segment ``length`` [m] along the body's z axis, centred on its position."""

    radius: float
    length: float
    kind: ClassVar[str] = "capsule"
    dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("radius"), Dimension("length", allow_zero=True))

    @property
    def params(self) -> tuple[float, ...]:
        return (self.radius, self.length / 2)

    def half_extent(self) -> Array:
        return np.array([self.radius, self.radius, self.length / 2 + self.radius])

    @staticmethod
    def sdf(p: Array, params: Array) -> Array:
        hl = np.asarray(params[..., 1])
        z = np.clip(p[..., 2], -hl, hl)
        return np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + (p[..., 2] - z) ** 2) - params[..., 0]

    @staticmethod
    def grad(p: Array, params: Array) -> Array:
        p = np.asarray(p, dtype=float)
        hl = np.asarray(params[..., 1], dtype=float)
        z = np.clip(p[..., 2], -hl, hl)
        return unit(p - np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=-1))

    @staticmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        z = ca.fmin(ca.fmax(p[2], -params[1]), params[1])
        return ca.sqrt(p[0] ** 2 + p[1] ** 2 + (p[2] - z) ** 2) - params[0]

    @staticmethod
    def segment_min_symbolic(a: Sym, b: Sym, params: Sym) -> tuple[Sym, Sym, Sym]:
        """The segment's distance to the capsule's axis segment minus its radius: exact everywhere."""
        cap = ca.vertcat(0.0, 0.0, params[1])
        distance, s, _ = segment_segment_symbolic(a, b, -cap, cap)
        return distance - params[0], s, ca.SX(1.0)

    def fcl_geometry(self) -> Any:
        return fcl.Capsule(self.radius, self.length)

    def outline(self) -> list[Array]:
        r, h = self.radius, self.length / 2
        rings = [circle(r, z) for z in (-h, h)]
        caps = [circle(r * np.cos(v), s * (h + r * np.sin(v))) for v in (np.pi / 4, 3 * np.pi / 8) for s in (-1, 1)]
        sides = [np.array([[x, y, -h], [x, y, h]]) for x, y in circle(r, n=8)[:-1, :2]]
        return rings + caps + sides

    def mesh(self) -> Any:
        return capsule_trimesh(self.radius, self.length)

    def coal_geometry(self) -> Any:
        import coal

        return coal.Capsule(self.radius, self.length)

    def mujoco_geom(self) -> dict[str, Any]:
        import mujoco

        return {"type": mujoco.mjtGeom.mjGEOM_CAPSULE, "size": [self.radius, self.length / 2, 0.0]}


def capsule_trimesh(radius: float, length: float) -> Any:
    """A ``trimesh.Trimesh`` capsule of ``radius`` around the segment from z = -length/2 to
    length/2 [m] (an icosphere if the length is 0)."""
    import trimesh

    if length <= 1e-9:
        return trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return trimesh.creation.capsule(height=length, radius=radius, count=[24, 24])
