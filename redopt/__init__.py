"""redopt: compare redundancy-resolution methods for redundant manipulators."""

from __future__ import annotations

from .errors import ConfigError, RedoptError, ResolverError, ShapeError, UnknownNameError, ValueRangeError
from .kinematics import DHTable
from .manipulability import (
    amsi,
    avoidance_matrices,
    avoidance_volumes,
    damped_pinv,
    nullspace_projector,
    omega,
)
from .robot import AvoidancePoint, Link, Robot, pa10, planar

__version__ = "0.1.0"

__all__ = [
    "AvoidancePoint",
    "ConfigError",
    "DHTable",
    "Link",
    "RedoptError",
    "ResolverError",
    "Robot",
    "ShapeError",
    "UnknownNameError",
    "ValueRangeError",
    "amsi",
    "avoidance_matrices",
    "avoidance_volumes",
    "damped_pinv",
    "nullspace_projector",
    "omega",
    "pa10",
    "planar",
]
