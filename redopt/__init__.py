"""redopt: compare redundancy-resolution methods for redundant manipulators."""

from __future__ import annotations

from . import bench, plot, registry
from .amsip import PotentialOptions, amsip
from .errors import ConfigError, RedoptError, ResolverError, ShapeError, UnknownNameError, ValueRangeError
from .geometry import Body, World
from .kinematics import DHTable
from .manipulability import (
    amsi,
    avoidance_matrices,
    avoidance_volumes,
    damped_pinv,
    nullspace_projector,
    omega,
)
from .metrics import metrics
from .resolver import Command, Observation, Resolver
from .robot import AvoidancePoint, Link, Robot, pa10, planar
from .run import Run
from .scenario import Scenario, load_scenario
from .simulate import simulate

__version__ = "0.1.0"

__all__ = [
    "AvoidancePoint",
    "Body",
    "Command",
    "ConfigError",
    "DHTable",
    "Link",
    "Observation",
    "PotentialOptions",
    "RedoptError",
    "Resolver",
    "ResolverError",
    "Robot",
    "Run",
    "Scenario",
    "ShapeError",
    "UnknownNameError",
    "ValueRangeError",
    "World",
    "amsi",
    "amsip",
    "avoidance_matrices",
    "avoidance_volumes",
    "bench",
    "damped_pinv",
    "load_scenario",
    "metrics",
    "nullspace_projector",
    "omega",
    "pa10",
    "planar",
    "plot",
    "registry",
    "simulate",
]
