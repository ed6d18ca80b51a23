"""Multi-Preview control (paper Eqs. 7-8) and the machinery it shares with predictive control.

At each period the 1-step GA (solvers.ga) finds, for the previewed targets r_d(t + i t~),
i = 1..p, shapes q~_d(t_i*) of an imaginary manipulator with maximal AMSIP; the null-space term
of Eq. (1) pulls the arm toward them::

    l(t) = Kv sum_i k_i (q~_d(t_i*) - q(t))            (Eq. 7 with weights k_i, Eq. 8 mask)

Weights: ``weights="normalised"`` (default, k_i = 1/p, docs/method.md section 4) or ``"literal"``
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
from solvers.checks import optional_number
from solvers.ga import GASettings, OneStepGA
from solvers.pinv import MAX_GAIN_KP

__all__ = ["PreviewResolver", "MultiPreview", "MAX_PREVIEWS"]

Array = NDArray[np.float64]
MAX_PREVIEWS = 100
"""Most preview times p (one GA population each)."""


class PreviewResolver(Resolver):
    """Base of the paper's controllers: preview sampling, the GA, weights, mask, the law.

    Args:
        interval: Preview interval t~ [s], in (0, 10].
        count: Number p of preview times, 1 .. 100.
        kv: Null-space gain Kv [1/s], in [0, 1000].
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
        try:
            interval_ok = bool(np.isfinite(interval) and 0 < interval <= 10.0)
        except TypeError:
            interval_ok = False
        if not interval_ok:
            raise ValueRangeError(f"interval: expected a preview interval t~ > 0 and <= 10 [s], got {interval!r}")
        try:
            count_ok = int(count) == count and 1 <= count <= MAX_PREVIEWS
        except (TypeError, ValueError, OverflowError):
            count_ok = False
        if not count_ok:
            raise ValueRangeError(
                f"count: expected a number p >= 1 and <= {MAX_PREVIEWS} of preview times, got {count!r}"
            )
        try:
            kv_ok = bool(np.isfinite(kv) and 0 <= kv <= 1e3)
        except TypeError:
            kv_ok = False
        if not kv_ok:
            raise ValueRangeError(f"kv: expected a gain >= 0 and <= 1000 [1/s], got {kv!r}")
        self.interval, self.count, self.kv = float(interval), int(count), float(kv)
        if isinstance(weights, str):
            if weights not in ("normalised", "literal"):
                raise ValueRangeError(
                    f"weights: expected 'normalised', 'literal' or {self.count} numbers, got {weights!r}"
                )
            self.weights: str | tuple[float, ...] = weights
        else:
            try:
                w = tuple(float(x) for x in weights)
            except (TypeError, ValueError, OverflowError) as e:
                raise ValueRangeError(f"weights: expected {self.count} finite numbers, got {weights!r}") from e
            if len(w) != self.count:
                raise ShapeError(
                    f"weights: expected {self.count} weights (one per preview time, count = {self.count}), got {len(w)}"
                )
            if not all(np.isfinite(x) for x in w):
                raise ValueRangeError(f"weights: expected finite numbers, got {list(w)}")
            self.weights = w
        if joints is not None:
            try:
                joints_ok = int(joints) == joints and 1 <= joints <= 64
            except (TypeError, ValueError, OverflowError):
                joints_ok = False
            if not joints_ok:
                raise ValueRangeError(
                    f"joints: expected the number j in [1, dof] of joints 1..j that use the redundancy, got {joints!r}"
                )
        self.joints = None if joints is None else int(joints)
        self.kp = optional_number(kp, "kp", 0.0, MAX_GAIN_KP, unit="1/s")
        if not isinstance(hold_redundancy, bool | np.bool_):
            raise ValueRangeError(f"hold_redundancy: expected true or false, got {hold_redundancy!r}")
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
