"""Bounds on what a scenario or suite file may ask of the machine, checked at load time.

Files from others are untrusted: a suite of 10^6 cases or a scenario of 10^12 steps is refused up
front (``ConfigRangeError``, a ``ConfigError``; exit status 2) instead of running for a day. Each
bound can be raised for one command with the CLI flag named here (``--max-cases``,
``--max-steps``), or in Python with :func:`raised`.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator
from dataclasses import dataclass, fields, replace

from .errors import UnknownNameError, ValueRangeError

__all__ = ["Limits", "current", "raised", "check_name", "NAME_PATTERN"]

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}$")
"""Names (scenario, suite, resolver) may become parts of file paths: letters, digits, ``_ . + -``,
not starting with a dot, at most 64 characters."""


@dataclass(frozen=True)
class Limits:
    """Load-time bounds.

    Attributes:
        max_cases: Cases one suite may expand to (``--max-cases``).
        max_steps: Control periods one case may run, duration / h (``--max-steps``).
    """

    max_cases: int = 5000
    max_steps: int = 100_000


class _Current:
    def __init__(self) -> None:
        self.limits = Limits()


_CURRENT = _Current()


def current() -> Limits:
    """The bounds in force."""
    return _CURRENT.limits


@contextlib.contextmanager
def raised(**bounds: int) -> Iterator[Limits]:
    """Within the block, the given bounds replace the defaults, e.g. ``raised(max_cases=10**6)``
    (UnknownNameError for another name, ValueRangeError for a bound below 1)."""
    names = [f.name for f in fields(Limits)]
    for name, value in bounds.items():
        if name not in names:
            raise UnknownNameError(f"limits: unknown bound {name!r}; valid: {', '.join(names)}")
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueRangeError(f"limits: {name}: expected a whole number >= 1, got {value!r}")
    previous = _CURRENT.limits
    _CURRENT.limits = replace(previous, **bounds)
    try:
        yield _CURRENT.limits
    finally:
        _CURRENT.limits = previous


def check_name(value: str) -> str | None:
    """None if ``value`` is a safe name, else the reason it is not."""
    if NAME_PATTERN.match(value):
        return None
    return (
        f"{value!r} is not a valid name: use 1-64 letters, digits and _ . + - , not starting with "
        "a dot (names become parts of file paths)"
    )
