"""Baselines: the damped pseudo-inverse (l = 0) and Liegeois-style gradient projection of AMSIP."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from redopt.amsip_gradient import amsi_gradient_function, amsip_gradient
from redopt.errors import ConfigError
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from solvers.checks import number, optional_number

__all__ = ["Pinv", "Gradient", "MAX_GAIN_KP"]

Array = NDArray[np.float64]
MAX_GAIN_KP = 1e3
"""Largest hand position gain Kp [1/s] a resolver accepts (as a scenario's kp)."""


class Pinv(Resolver):
    """Resolved-rate control with the damped pseudo-inverse and no redundancy term (l = 0).

    Args:
        kp: Hand position gain Kp [1/s], in [0, 1000]; None takes the scenario's.
    """

    name = "pinv"
    stochastic = False

    def __init__(self, kp: float | None = None) -> None:
        self.kp = optional_number(kp, "kp", 0.0, MAX_GAIN_KP, unit="1/s")

    def step(self, obs: Observation) -> Command:
        return Command(law=ResolvedRateLaw(obs, self.kp if self.kp is not None else self.scenario.kp))


class Gradient(Resolver):
    """Gradient projection: l = gain * grad AMSIP(q(t)), held over the period (Liegeois 1977).

    Args:
        gain: Step gain k [rad^2/s per unit of AMSIP]; l = k grad AMSIP [rad/s].
        kp: Hand position gain Kp [1/s]; None takes the scenario's.
        gradient: "analytic" (CasADi gradient of the smooth AMSI plus the distance gradients
            -n^T J_witness of the closest pair of each link) or "fd" (central differences with
            step fd_step, batched).
        fd_step: Finite-difference step [rad]; FCL distances carry noise of about 1e-5 m near
            contact, so steps much below 1e-3 rad give noise, not slopes.
        max_speed: Cap on |l| [rad/s] (the redundancy term alone).
    """

    name = "gradient"
    stochastic = False

    def __init__(
        self,
        gain: float = 200.0,
        kp: float | None = None,
        gradient: Literal["analytic", "fd"] = "analytic",
        fd_step: float = 1e-3,
        max_speed: float = 1.0,
    ) -> None:
        self.gain = number(gain, "gain", 0.0, 1e6)
        self.kp = optional_number(kp, "kp", 0.0, MAX_GAIN_KP, unit="1/s")
        if gradient not in ("analytic", "fd"):
            raise ConfigError(f"gradient: expected 'analytic' or 'fd', got {gradient!r}")
        self.gradient = gradient
        self.fd_step = number(fd_step, "fd_step", 0.0, 1.0, unit="rad", low_open=True)
        self.max_speed = number(max_speed, "max_speed", 0.0, 100.0, unit="rad/s", low_open=True)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        if self.gradient == "analytic" and scenario.potential.combine != "product":
            raise ConfigError(
                f"gradient: 'analytic' supports the AMSIP combine mode 'product' only, the scenario uses "
                f"{scenario.potential.combine!r}; use gradient='fd'"
            )
        self._amsi_grad = amsi_gradient_function(scenario) if self.gradient == "analytic" else None

    def step(self, obs: Observation) -> Command:
        g = amsip_gradient(self.scenario, obs.q, self.fd_step, self._amsi_grad)
        l = self.gain * g
        n = np.linalg.norm(l)
        if n > self.max_speed:
            l *= self.max_speed / n
        kp = self.kp if self.kp is not None else self.scenario.kp
        return Command(law=ResolvedRateLaw(obs, kp, lambda t, q: l), info={"grad_norm": float(np.linalg.norm(g))})
