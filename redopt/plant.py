"""Plants: how the arm turns the commanded joint velocity into motion.

* ``ideal``: the joints move at the commanded velocity, q' = u.
* ``servo_lag``: a joint velocity servo with lag, first order ``v' = (u - v) / tau`` or second
  order critically damped ``v'' = (u - v) / tau^2 - 2 v' / tau``; q' = v. Default tau = 0.05 s.
  It emulates the arm's dynamics that the first-order prediction does not model (docs/method.md section 6).

Limits: the command is clipped to the joint speed limits, and the plant's velocity state too;
after each period the joint angles are clipped into their limits (and, for ``servo_lag``, the
velocity into the limit is zeroed). The simulator counts the periods where either acted.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import require_positive
from .errors import UnknownNameError, ValueRangeError

__all__ = ["Plant", "Ideal", "ServoLag", "make_plant", "read_plant_table", "PLANTS", "PLANT_KEYS"]

Array = NDArray[np.float64]


class Plant(abc.ABC):
    """A plant's state is a flat vector whose first dof entries are q."""

    name: str

    @abc.abstractmethod
    def initial_state(self, q0: Array) -> Array:
        """The state at rest at q0."""

    @abc.abstractmethod
    def derivative(self, x: Array, u: Array) -> Array:
        """dx/dt for state x and (clipped) joint velocity command u."""

    def velocity(self, x: Array, dof: int) -> Array:
        """Joint velocity of state x [rad/s]."""
        return x[dof : 2 * dof] if x.size > dof else np.full(dof, np.nan)

    def apply_limits(self, x: Array, lower: Array, upper: Array, vmax: Array) -> tuple[Array, bool]:
        """Clip q (and velocity states) into the limits; return the new state and whether any limit acted."""
        dof = lower.size
        q = x[:dof]
        qc = np.clip(q, lower, upper)
        hit = bool(np.any(qc != q))
        x = x.copy()
        x[:dof] = qc
        return x, hit

    def params(self) -> dict[str, Any]:
        return {}


class Ideal(Plant):
    """Perfect velocity tracking."""

    name = "ideal"

    def initial_state(self, q0: Array) -> Array:
        return np.array(q0, dtype=float)

    def derivative(self, x: Array, u: Array) -> Array:
        return u

    def velocity(self, x: Array, dof: int) -> Array:  # noqa: ARG002 - no velocity state
        return np.full(dof, np.nan)


@dataclass(frozen=True)
class ServoLag(Plant):
    """Joint velocity servo with lag (first or second order, time constant tau [s])."""

    tau: float = 0.05
    order: int = 1
    name = "servo_lag"

    def __post_init__(self) -> None:
        require_positive(self.tau, "plant.tau")
        if self.order not in (1, 2):
            raise ValueRangeError(f"plant.order: expected 1 or 2, got {self.order!r}")

    def initial_state(self, q0: Array) -> Array:
        return np.concatenate([q0, np.zeros(q0.size * self.order)])

    def derivative(self, x: Array, u: Array) -> Array:
        n = u.size
        v = x[n : 2 * n]
        if self.order == 1:
            return np.concatenate([v, (u - v) / self.tau])
        a = x[2 * n :]
        return np.concatenate([v, a, (u - v) / self.tau**2 - 2 * a / self.tau])

    def apply_limits(self, x: Array, lower: Array, upper: Array, vmax: Array) -> tuple[Array, bool]:
        x, hit = super().apply_limits(x, lower, upper, vmax)
        n = lower.size
        q, v = x[:n], x[n : 2 * n]
        vc = np.clip(v, -vmax, vmax)
        outward = ((q <= lower) & (vc < 0)) | ((q >= upper) & (vc > 0))
        vc = np.where(outward, 0.0, vc)
        hit = hit or bool(np.any(vc != v))
        x[n : 2 * n] = vc
        if self.order == 2:
            x[2 * n :] = np.where(outward, 0.0, x[2 * n :])
        return x, hit

    def params(self) -> dict[str, Any]:
        return {"tau": self.tau, "order": self.order}


TAU_RANGE = (1e-4, 10.0)
"""Allowed servo time constant tau in a file [s]."""
PLANTS = ("ideal", "servo_lag")
PLANT_KEYS = ("type", "tau", "order")


def read_plant_table(t: Any, default_type: str | None = None) -> dict[str, Any]:
    """The plant of a TOML table (a ``redopt.config.Table``) as ``{"type": ..., params}``."""
    kind = t.string("type", default_type if default_type is not None else ..., PLANTS)
    spec: dict[str, Any] = {"type": kind}
    if kind == "servo_lag":
        spec["tau"] = t.number("tau", 0.05, positive=True, minimum=TAU_RANGE[0], maximum=TAU_RANGE[1], unit="s")
        spec["order"] = t.integer("order", 1, minimum=1)
        if spec["order"] > 2:
            raise t.out_of_range("order", f"expected 1 or 2, got {spec['order']}")
    t.done()
    return spec


def make_plant(name: str, source: str = "plant", **params: Any) -> Plant:
    """Build a plant by name (``ideal`` or ``servo_lag``) with its parameters."""
    if name == "ideal":
        if params:
            raise UnknownNameError(f"{source}: plant 'ideal' takes no parameters, got {sorted(params)}")
        return Ideal()
    if name == "servo_lag":
        unknown = sorted(set(params) - {"tau", "order"})
        if unknown:
            raise UnknownNameError(f"{source}: plant 'servo_lag': unknown parameter(s) {unknown}; valid: tau, order")
        return ServoLag(**params)
    raise UnknownNameError(f"{source}: unknown plant {name!r}; valid plants: {', '.join(PLANTS)}")
