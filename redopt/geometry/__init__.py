"""Geometry: body shapes, the world of bodies around a robot, and link-body distances.

- :mod:`.shapes`: one module per shape kind (:class:`Shape` and its subclasses).
- :class:`Body`, :class:`World` (bodies, the link-body :class:`Pairs`, validation).
- Three distance backends with one contract, ``backend(world).distances(q) -> Distances``:
  :class:`SDFDistances` (exact SDFs in numpy; ``World.distances``), :class:`GeometryKernel`
  (the same numbers, compiled with CasADi, plus kinematics and gradients) and
  :class:`FCLDistances` (python-fcl, the independent reference).
"""

from __future__ import annotations

from .body import MAX_DISTANCE, Body, Role
from .distances import Distances
from .fcl_distances import FCLDistances, body_distance
from .kernel import Geometry, GeometryKernel, hand_kernel
from .pairs import Pairs, per_link_min
from .sdf_distances import SDFDistances
from .shapes import MAX_SIZE, SHAPES, Box, Capsule, Cylinder, Dimension, RoundedBox, Shape, Sphere
from .world import MAX_BODIES, World

BACKENDS = {"sdf": SDFDistances, "kernel": GeometryKernel, "fcl": FCLDistances}
"""The distance backends by name (each ``backend(world).distances(q) -> Distances``)."""

__all__ = [
    "BACKENDS",
    "Body",
    "Box",
    "Capsule",
    "Cylinder",
    "Dimension",
    "Distances",
    "FCLDistances",
    "Geometry",
    "GeometryKernel",
    "MAX_BODIES",
    "MAX_DISTANCE",
    "MAX_SIZE",
    "Pairs",
    "Role",
    "RoundedBox",
    "SDFDistances",
    "SHAPES",
    "Shape",
    "Sphere",
    "World",
    "body_distance",
    "hand_kernel",
    "per_link_min",
]
