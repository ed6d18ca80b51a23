"""The exceptions redopt raises: one base class, one subclass per kind of mistake.

* an unknown choice (a name outside its allowed set: a scenario, resolver, executor, mode, key):
  :class:`UnknownNameError`, whose message lists the valid values;
* a number out of its range (or NaN, or infinite): :class:`ValueRangeError`;
* an array of the wrong shape: :class:`ShapeError`;
* a malformed file or setting: :class:`ConfigError`, whose message names the file (or flag) and
  field. A mistake of one of the kinds above inside a file is both: :class:`ConfigNameError` is a
  ConfigError and an UnknownNameError, :class:`ConfigRangeError` a ConfigError and a
  ValueRangeError, so that ``except UnknownNameError`` catches every unknown name, wherever it
  was written, and ``except ConfigError`` every mistake of a file;
* a resolver that misbehaves: :class:`ResolverError`.
"""

from __future__ import annotations

__all__ = [
    "RedoptError",
    "ShapeError",
    "ValueRangeError",
    "ConfigError",
    "UnknownNameError",
    "ConfigNameError",
    "ConfigRangeError",
    "ResolverError",
]


class RedoptError(Exception):
    """Base of every error redopt raises on purpose."""


class ShapeError(RedoptError, ValueError):
    """An array argument has the wrong shape (the message names the argument and both shapes)."""


class ValueRangeError(RedoptError, ValueError):
    """A value is NaN, infinite or outside its allowed range."""


class ConfigError(RedoptError, ValueError):
    """A scenario, suite or results file, or a command-line setting, is malformed: the message names
    the file (or flag), the field and what is allowed."""


class UnknownNameError(RedoptError, KeyError):
    """An unknown scenario, resolver, parameter or backend name; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ResolverError(RedoptError, RuntimeError):
    """A resolver returned an unusable command (NaN, infinite, wrong shape) or raised."""


class ConfigNameError(ConfigError, UnknownNameError):
    """A file names an unknown choice or key: the message names the file and field, and lists the
    valid values."""


class ConfigRangeError(ConfigError, ValueRangeError):
    """A number in a file is outside its allowed range: the message names the file and field, and
    gives the range."""
