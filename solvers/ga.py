"""The 1-step GA (docs/method.md section 4): one generation per control call on a time-varying fitness,
populations carried across calls.

For each preview index i there is one population of joint vectors (real-coded, within limits).
Each call breeds a new generation from the last one (elitism, tournament selection, blend
crossover, Gaussian mutation, immigrants: the current q and random configurations), repairs every
individual onto its current hand target by a few damped-least-squares IK iterations (written back,
Lamarckian), and evaluates fitness = AMSIP where the repaired hand is within ``hand_tolerance`` of
the target and the limits hold, else 0. All populations are evaluated in one batch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from redopt.errors import ValueRangeError
from redopt.ik import solve_position
from redopt.robot import Robot

__all__ = ["GASettings", "GAStep", "OneStepGA"]

Array = NDArray[np.float64]
Fitness = Callable[[Array], Array]
"""AMSIP-like score of configurations (..., dof) -> (...)."""


@dataclass(frozen=True)
class GASettings:
    """Operators and rates of the 1-step GA.

    Attributes:
        population: Individuals per population.
        elite: Best individuals copied unchanged into the next generation.
        tournament: Tournament size of parent selection.
        crossover_rate: Probability that a child is a blend of two parents (else a copy of one).
        blend_alpha: BLX-alpha: each gene of a child is drawn uniformly from the parents' interval
            widened by alpha times its length on both sides.
        mutation_rate: Probability that a gene is mutated.
        mutation_sigma: Standard deviation of a Gaussian mutation [rad].
        immigrants: Individuals replaced every generation: the first by the current q(t), the
            others by uniform random configurations.
        init_sigma: Spread of the first population around q(0) [rad].
        ik_iterations: DLS iterations of the repair onto the hand target.
        ik_damping: Damping of the repair [m].
        hand_tolerance: Hand error [m] above which an individual's fitness is 0.
        generations_per_step: Generations per control call (1: the 1-step GA).
        switch_threshold: Largest joint change [rad] of the best individual between calls that
            still counts as the same basin.
    """

    population: int = 30
    elite: int = 2
    tournament: int = 3
    crossover_rate: float = 0.9
    blend_alpha: float = 0.3
    mutation_rate: float = 0.15
    mutation_sigma: float = 0.1
    immigrants: int = 2
    init_sigma: float = 0.3
    ik_iterations: int = 3
    ik_damping: float = 0.05
    hand_tolerance: float = 1e-3
    generations_per_step: int = 1
    switch_threshold: float = 0.25

    def __post_init__(self) -> None:
        for name, low, high in _WHOLE:  # ranges of the whole-number fields
            v = getattr(self, name)
            try:
                whole = not isinstance(v, bool) and int(v) == v
            except (TypeError, ValueError, OverflowError):
                whole = False
            if not whole:
                raise ValueRangeError(f"{name}: expected a whole number in [{low}, {high}], got {v!r}")
            if not low <= v <= high:
                bound = f"at least {low}" if v < low else f"at most {high}"
                raise ValueRangeError(f"{name}: expected {bound} (a whole number in [{low}, {high}]), got {v}")
        for name in ("crossover_rate", "mutation_rate", "blend_alpha", "mutation_sigma", "init_sigma"):
            v = getattr(self, name)
            try:
                float(v)
            except (TypeError, ValueError, OverflowError) as e:
                raise ValueRangeError(f"{name}: expected a number, got {v!r}") from e
        if self.population < 2:
            raise ValueRangeError(f"population: expected at least 2 individuals, got {self.population}")
        if not 0 <= self.elite < self.population:
            raise ValueRangeError(f"elite: expected 0 <= elite < population ({self.population}), got {self.elite}")
        if not 0 <= self.immigrants <= self.population - self.elite:
            raise ValueRangeError(
                f"immigrants: expected 0 <= immigrants <= population - elite ({self.population - self.elite}), "
                f"got {self.immigrants}"
            )
        if not 1 <= self.tournament <= self.population:
            raise ValueRangeError(
                f"tournament: expected a size in [1, population ({self.population})], got {self.tournament}"
            )
        for name in ("crossover_rate", "mutation_rate"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueRangeError(f"{name}: expected a probability in [0, 1], got {v}")
        bounds: tuple[tuple[str, float], ...] = (
            ("blend_alpha", 10.0),
            ("mutation_sigma", 10.0),
            ("init_sigma", 10.0),
            ("ik_damping", 10.0),
            ("switch_threshold", 100.0),
        )
        for name, top in bounds:
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 <= v <= top):
                raise ValueRangeError(f"{name}: expected a number in [0, {top:g}], got {v}")
        if not (np.isfinite(self.hand_tolerance) and 0 < self.hand_tolerance <= 1):
            raise ValueRangeError(f"hand_tolerance: expected a number in (0, 1] [m], got {self.hand_tolerance}")


_WHOLE = (
    ("population", 2, 10_000),
    ("elite", 0, 10_000),
    ("tournament", 1, 10_000),
    ("immigrants", 0, 10_000),
    ("ik_iterations", 0, 1000),
    ("generations_per_step", 1, 100),
)
"""GASettings' whole-number fields and their ranges."""


