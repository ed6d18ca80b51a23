"""Configuration predictors: q^(t + tau) from what the controller knows at t (paper Eqs. 10-13).

* ``first_order`` (default, Eq. 13): q^(t + tau) = (1 + tau / h) q(t) - (tau / h) q(t - h), the
  first-order Taylor expansion with the backward difference (q(t) - q(t - h)) / h as velocity.
  Exact for motion linear in time. It does not model the arm's dynamics.
* ``hold``: q^(t + tau) = q(t) (no prediction; the predictive law then equals Multi-Preview).
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import UnknownNameError

__all__ = ["Predictor", "FirstOrder", "Hold", "make_predictor", "PREDICTORS"]

Array = NDArray[np.float64]


class Predictor(abc.ABC):
    """Predicts future configurations from q(t) and q(t - h)."""

    name: str

    @abc.abstractmethod
    def predict(self, q: Array, q_prev: Array, h: float, horizons: Array) -> Array:
        """q^(t + tau_i) for horizons tau_i [s] (p,): shape (p, dof)."""


class FirstOrder(Predictor):
    """Eq. (13)."""

    name = "first_order"

    def predict(self, q: Array, q_prev: Array, h: float, horizons: Array) -> Array:
        c = (np.asarray(horizons, dtype=float) / h)[:, None]
        return (1.0 + c) * q - c * q_prev


class Hold(Predictor):
    """q^ = q(t)."""

    name = "hold"

    def predict(self, q: Array, q_prev: Array, h: float, horizons: Array) -> Array:
        return np.broadcast_to(q, (len(horizons), q.size)).copy()


PREDICTORS: dict[str, type[Predictor]] = {"first_order": FirstOrder, "hold": Hold}


def make_predictor(name: str, **params: Any) -> Predictor:
    """A predictor by name (``first_order`` or ``hold``)."""
    if name not in PREDICTORS:
        raise UnknownNameError(f"predictor: unknown name {name!r}; valid: {', '.join(PREDICTORS)}")
    return PREDICTORS[name](**params)
