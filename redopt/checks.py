"""Argument checks shared by the public API: shapes and finite values, with messages that name
the argument, what was received and what is expected."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ShapeError, ValueRangeError

__all__ = ["as_configuration", "as_vector", "require_positive"]


def as_configuration(q: Any, dof: int, name: str = "q") -> NDArray[np.float64]:
    """Return ``q`` as a float array of shape (dof,) or (..., dof), or raise.

    Raises ShapeError when the last axis is not ``dof`` long and ValueRangeError on NaN/inf.
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError(f"{name}: expected a numeric array of shape (..., {dof}), got {q!r}") from e
    if arr.ndim == 0 or arr.shape[-1] != dof:
        raise ShapeError(f"{name}: expected shape ({dof},) or (..., {dof}) [rad], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueRangeError(f"{name}: every joint angle must be finite, got {arr!r}")
    return arr


def as_vector(x: Any, length: int, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a finite float vector of exactly ``length`` entries, or raise."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError(f"{name}: expected {length} numbers, got {x!r}") from e
    if arr.shape != (length,):
        raise ShapeError(f"{name}: expected shape ({length},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueRangeError(f"{name}: every entry must be finite, got {arr.tolist()}")
    return arr


def require_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (>= 0 with ``allow_zero``), else raise."""
    v = float(value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueRangeError(f"{name}: expected a finite number {bound}, got {value!r}")
    return v
