"""redopt: compare redundancy-resolution methods for redundant manipulators.

``import redopt`` loads the core only; the harness (``redopt.bench``, with pandas), the figures
(``redopt.plot``, with matplotlib), the paper's reproduction (``redopt.paper``) and the 3-D viewer
(``redopt.show``, ``redopt.viewer``, with viser) load on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from . import registry
from .amsip import PotentialOptions, amsip
from .chain import Chain
from .dh import DHTable
from .errors import ConfigError, RedoptError, ResolverError, ShapeError, UnknownNameError, ValueRangeError
from .geometry import Body, Box, Capsule, Cylinder, RoundedBox, Shape, Sphere, World
from .manipulability import (
    amsi,
    avoidance_matrices,
    avoidance_volumes,
    damped_pinv,
    nullspace_projector,
    omega,
)
from .metrics import metrics
from .presets import iiwa14, load_robot, pa10, panda, planar
from .resolved_rate import ResolvedRateLaw
from .resolver import Command, Observation, Resolver, setting
from .robot import AvoidancePoint, Link, LinkCapsule, Robot
from .run import Run
from .scenario import Scenario, load_scenario
from .simulate import simulate
from .trajectory import Arc, HandPath, Segment, Trajectory, Waypoints

if TYPE_CHECKING:
    from . import bench, paper, plot, viewer
    from .viewer import show

__version__ = "0.1.0"

_LAZY = ("bench", "paper", "plot", "viewer")
"""Subpackages imported on first attribute access (they pull in pandas, matplotlib or viser)."""
_LAZY_FUNCTIONS = {"show": "viewer"}
"""Functions of those subpackages that the package offers, imported on first use too."""


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    if name in _LAZY_FUNCTIONS:
        return getattr(importlib.import_module(f".{_LAZY_FUNCTIONS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_LAZY_FUNCTIONS))


__all__ = [
    "Arc",
    "AvoidancePoint",
    "Body",
    "Box",
    "Capsule",
    "Chain",
    "Command",
    "ConfigError",
    "Cylinder",
    "DHTable",
    "HandPath",
    "Link",
    "LinkCapsule",
    "Observation",
    "PotentialOptions",
    "RedoptError",
    "ResolvedRateLaw",
    "Resolver",
    "ResolverError",
    "Robot",
    "RoundedBox",
    "Run",
    "Scenario",
    "Segment",
    "Shape",
    "ShapeError",
    "Sphere",
    "Trajectory",
    "UnknownNameError",
    "ValueRangeError",
    "Waypoints",
    "World",
    "amsi",
    "amsip",
    "avoidance_matrices",
    "avoidance_volumes",
    "bench",
    "damped_pinv",
    "iiwa14",
    "load_robot",
    "load_scenario",
    "metrics",
    "nullspace_projector",
    "omega",
    "pa10",
    "panda",
    "paper",
    "planar",
    "plot",
    "registry",
    "setting",
    "show",
    "simulate",
    "viewer",
]
