"""Hand-written range checks of the constructor arguments of a resolver that writes its own
``__init__`` (today ``solvers.qp``): ValueRangeError naming the parameter, the allowed range (with
its unit) and the value received. Resolvers that declare their settings
(``redopt.settings.setting``) are checked by the generic constructor instead; these go once the
last such ``__init__`` is converted."""

from __future__ import annotations

import math
from typing import Any

from redopt.errors import ConfigError, ValueRangeError

__all__ = ["number", "optional_number", "flag", "collision_distances"]


def _show(value: Any) -> str:
    try:
        text = repr(value)
    except ValueError:
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 60 else text[:55] + "..."


def number(
    value: Any, name: str, low: float, high: float, *, unit: str = "", low_open: bool = False, high_open: bool = False
) -> float:
    """``value`` as a float if it is a finite number in the interval low..high (open ends on
    request), else ValueRangeError: "name: expected a number in (low, high] unit, got value"."""
    left, right = "(" if low_open else "[", ")" if high_open else "]"
    allowed = f"{left}{low:g}, {high:g}{right}{' ' + unit if unit else ''}"
    try:
        v = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError, OverflowError):
        v = math.nan
    ok = math.isfinite(v) and (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
    if not ok:
        raise ValueRangeError(f"{name}: expected a finite number in {allowed}, got {_show(value)}")
    return v


def optional_number(value: Any, name: str, low: float, high: float, **kw: Any) -> float | None:
    """None stays None; anything else goes through :func:`number`."""
    return None if value is None else number(value, name, low, high, **kw)


def flag(value: Any, name: str) -> bool:
    """A bool setting (numpy bools too); ConfigError for anything else (``bool("false")`` is True)."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise ConfigError(f"{name}: expected true or false, got {_show(value)}")


def collision_distances(influence_distance: Any, safety_distance: Any) -> tuple[float, float]:
    """(influence, safety) distances [m] of a collision damper: 0 < safety < influence <= 10 m."""
    influence = number(influence_distance, "influence_distance", 0.0, 10.0, unit="m", low_open=True)
    safety = number(safety_distance, "safety_distance", 0.0, 10.0, unit="m")
    if safety >= influence:
        raise ConfigError(
            f"safety_distance: expected less than influence_distance ({influence_distance} m), got {safety_distance}"
        )
    return influence, safety
