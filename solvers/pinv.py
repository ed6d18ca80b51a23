"""Baselines: the damped pseudo-inverse (l = 0) and Liegeois-style gradient projection of AMSIP."""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from redopt.amsip_gradient import AmsipGradientKernel, amsi_gradient_function, amsip_gradient
from redopt.errors import ConfigError
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import KP_SETTING, MAX_GAIN_KP, Command, Observation, Resolver, setting
from redopt.scenario import Scenario

__all__ = ["Pinv", "Gradient", "MAX_GAIN_KP"]

Array = NDArray[np.float64]


class Pinv(Resolver):
    """Resolved-rate control with the damped pseudo-inverse and no redundancy term (l = 0)."""

    name = "pinv"
    stochastic = False

    kp: float | None = KP_SETTING

    def step(self, obs: Observation) -> Command:
        return Command(law=ResolvedRateLaw(obs, self.hand_gain))


class Gradient(Resolver):
    """Gradient projection: l = gain * grad AMSIP(q(t)), held over the period (Liegeois 1977)."""

    name = "gradient"
    geometry = "sdf"
    stochastic = False

    gain: float = setting(
        "Step gain k; l = k grad AMSIP [rad/s]", default=200.0, unit="rad^2/s per unit of AMSIP", low=0.0, high=1e6
    )
    kp: float | None = KP_SETTING
    gradient: Literal["analytic", "fd"] = setting(
        '"analytic" (CasADi gradient of the smooth AMSI plus the distance gradients -n^T J_witness of '
        'the closest pair of each link) or "fd" (central differences with step fd_step, batched)',
        default="analytic",
    )
    fd_step: float = setting(
        'Central-difference step of gradient="fd"',
        default=1e-3,
        unit="rad",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    max_speed: float = setting(
        "Cap on |l| (the redundancy term alone)", default=1.0, unit="rad/s", low=0.0, high=100.0, low_open=True
    )
    kernel: Literal["compiled", "numpy"] = setting(
        'gradient="analytic" from "compiled" code (the geometry kernel\'s exact distances and their gradients, '
        'the compiled AMSI gradient: the numbers of the QP) or "numpy" (FK, the SDF distances with the broad '
        "phase, CasADi's virtual machine); equal to round-off",
        default="compiled",
    )

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        if self.gradient == "analytic" and scenario.potential.combine != "product":
            raise ConfigError(
                f"gradient: 'analytic' supports the AMSIP combine mode 'product' only, the scenario uses "
                f"{scenario.potential.combine!r}; use gradient='fd'"
            )
        self._amsi_grad = amsi_gradient_function(scenario) if self.gradient == "analytic" else None
        self._kernel: AmsipGradientKernel | None = None
        # a dynamic scene's bodies move: the compiled kernel has them baked in, so the numpy path serves
        if self._amsi_grad is not None and self.kernel == "compiled" and not scenario.world.dynamic:
            self._kernel = AmsipGradientKernel(scenario, label=f"the AMSIP gradient kernel for {scenario.name!r}")

    def step(self, obs: Observation) -> Command:
        if self._kernel is not None:
            g = self._kernel(obs.q)
        else:
            # a dynamic scene: AMSIP of the bodies as seen at t (obs.world), not as at reset
            scenario = replace(self.scenario, world=obs.world) if obs.dynamic else self.scenario
            g = amsip_gradient(scenario, obs.q, self.fd_step, self._amsi_grad)
        l = self.gain * g
        n = np.linalg.norm(l)
        if n > self.max_speed:
            l *= self.max_speed / n
        return Command(
            law=ResolvedRateLaw(obs, self.hand_gain, lambda t, q: l), info={"grad_norm": float(np.linalg.norm(g))}
        )