@dataclass(frozen=True)
class GAStep:
    """Result of one call: per population, the best individual (P, dof), its fitness (P,), the
    mean fitness (P,), and whether the best switched basin since the last call (P,)."""

    best: Array
    best_fitness: Array
    mean_fitness: Array
    switched: NDArray[np.bool_]


class OneStepGA:
    """P populations of ``settings.population`` individuals, one generation per :meth:`step`.

    Args:
        robot: The arm (limits and kinematics of the repair).
        fitness: Scores of repaired configurations (..., dof) -> (...), e.g. AMSIP.
        count: Number of populations P (one per preview time).
        settings: Operators and rates.
        rng: The run's random generator.
    """

    def __init__(
        self, robot: Robot, fitness: Fitness, count: int, settings: GASettings, rng: np.random.Generator
    ) -> None:
        if count < 1:
            raise ValueRangeError(f"count: expected at least one population, got {count}")
        self.robot, self.fitness_fn, self.count, self.s, self.rng = robot, fitness, count, settings, rng
        self.pop: Array | None = None  # (P, N, dof)
        self.fit: Array | None = None  # (P, N)
        self._best: Array | None = None

    def evaluate(self, Q: Array, targets: Array) -> tuple[Array, Array]:
        """Repair Q (P, N, dof) onto targets (P, 3) and score; returns (repaired Q, fitness)."""
        tgt = np.broadcast_to(targets[:, None, :], Q.shape[:-1] + (3,))
        res = solve_position(self.robot, tgt, Q, iterations=self.s.ik_iterations, tol=1e-7, damping=self.s.ik_damping)
        Q = res.q
        ok = (res.error < self.s.hand_tolerance) & self.robot.within_limits(Q)
        fit = np.zeros(Q.shape[:-1])
        if np.any(ok):
            fit[ok] = self.fitness_fn(Q[ok])
        return Q, fit

    def _initial(self, q: Array) -> Array:
        s, n, P = self.s, self.robot.dof, self.count
        pop = q + self.rng.normal(0.0, s.init_sigma, (P, s.population, n))
        pop[:, 0] = q
        return np.clip(pop, self.robot.lower, self.robot.upper)

    def _breed(self, pop: Array, fit: Array, q: Array) -> Array:
        s, rng, (P, N, n) = self.s, self.rng, pop.shape
        order = np.argsort(-fit, axis=1, kind="stable")
        elites = np.take_along_axis(pop, order[:, : s.elite, None], axis=1)
        n_children = N - s.elite - s.immigrants
        # tournaments: the fittest of `tournament` random individuals, for two parents per child
        picks = rng.integers(0, N, (P, n_children, 2, s.tournament))
        cand_fit = fit[np.arange(P)[:, None, None, None], picks]
        winners = np.take_along_axis(picks, np.argmax(cand_fit, axis=-1)[..., None], axis=-1)[..., 0]  # (P, C, 2)
        parents = pop[np.arange(P)[:, None, None], winners]  # (P, C, 2, n)
        a, b = parents[:, :, 0], parents[:, :, 1]
        u = rng.uniform(-s.blend_alpha, 1 + s.blend_alpha, (P, n_children, n))
        blend = rng.random((P, n_children, 1)) < s.crossover_rate
        children = np.where(blend, a + u * (b - a), a)
        mutate = rng.random((P, n_children, n)) < s.mutation_rate
        children = children + mutate * rng.normal(0.0, s.mutation_sigma, (P, n_children, n))
        immigrants = self.robot.random_configurations(rng, (P, s.immigrants))
        if s.immigrants:
            immigrants[:, 0] = q
        new = np.concatenate([elites, children, immigrants], axis=1)
        return np.clip(new, self.robot.lower, self.robot.upper)

    def step(self, q: Array, targets: Array) -> GAStep:
        """One control call: ``generations_per_step`` generations on the targets (P, 3) [m], from the
        current configuration q (dof,) [rad]."""
        targets = np.asarray(targets, dtype=float).reshape(self.count, 3)
        if self.pop is None or self.fit is None:
            self.pop, self.fit = self.evaluate(self._initial(q), targets)
        for _ in range(self.s.generations_per_step):
            self.pop, self.fit = self.evaluate(self._breed(self.pop, self.fit, q), targets)
        idx = np.argmax(self.fit, axis=1)
        best = self.pop[np.arange(self.count), idx]
        switched = (
            np.zeros(self.count, bool)
            if self._best is None
            else np.max(np.abs(best - self._best), axis=1) > self.s.switch_threshold
        )
        self._best = best.copy()
        return GAStep(best, self.fit[np.arange(self.count), idx], self.fit.mean(axis=1), switched)
