"""Multi-Preview control (paper Eqs. 7-8) and the machinery it shares with predictive control.

At each period the 1-step GA (solvers.ga) finds, for the previewed targets r_d(t + i t~),
i = 1..p, shapes q~_d(t_i*) of an imaginary manipulator with maximal AMSIP; the null-space term
of Eq. (1) pulls the arm toward them::

    l(t) = Kv sum_i k_i (q~_d(t_i*) - q(t))            (Eq. 7 with weights k_i, Eq. 8 mask)

Weights: ``weights="normalised"`` (default, k_i = 1/p, METHOD.md section 4) or ``"literal"``
(k_i = 1: Eq. 7 as printed, which pulls toward the *sum* of p shapes minus q), or an explicit list.

Sampled data: with ``hold_redundancy=True`` (default) l is computed once at t from q(t) (and, for
the predictive law, q(t - h)) and held over the period, as a digital controller does; the tracking
part of the law is re-evaluated at the RK4 stages. ``False`` re-evaluates l at the stages with the
stage's q (GA outputs and q(t - h) still held), a continuous null-space feedback.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redopt.amsip import amsip_from_distances
from redopt.errors import ShapeError, ValueRangeError
from redopt.manipulability import amsi
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from solvers.ga import GASettings, OneStepGA

__all__ = ["PreviewResolver", "MultiPreview"]

Array = NDArray[np.float64]


class PreviewResolver(Resolver):
    """Base of the paper's controllers: preview sampling, the GA, weights, mask, the law.

    Args:
        interval: Preview interval t~ [s].
        count: Number p of preview times.
        kv: Null-space gain Kv [1/s].
        weights: "normalised" (k_i = 1/p), "literal" (k_i = 1, Eq. 7 as printed) or p numbers.
        joints: Eq. (8): only joints 1..j use the redundancy (None: all).
        kp: Hand position gain Kp [1/s]; None takes the scenario's.
        hold_redundancy: Hold l over the period (sampled data) or re-evaluate it at RK4 stages.
        population: GA individuals per preview time.
        elite: GA elite count.
        tournament: GA tournament size.
        crossover_rate: GA probability of blend crossover.
        blend_alpha: GA BLX-alpha.
        mutation_rate: GA per-gene mutation probability.
        mutation_sigma: GA mutation standard deviation [rad].
        immigrants: GA immigrants per generation (current q, then random).
        ik_iterations: GA repair iterations.
        generations_per_step: GA generations per control call (1: the 1-step GA).
    """

    def __init__(
        self,
        interval: float = 0.3,
        count: int = 3,
        kv: float = 0.3,
        weights: str | Sequence[float] = "normalised",
        joints: int | None = None,
        kp: float | None = None,
        hold_redundancy: bool = True,
        population: int = 30,
        elite: int = 2,
        tournament: int = 3,
        crossover_rate: float = 0.9,
        blend_alpha: float = 0.3,
        mutation_rate: float = 0.15,
        mutation_sigma: float = 0.1,
        immigrants: int = 2,
        ik_iterations: int = 3,
        generations_per_step: int = 1,
    ) -> None:
        if not (np.isfinite(interval) and interval > 0):
            raise ValueRangeError(f"interval: expected a preview interval t~ > 0 [s], got {interval}")
        if int(count) != count or count < 1:
            raise ValueRangeError(f"count: expected a number p >= 1 of preview times, got {count}")
        if not (np.isfinite(kv) and kv >= 0):
            raise ValueRangeError(f"kv: expected a gain >= 0 [1/s], got {kv}")
        self.interval, self.count, self.kv = float(interval), int(count), float(kv)
        if isinstance(weights, str):
            if weights not in ("normalised", "literal"):
                raise ValueRangeError(
                    f"weights: expected 'normalised', 'literal' or {self.count} numbers, got {weights!r}"
                )
            self.weights: str | tuple[float, ...] = weights
        else:
            w = tuple(float(x) for x in weights)
            if len(w) != self.count:
                raise ShapeError(
                    f"weights: expected {self.count} weights (one per preview time, count = {self.count}), got {len(w)}"
                )
            self.weights = w
        if joints is not None and int(joints) != joints:
            raise ValueRangeError(f"joints: expected the number j of joints 1..j that use the redundancy, got {joints}")
        self.joints = None if joints is None else int(joints)
        self.kp = kp
        self.hold_redundancy = bool(hold_redundancy)
        self.population, self.elite, self.tournament = population, elite, tournament
        self.crossover_rate, self.blend_alpha = crossover_rate, blend_alpha
        self.mutation_rate, self.mutation_sigma, self.immigrants = mutation_rate, mutation_sigma, immigrants
        self.ik_iterations, self.generations_per_step = ik_iterations, generations_per_step
        self.ga_settings = GASettings(
            population=population,
            elite=elite,
            tournament=tournament,
            crossover_rate=crossover_rate,
            blend_alpha=blend_alpha,
            mutation_rate=mutation_rate,
            mutation_sigma=mutation_sigma,
            immigrants=immigrants,
            ik_iterations=ik_iterations,
            generations_per_step=generations_per_step,
        )

    @property
    def k(self) -> Array:
        """Weights k_i (p,)."""
        if self.weights == "normalised":
            return np.full(self.count, 1.0 / self.count, dtype=np.float64)
        if self.weights == "literal":
            return np.ones(self.count, dtype=np.float64)
        return np.asarray(self.weights, dtype=np.float64)

    @property
    def horizons(self) -> Array:
        """i t~ for i = 1..p [s]."""
        return self.interval * np.arange(1, self.count + 1, dtype=np.float64)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        n = scenario.robot.dof
        if self.joints is not None and not 1 <= self.joints <= n:
            raise ValueRangeError(f"joints: expected 1 <= j <= {n}, got {self.joints}")
        self.mask = np.zeros(n) if self.joints is not None else np.ones(n)
        if self.joints is not None:
            self.mask[: self.joints] = 1.0
        world, opts = scenario.world, scenario.potential

        def fitness(Q: Array) -> Array:
            d = world.distances_batch(Q, method="analytic")
            return amsip_from_distances(world, amsi(scenario.robot, Q), d, opts)

        self.ga = OneStepGA(scenario.robot, fitness, self.count, self.ga_settings, rng)

    def shapes(self, obs: Observation) -> tuple[Array, dict[str, Any]]:
        """The imaginary manipulator's shapes q~_d(t_i*) (p, dof) for this period, and logs."""
        targets, visible = obs.preview(self.interval, self.count)
        res = self.ga.step(obs.q, targets)
        info = {
            "q_tilde": res.best,
            "ga_best_fitness": res.best_fitness,
            "ga_mean_fitness": res.mean_fitness,
            "ga_switched": res.switched,
            "preview_visible": visible,
        }
        return res.best, info

    def reference(self, obs: Observation, q: Array) -> Array:
        """What each shape is compared with: q(t) for Multi-Preview, (p, dof) or (dof,)."""
        return q

    def step(self, obs: Observation) -> Command:
        q_tilde, info = self.shapes(obs)
        k, kv, mask = self.k, self.kv, self.mask

        def redundancy(t: float, q: Array) -> Array:
            diff = q_tilde - self.reference(obs, q)
            return kv * mask * np.tensordot(k, diff, axes=1)

        if self.hold_redundancy:
            l_held = redundancy(obs.t, obs.q)
            law_l = lambda t, q: l_held  # noqa: E731
        else:
            law_l = redundancy
        info.update(self.extra_info(obs))
        kp = self.kp if self.kp is not None else self.scenario.kp
        return Command(law=ResolvedRateLaw(obs, kp, law_l), info=info)

    def extra_info(self, obs: Observation) -> dict[str, Any]:
        return {}


class MultiPreview(PreviewResolver):
    """Multi-Preview control, Eqs. (7)-(8): l = Kv sum_i k_i (q~_d(t + i t~) - q(t))."""

    name = "multipreview"
