"""The Shape abstraction: everything redopt knows about one kind of body geometry.

A shape kind is one subclass of :class:`Shape`, a frozen dataclass whose fields are its dimensions
[m]. It owns:

- validation of its dimensions, in the constructor (ValueRangeError whose message starts with the
  field name, e.g. ``radius: expected a number <= 10 m, got 12``);
- ``params``: the numbers of its signed distance function (SDF), the same count for every shape
  of the kind, so that a world batches all pairs of one kind in one array;
- ``sdf`` / ``grad`` (numpy, batched over pairs) and ``sdf_symbolic`` (CasADi) of its SDF in its
  own frame, twins that give the same numbers;
- ``closest_point`` (optional): a closed form of the segment point closest to the shape, instead of
  the golden-section search of :mod:`redopt.geometry.segment` (convex SDFs only);
- ``fcl_geometry`` (python-fcl, the independent reference), ``half_extent`` (its bounding box) and
  ``outline`` (polylines for figures);
- its forms in the tools that draw or check it: ``mesh`` (trimesh, the viewer), ``coal_geometry``
  (coal, the ``pink`` peer) and ``mujoco_geom`` (MuJoCo, the ``mink`` peer). Each defaults to the
  convex hull of ``hull_points`` (the outline's points unless the kind says better), so a new kind
  is one module; the shipped kinds give their exact primitives.

Every module of :mod:`redopt.geometry.shapes` defines one kind; subclasses register themselves
by ``kind`` (the ``shape = "..."`` of a scenario file), see :data:`SHAPES`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ...errors import ValueRangeError

__all__ = ["Shape", "Dimension", "SHAPES", "MAX_SIZE", "length"]

Array = NDArray[np.float64]
Sym = Any  # casadi.SX
MAX_SIZE = 10.0
"""Largest body dimension (radius, edge, height, length) [m]."""

SHAPES: dict[str, type[Shape]] = {}
"""Every shape kind by its ``kind`` name (filled as the shape modules are imported)."""


@dataclass(frozen=True)
class Dimension:
    """A dimension field of a shape: its name, how many numbers it holds (1 or 3) and whether 0 is allowed."""

    name: str
    count: int = 1
    allow_zero: bool = False


def length(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """``value`` [m] as a float if it is a finite number in (0, MAX_SIZE] ([0, MAX_SIZE] with
    ``allow_zero``), else ValueRangeError "name: expected ..."."""
    try:
        v = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError, OverflowError):
        v = math.nan
    if not math.isfinite(v):
        raise ValueRangeError(f"{name}: expected a finite length [m], got {value!r}")
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueRangeError(f"{name}: expected a number {'>=' if allow_zero else '>'} 0 m, got {value!r}")
    if v > MAX_SIZE:
        raise ValueRangeError(f"{name}: expected a number <= {MAX_SIZE:g} m, got {v:g}")
    return v


@dataclass(frozen=True)
class Shape(abc.ABC):
    """Base of every shape kind (see the module docstring). Subclasses are frozen dataclasses."""

    kind: ClassVar[str]
    dimensions: ClassVar[tuple[Dimension, ...]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in vars(cls):
            SHAPES[cls.kind] = cls

    def __post_init__(self) -> None:
        """Check every dimension (ValueRangeError naming the field) and store floats."""
        for dim in self.dimensions:
            value = getattr(self, dim.name)
            if dim.count == 1:
                checked: Any = length(value, dim.name, allow_zero=dim.allow_zero)
            else:
                try:
                    items = list(value)
                except TypeError:
                    items = []
                if len(items) != dim.count:
                    raise ValueRangeError(f"{dim.name}: expected {dim.count} lengths [m], got {value!r}")
                checked = tuple(length(x, f"{dim.name}[{i}]", allow_zero=dim.allow_zero) for i, x in enumerate(items))
            object.__setattr__(self, dim.name, checked)
        self.check()

    def check(self) -> None:  # noqa: B027 (a hook: most kinds have no rule)
        """Rules between dimensions (ValueRangeError naming the field); none by default."""

    @property
    @abc.abstractmethod
    def params(self) -> tuple[float, ...]:
        """The SDF parameters (the same count for every shape of the kind)."""

    @abc.abstractmethod
    def half_extent(self) -> Array:
        """Half extents (3,) of its bounding box in its own frame [m]."""

    @staticmethod
    @abc.abstractmethod
    def sdf(p: Array, params: Array) -> Array:
        """Signed distance [m] of points p (..., k, 3), each in the frame of its shape, to shapes of
        parameters ``params`` (k, P); shape (..., k)."""

    @staticmethod
    @abc.abstractmethod
    def grad(p: Array, params: Array) -> Array:
        """Unit outward gradient (..., k, 3) of ``sdf`` at p (0 where it has none)."""

    @staticmethod
    @abc.abstractmethod
    def sdf_symbolic(p: Sym, params: Sym) -> Sym:
        """The CasADi twin of ``sdf``: p a 3x1 SX in the shape's frame, params a P x 1 SX."""

    @staticmethod
    def closest_point(a: Array, b: Array) -> Array | None:
        """Parameter s in [0, 1] (...) of the point of segments [a, b] (..., 3) (in the shape's
        frame) closest to the shape, in closed form; None: use the golden-section search."""
        return None

    @staticmethod
    def closest_point_symbolic(a: Sym, b: Sym) -> Sym | None:
        """The CasADi twin of ``closest_point`` (None when there is no closed form)."""
        return None

    @staticmethod
    def segment_min_symbolic(a: Sym, b: Sym, params: Sym) -> tuple[Sym, Sym, Sym] | None:
        """(min over s in [0, 1] of the SDF at a + s (b - a), a minimising s, 1 where they are
        exact else 0) for segments in the shape's frame, in closed form; None where the shape has
        none (the golden-section search then always runs). Where the flag is 0 the values do not
        count: the search decides (the geometry kernel's pair functions)."""
        return None

    @abc.abstractmethod
    def fcl_geometry(self) -> Any:
        """The python-fcl geometry of the shape (the independent reference)."""

    @abc.abstractmethod
    def outline(self) -> list[Array]:
        """Polylines (each (k, 3), in its own frame [m]) that draw the shape in a figure."""

    def hull_points(self) -> Array:
        """Points (k, 3) in its own frame [m] whose convex hull stands for the shape where a tool has
        no primitive for it (the shapes are convex): the outline's points."""
        return np.concatenate(self.outline())

    def mesh(self) -> Any:
        """Its ``trimesh.Trimesh`` in its own frame (the viewer draws it): the convex hull of
        :meth:`hull_points` unless the kind has an exact one."""
        import trimesh

        return trimesh.convex.convex_hull(self.hull_points())

    def coal_geometry(self) -> Any:
        """Its coal (hpp-fcl) geometry in its own frame (the ``pink`` peer's collision model): the
        convex hull of :meth:`hull_points` unless the kind has a primitive."""
        import coal

        points = coal.StdVec_Vec3s()
        for v in self.hull_points():
            points.append(np.asarray(v, dtype=float))
        return coal.Convex.convexHull(points, False, None)

    def mujoco_geom(self) -> dict[str, Any]:
        """Keywords of MuJoCo's ``MjsBody.add_geom`` for the shape in its own frame (the ``mink``
        peer's model); ``"mesh"`` holds a mesh's vertices (flat), which the caller adds as an asset:
        the convex hull of :meth:`hull_points` unless the kind has a primitive."""
        import mujoco

        return {"type": mujoco.mjtGeom.mjGEOM_MESH, "mesh": self.hull_points().reshape(-1)}


def circle(radius: float, z: float = 0.0, n: int = 24) -> Array:
    """A closed circle (n + 1, 3) of ``radius`` in the plane at height z."""
    u = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.stack([radius * np.cos(u), radius * np.sin(u), np.full_like(u, z)], axis=-1)


def unit(v: Array) -> Array:
    """v / |v| along the last axis, 0 where |v| < 1e-15 (no direction)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-15, v / np.maximum(n, 1e-300), 0.0)
