"""Multi-Preview control (paper Eqs. 7-8) and the machinery it shares with predictive control.

At each period the 1-step GA (solvers.ga) finds, for the previewed targets r_d(t + i t~),
i = 1..p, shapes q~_d(t_i*) of an imaginary manipulator with maximal AMSIP; the null-space term
of Eq. (1) pulls the arm toward them::

    l(t) = Kv sum_i k_i (q~_d(t_i*) - q(t))            (Eq. 7 with weights k_i, Eq. 8 mask)

Weights: ``weights="normalised"`` (default, k_i = 1/p, docs/method.md section 4), ``"unit"``
(k_i = 1: the normalised law at p Kv), an explicit list, or ``"printed"``: Eq. 7 exactly as printed,
l = Kv (sum_i q~_d(t_i*) - q(t)), which subtracts q once from the *sum* of the p shapes (Multi-Preview
only: predictive control's Eq. 9 prints weights).

Eq. (8) mask: ``joints="printed"`` (default) lets only joints 1..j use the redundancy, j = n - m
(4 on the PA10 with a position task), as the paper prints it; ``"all"`` every joint.

Previews out of view (past the path's end, or beyond the scenario's window) weigh by the
scenario's ``preview_end`` rule (:mod:`redopt.preview`): held at the end point with full weight
(default), dropped, or dropped with the others renormalised; logged as ``preview_weight``.

Sampled data: with ``hold_redundancy=True`` (default) l is computed once at t from q(t) (and, for
the predictive law, q(t - h)) and held over the period, as a digital controller does; the tracking
part of the law is re-evaluated at the RK4 stages. ``False`` re-evaluates l at the stages with the
stage's q (GA outputs and q(t - h) still held), a continuous null-space feedback.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from redopt.amsi_kernel import MAX_KERNEL_DOF
from redopt.amsip import amsip_from_distances
from redopt.compiled import compiler
from redopt.errors import ShapeError, ValueRangeError
from redopt.manipulability import amsi
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import KP_SETTING, Command, Observation, Resolver, setting
from redopt.robot import Robot
from redopt.scenario import Scenario
from solvers.ga import GAOptions, GASettings, OneStepGA
from solvers.ga_kernel import GAKernel

__all__ = ["PreviewResolver", "MultiPreview", "MAX_PREVIEWS", "joint_mask"]

Array = NDArray[np.float64]
MAX_PREVIEWS = 100
"""Most preview times p (one GA population each)."""


class PreviewResolver(Resolver, GAOptions):
    """Base of the paper's controllers: preview sampling, the GA, weights, mask, the law.

    Its settings: the preview and the law's below, then the GA's (``solvers.ga.GAOptions``)."""

    geometry = "sdf"

    interval: float = setting("Preview interval t~", default=0.3, unit="s", low=0.0, high=10.0, low_open=True)
    count: int = setting("Number p of preview times", default=3, low=1, high=MAX_PREVIEWS)
    kv: float = setting(
        "Null-space gain Kv; predictive control's sampled loop is stable below 1 / (t~ sum_i i k_i + h/2)",
        default=0.3,
        unit="1/s",
        low=0.0,
        high=1e3,
    )
    weights: Literal["normalised", "unit", "printed"] | tuple[float, ...] = setting(
        '"normalised" (k_i = 1/p), "unit" (k_i = 1), p numbers, or "printed" (Eq. 7 as printed: '
        "Kv (sum_i q~_i - q), Multi-Preview only)",
        default="normalised",
    )
    joints: Literal["printed", "all"] | int | None = setting(
        'Eq. (8): only joints 1..j use the redundancy: "printed" (j = n - m, as the paper prints it), '
        '"all" (or none) or j (at most the robot\'s dof)',
        default="printed",
        low=1,
        high=64,
    )
    kp: float | None = KP_SETTING
    hold_redundancy: bool = setting(
        "Hold l over the period (sampled data) or re-evaluate it at RK4 stages", default=True
    )

    def check_settings(self) -> None:
        super().check_settings()
        if isinstance(self.weights, tuple) and len(self.weights) != self.count:
            raise ShapeError(
                f"weights: expected {self.count} weights (one per preview time, count = {self.count}), "
                f"got {len(self.weights)}"
            )
        self.ga_settings = GASettings.of(self)

    @property
    def k(self) -> Array:
        """Weights k_i (p,)."""
        if self.weights == "normalised":
            return np.full(self.count, 1.0 / self.count, dtype=np.float64)
        if self.weights in ("unit", "printed"):  # printed: each shape counts once, q once (``step``)
            return np.ones(self.count, dtype=np.float64)
        return np.asarray(self.weights, dtype=np.float64)

    @property
    def horizons(self) -> Array:
        """i t~ for i = 1..p [s]."""
        return self.interval * np.arange(1, self.count + 1, dtype=np.float64)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.mask = joint_mask(self.joints, scenario.robot)
        world, opts = scenario.world, scenario.potential
        self._seen = world  # a dynamic scene: the world as seen at the current step (``shapes``)

        def fitness(Q: Array) -> Array:
            w = self._seen
            d = w.distances_batch(Q, method="analytic")
            return amsip_from_distances(w, amsi(scenario.robot, Q), d, opts)

        batch = None
        robot = scenario.robot
        # the compiled evaluation has the scene's bodies as built; a dynamic scene's move: numpy there
        if (
            self.kernel == "compiled"
            and not robot.orientation_rows
            and robot.dof <= MAX_KERNEL_DOF
            and not world.dynamic
            and compiler()
        ):
            batch = GAKernel(
                world,
                self.count * self.population,
                self.ga_settings.ik_iterations,
                opts,
                label=f"the GA kernel of {scenario.name} ({self.count} x {self.population} individuals)",
            )
        self.ga = OneStepGA(scenario.robot, fitness, self.count, self.ga_settings, rng, batch)

    def shapes(self, obs: Observation) -> tuple[Array, dict[str, Any]]:
        """The imaginary manipulator's shapes q~_d(t_i*) (p, dof) for this period, and logs."""
        targets, visible = obs.preview(self.interval, self.count)
        rotations = obs.preview_orientation(self.interval, self.count)[0] if obs.robot.orientation_rows else None
        if obs.dynamic:  # the previews are scored against the bodies visible at t, where they are seen
            self._seen = obs.world
        res = self.ga.step(obs.q, targets, rotations)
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
        k, kv, mask = obs.preview_weights(self.k, self.interval), self.kv, self.mask
        info["preview_weight"] = k

        printed = self.weights == "printed"

        def redundancy(t: float, q: Array) -> Array:
            if printed:  # Eq. 7 as printed: the weighted sum of the shapes, minus q once
                return kv * mask * (np.tensordot(k, q_tilde, axes=1) - q)
            diff = q_tilde - self.reference(obs, q)
            return kv * mask * np.tensordot(k, diff, axes=1)

        if self.hold_redundancy:
            l_held = redundancy(obs.t, obs.q)
            law_l = lambda t, q: l_held  # noqa: E731
        else:
            law_l = redundancy
        info.update(self.extra_info(obs))
        return Command(law=ResolvedRateLaw(obs, self.hand_gain, law_l), info=info)

    def extra_info(self, obs: Observation) -> dict[str, Any]:
        return {}


def joint_mask(joints: str | int | None, robot: Robot) -> Array:
    """Eq. (8)'s mask (dof,): 1 for the joints 1..j that use the redundancy, else 0; j = n - m
    for "printed" (at least 1), every joint for "all" or None."""
    n = robot.dof
    if joints is None or joints == "all":
        return np.ones(n)
    j = max(n - robot.task_dim, 1) if joints == "printed" else int(joints)
    if not 1 <= j <= n:
        raise ValueRangeError(f"joints: expected 1 <= j <= {n}, got {joints}")
    mask = np.zeros(n)
    mask[:j] = 1.0
    return mask


class MultiPreview(PreviewResolver):
    """Multi-Preview control, Eqs. (7)-(8): l = Kv sum_i k_i (q~_d(t + i t~) - q(t))."""

    name = "multipreview"
