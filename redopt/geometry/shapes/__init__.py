"""Shape kinds of bodies: one module per kind, each a :class:`~.shape.Shape` subclass.

Adding a kind means adding one module here (its class sets ``kind`` and implements the Shape
methods); every module of this package is imported below, so the kind is known to scenario files,
the distance backends, the compiled kernel and the figures without further edits.
"""

from __future__ import annotations

import importlib
import pkgutil

from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .rounded_box import RoundedBox
from .shape import MAX_SIZE, SHAPES, Dimension, Shape
from .sphere import Sphere

for _module in pkgutil.iter_modules(__path__):  # a new kind's module needs no import line here
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["Shape", "Dimension", "SHAPES", "MAX_SIZE", "Sphere", "Box", "Cylinder", "Capsule", "RoundedBox"]
