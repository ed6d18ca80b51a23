"""The 1-step GA (docs/method.md section 4): one generation per control call on a time-varying fitness,
populations carried across calls.

For each preview index i there is one population of joint vectors (real-coded, within limits).
Each call breeds a new generation from the last one (elitism, tournament selection, blend
crossover, Gaussian mutation, immigrants: the current q and random configurations), repairs every
individual onto its current hand target (a pose task: its target pose, position and rotation) by a
few damped-least-squares IK iterations (written back, Lamarckian), and evaluates fitness = AMSIP
where the repaired hand is within ``hand_tolerance`` of the target (and ``angle_tolerance`` of its
rotation) and the limits hold, else 0. All populations are evaluated in one batch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from redopt.errors import ValueRangeError
from redopt.ik import solve_position, solve_task
from redopt.robot import Robot
from redopt.settings import Settings, setting

__all__ = ["GAOptions", "GASettings", "GAStep", "OneStepGA"]

Array = NDArray[np.float64]
Fitness = Callable[[Array], Array]
"""AMSIP-like score of configurations (..., dof) -> (...)."""
BatchEvaluation = Callable[[Array, Array, float, float, float], tuple[Array, Array]]
"""(Q (B, dof), targets (B, 3), tol, damping, hand_tolerance) -> (repaired Q, fitness (B,)): the
repair of ``solve_position`` and the fitness of every repaired individual, 0 for one off its
target or beyond a joint limit, in one call (e.g. ``solvers.ga_kernel.GAKernel``)."""


class GAOptions(Settings):
    """The settings of the 1-step GA that a resolver exposes (declared once here; the preview
    resolvers take them as their own settings and pass them on, see :meth:`GASettings.of`)."""

    population: int = setting("GA individuals per preview time", default=30, low=2, high=10_000)
    elite: int = setting(
        "GA elite count: the best individuals copied unchanged into the next generation (< population)",
        default=2,
        low=0,
        high=10_000,
    )
    tournament: int = setting("GA tournament size of parent selection (<= population)", default=3, low=1, high=10_000)
    crossover_rate: float = setting(
        "GA probability that a child is a blend of two parents (else a copy of one)", default=0.9, low=0.0, high=1.0
    )
    blend_alpha: float = setting(
        "GA BLX-alpha: each gene of a child is drawn uniformly from the parents' interval widened by "
        "alpha times its length on both sides",
        default=0.3,
        low=0.0,
        high=10.0,
    )
    mutation_rate: float = setting("GA per-gene mutation probability", default=0.15, low=0.0, high=1.0)
    mutation_sigma: float = setting(
        "GA standard deviation of a Gaussian mutation", default=0.1, unit="rad", low=0.0, high=10.0
    )
    immigrants: int = setting(
        "GA individuals replaced every generation: the first by the current q(t), the others by uniform "
        "random configurations (<= population - elite)",
        default=2,
        low=0,
        high=10_000,
    )
    ik_iterations: int = setting(
        "GA repair iterations (damped least squares onto the hand target)", default=3, low=0, high=1000
    )
    kernel: Literal["compiled", "numpy"] = setting(
        'GA evaluation of a position task: "compiled" (repair, AMSI and distances of the whole generation in '
        'one call of compiled code, solvers.ga_kernel; equal to round-off) or "numpy" (the numpy code)',
        default="compiled",
    )
    generations_per_step: int = setting(
        "GA generations per control call (1: the 1-step GA)", default=1, low=1, high=100
    )

    def check_settings(self) -> None:
        super().check_settings()
        if not self.elite < self.population:
            raise ValueRangeError(f"elite: expected 0 <= elite < population ({self.population}), got {self.elite}")
        if not self.immigrants <= self.population - self.elite:
            raise ValueRangeError(
                f"immigrants: expected 0 <= immigrants <= population - elite ({self.population - self.elite}), "
                f"got {self.immigrants}"
            )
        if not self.tournament <= self.population:
            raise ValueRangeError(
                f"tournament: expected a size in [1, population ({self.population})], got {self.tournament}"
            )


class GASettings(GAOptions):
    """Every setting of the 1-step GA: those a resolver exposes (:class:`GAOptions`) and the engine's own."""

    init_sigma: float = setting(
        "Spread of the first population around q(0)", default=0.3, unit="rad", low=0.0, high=10.0
    )
    ik_damping: float = setting("Damping of the repair", default=0.05, unit="m", low=0.0, high=10.0)
    hand_tolerance: float = setting(
        "Hand error above which an individual's fitness is 0", default=1e-3, unit="m", low=0.0, high=1.0, low_open=True
    )
    angle_tolerance: float = setting(
        "A pose task's hand orientation error above which an individual's fitness is 0",
        default=1e-3,
        unit="rad",
        low=0.0,
        high=3.2,
        low_open=True,
    )
    switch_threshold: float = setting(
        "Largest joint change of the best individual between calls that still counts as the same basin",
        default=0.25,
        unit="rad",
        low=0.0,
        high=100.0,
    )

    @classmethod
    def of(cls, options: GAOptions) -> GASettings:
        """The settings with ``options``' exposed values (e.g. a resolver's) and the engine's defaults."""
        return cls(**{k: getattr(options, k) for k in GAOptions.parameters()})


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
        batch: Repair and fitness of a whole generation of a position task in one call (None: numpy).
    """

    def __init__(
        self,
        robot: Robot,
        fitness: Fitness,
        count: int,
        settings: GASettings,
        rng: np.random.Generator,
        batch: BatchEvaluation | None = None,
    ) -> None:
        if count < 1:
            raise ValueRangeError(f"count: expected at least one population, got {count}")
        self.robot, self.fitness_fn, self.count, self.s, self.rng = robot, fitness, count, settings, rng
        self.pop: Array | None = None  # (P, N, dof)
        self.fit: Array | None = None  # (P, N)
        self._best: Array | None = None
        self.batch = batch

    def evaluate(self, Q: Array, targets: Array, rotations: Array | None = None) -> tuple[Array, Array]:
        """Repair Q (P, N, dof) onto targets (P, 3) (and, for a pose task, rotations (P, 3, 3)) and
        score; returns (repaired Q, fitness)."""
        tgt = np.broadcast_to(targets[:, None, :], Q.shape[:-1] + (3,))
        if rotations is None and self.batch is not None:
            s = self.s
            Qr, fit = self.batch(Q.reshape(-1, Q.shape[-1]), tgt.reshape(-1, 3), 1e-7, s.ik_damping, s.hand_tolerance)
            return Qr.reshape(Q.shape), fit.reshape(Q.shape[:-1])
        if rotations is None:
            res = solve_position(
                self.robot, tgt, Q, iterations=self.s.ik_iterations, tol=1e-7, damping=self.s.ik_damping
            )
            ok = res.error < self.s.hand_tolerance
        else:
            rot = np.broadcast_to(rotations[:, None, :, :], Q.shape[:-1] + (3, 3))
            res = solve_task(
                self.robot, tgt, Q, rot, iterations=self.s.ik_iterations, tol=1e-7, damping=self.s.ik_damping
            )
            ok = (res.error < self.s.hand_tolerance) & (res.angle_error < self.s.angle_tolerance)
        Q = res.q
        ok = ok & self.robot.within_limits(Q)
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

    def step(self, q: Array, targets: Array, rotations: Array | None = None) -> GAStep:
        """One control call: ``generations_per_step`` generations on the targets (P, 3) [m] (and,
        for a pose task, the target rotations (P, 3, 3)), from the current configuration q (dof,) [rad]."""
        targets = np.asarray(targets, dtype=float).reshape(self.count, 3)
        if rotations is not None:
            rotations = np.asarray(rotations, dtype=float).reshape(self.count, 3, 3)
        elif self.robot.orientation_rows:
            raise ValueRangeError("rotations: a pose task's GA repairs onto poses: give the target rotations")
        if self.pop is None or self.fit is None:
            self.pop, self.fit = self.evaluate(self._initial(q), targets, rotations)
        for _ in range(self.s.generations_per_step):
            self.pop, self.fit = self.evaluate(self._breed(self.pop, self.fit, q), targets, rotations)
        idx = np.argmax(self.fit, axis=1)
        best = self.pop[np.arange(self.count), idx]
        switched = (
            np.zeros(self.count, bool)
            if self._best is None
            else np.max(np.abs(best - self._best), axis=1) > self.s.switch_threshold
        )
        self._best = best.copy()
        return GAStep(best, self.fit[np.arange(self.count), idx], self.fit.mean(axis=1), switched)
