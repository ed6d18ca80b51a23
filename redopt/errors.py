"""The exceptions redopt raises: one base class, one subclass per kind of failure."""

from __future__ import annotations

__all__ = [
    "RedoptError",
    "ShapeError",
    "ValueRangeError",
    "ConfigError",
    "UnknownNameError",
    "ResolverError",
]


class RedoptError(Exception):
    """Base of every error redopt raises on purpose."""


class ShapeError(RedoptError, ValueError):
    """An array argument has the wrong shape (the message names the argument and both shapes)."""


class ValueRangeError(RedoptError, ValueError):
    """A value is NaN, infinite or outside its allowed range."""


class ConfigError(RedoptError, ValueError):
    """A scenario or suite file is malformed: the message names the file, field and allowed values."""


class UnknownNameError(RedoptError, KeyError):
    """An unknown scenario, resolver, parameter or backend name; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ResolverError(RedoptError, RuntimeError):
    """A resolver returned an unusable command (NaN, infinite, wrong shape) or raised."""
