"""The exceptions redopt raises: one base class, one subclass per kind of failure.

One kind of mistake, one type, wherever it is made (a resolver setting, a scenario or suite file,
an API argument); the message names the setting or field, what it accepts and the value received:

=================  ================================================================================
UnknownNameError   a name or option value not among the allowed ones (a scenario, resolver,
                   parameter or backend name; a setting's choice such as ``gradient="exact"``);
                   the message lists the valid ones
ValueRangeError    a number that is NaN, infinite or outside its range, also a range set by another
                   setting (``safety_distance`` below ``influence_distance``)
ConfigError        a value of the wrong type or form (text for a number, 2.5 for a whole number, a
                   list for a table), or a malformed file
ShapeError         an array or sequence of the wrong shape or length
ResolverError      a resolver's unusable command during a run, or a step that cannot give one
ResultsLostError   a results directory deleted or replaced while a suite ran into it (exit status 1)
ConfigNameError    an UnknownNameError inside a file (also a ConfigError): file and field named
ConfigRangeError   a ValueRangeError inside a file (also a ConfigError): file and field named
=================  ================================================================================

So ``except UnknownNameError`` catches every unknown name, wherever it was written, and
``except ConfigError`` every mistake of a file. A loader that adds where a value came from (file
and field) keeps the kind: :func:`same_kind`. The command line prints any of them as one line and
exits with status 2. docs/resolvers.md (Errors) says which of them a resolver raises, and where.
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
    "ResultsLostError",
    "same_kind",
    "did_you_mean",
]


class RedoptError(Exception):
    """Base of every error redopt raises on purpose."""


class ShapeError(RedoptError, ValueError):
    """An array or sequence has the wrong shape or length (the message names it and both shapes)."""


class ValueRangeError(RedoptError, ValueError):
    """A number is NaN, infinite or outside its allowed range (which may depend on another setting)."""


class ConfigError(RedoptError, ValueError):
    """A value of the wrong type or form, or a malformed scenario or suite file: the message names
    the file (if any), field and what it accepts."""


class UnknownNameError(RedoptError, KeyError):
    """An unknown scenario, resolver, parameter or backend name, or an option value not among the
    allowed ones; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ResolverError(RedoptError, RuntimeError):
    """A resolver returned an unusable command (NaN, infinite, wrong shape) or raised."""


class ResultsLostError(RedoptError, RuntimeError):
    """The results directory of a running suite was deleted or replaced: what was written is lost."""


class ConfigNameError(ConfigError, UnknownNameError):
    """A file names an unknown choice or key: the message names the file and field, and lists the
    valid values."""


class ConfigRangeError(ConfigError, ValueRangeError):
    """A number in a file is outside its allowed range: the message names the file and field, and
    gives the range."""


def did_you_mean(names: str | list[str], valid: list[str] | tuple[str, ...]) -> str:
    """``"; did you mean 'cluttered'?"`` for a misspelled name (or several: ``"; did you mean 'gain'
    (for 'gian'), 'kp' (for 'kpp')?"``), from the ``valid`` names; "" when none is close."""
    import difflib

    wrong = [names] if isinstance(names, str) else list(names)
    choices = [str(v) for v in valid]
    close = {w: difflib.get_close_matches(str(w), choices, n=1, cutoff=0.5) for w in wrong[:10]}
    found = {w: m[0] for w, m in close.items() if m}
    if not found:
        return ""
    if len(wrong) == 1:
        return f"; did you mean {found[wrong[0]]!r}?"
    return "; did you mean " + ", ".join(f"{m!r} (for {w[:80]!r})" for w, m in found.items()) + "?"


_KINDS: tuple[type[RedoptError], ...] = (UnknownNameError, ValueRangeError, ShapeError, ResolverError, ConfigError)


def same_kind(error: BaseException, message: str) -> RedoptError:
    """A new error of the kind of ``error`` (one of this module's classes) with ``message``, e.g.
    the same message with the file and field in front; ConfigError for any other exception."""
    for kind in _KINDS:
        if isinstance(error, kind):
            return kind(message)
    return ConfigError(message)
