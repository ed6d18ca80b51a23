"""First-order predictive control (paper Eqs. 9-13)::

    l(t) = Kv sum_i k_i (q~_d(t_i*) - q^(t_i*)),   q^ from a predictor (Eq. 13 by default)

With sum k_i = 1 and Eq. (13) this is the Multi-Preview law plus a null-space damping
-Kv tau qdot_bd, tau = t~ sum_i i k_i, qdot_bd the backward difference (docs/method.md section 5). The
sampled loop (l held over the period) is stable only for Kv < 1 / (tau + h/2); a larger Kv is
accepted with a warning that names the bound.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redopt.errors import UnknownNameError
from redopt.prediction import PREDICTORS, make_predictor
from redopt.resolver import Observation, setting
from redopt.scenario import Scenario
from solvers.multipreview import PreviewResolver

__all__ = ["Predictive", "StabilityWarning", "kv_bound"]

Array = NDArray[np.float64]


class StabilityWarning(UserWarning):
    """Kv is beyond the stability bound of the sampled predictive loop."""


def kv_bound(interval: float, weights: Array, h: float) -> float:
    """1 / (tau + h/2) with tau = t~ sum_i i k_i [1/s] (docs/method.md section 5)."""
    tau = interval * float(np.sum(np.arange(1, len(weights) + 1) * weights))
    return 1.0 / (tau + h / 2)


class Predictive(PreviewResolver):
    """First-order predictive control, Eqs. (9)-(13): Multi-Preview control's settings and a predictor."""

    name = "predictive"

    predictor: str = setting(
        '"first_order" (Eq. 13) or "hold" (which gives Multi-Preview control)',
        default="first_order",
        choices=tuple(PREDICTORS),
    )

    def check_settings(self) -> None:
        super().check_settings()
        if self.weights == "printed":
            raise UnknownNameError(
                'weights: "printed" is Eq. 7 (Multi-Preview), which prints no weights; Eq. 9 prints k_i: '
                'give "normalised", "unit" or p numbers'
            )
        self._predictor = make_predictor(self.predictor)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        bound = kv_bound(self.interval, self.k, scenario.h)
        if self.kv >= bound and self.hold_redundancy and self.predictor == "first_order":
            warnings.warn(
                f"predictive: kv = {self.kv:g} 1/s is at or beyond the stability bound {bound:.3f} 1/s of the "
                f"sampled loop (t~ = {self.interval:g} s, h = {scenario.h:g} s); expect growing oscillations",
                StabilityWarning,
                stacklevel=2,
            )

    def reference(self, obs: Observation, q: Array) -> Array:
        return self._predictor.predict(q, obs.q_prev, obs.h, self.horizons)

    def extra_info(self, obs: Observation) -> dict[str, Any]:
        return {"q_hat": self._predictor.predict(obs.q, obs.q_prev, obs.h, self.horizons)}
