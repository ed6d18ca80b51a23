"""Baselines: the damped pseudo-inverse (l = 0) and Liegeois-style gradient projection of AMSIP."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsip import amsip_from_distances
from redopt.errors import ConfigError
from redopt.kinematics import point_jacobians
from redopt.manipulability import amsi, damping
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from redopt.world import Distances
from solvers.checks import number, optional_number

__all__ = ["Pinv", "Gradient", "amsip_gradient", "amsi_gradient_function", "combine_gradient"]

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


_SQRT_EPS = 1e-9  # keeps d sqrt / d e finite where a volume vanishes; changes AMSI by < 1e-15


def amsi_gradient_function(scenario: Scenario) -> Any:
    """CasADi (q, lambda^2) -> (AMSI, grad AMSI), with the numpy damping passed in as lambda^2."""
    q = ca.SX.sym("q", scenario.robot.dof)
    lam2 = ca.SX.sym("lambda2")
    a = symbolic.amsi(scenario.robot, q, sqrt_eps=_SQRT_EPS, damping2=lam2)
    return ca.Function("amsi_grad", [q, lam2], [a, ca.gradient(a, q)])


def amsip_gradient(
    scenario: Scenario,
    q: Array,
    fd_step: float = 1e-3,
    amsi_grad: Any = None,
    distances: Distances | None = None,
    frames: Array | None = None,
) -> Array:
    """Gradient of AMSIP at q (dof,): analytic when ``amsi_grad`` (a CasADi Function q -> (AMSI,
    grad AMSI)) is given, else by central differences. The analytic form can reuse the world's
    ``distances`` and the ``frames`` (FK) of q when the caller has them."""
    robot, world, opts = scenario.robot, scenario.world, scenario.potential
    cutoff = opts.broad_phase_cutoff
    if amsi_grad is None:
        E = np.eye(robot.dof) * fd_step
        Q = np.concatenate([q + E, q - E])
        d = world.distances_batch(Q, cutoff)
        vals = amsip_from_distances(world, amsi(robot, Q), d, opts)
        return (vals[: robot.dof] - vals[robot.dof :]) / (2 * fd_step)
    T = frames if frames is not None else robot.fk(q)
    J = point_jacobians(T, [robot.dof], T[-1:, :3, 3])[0][list(robot.task_rows)]
    a, ga = amsi_grad(q, float(damping(J @ J.T)))
    a, ga = float(a), np.asarray(ga).ravel()
    D = distances if distances is not None else world.distances(q, cutoff, frames=T)
    pair_link = np.asarray([li for li, _ in world.pairs], dtype=int)

    def distance_gradients(k: NDArray[np.int_]) -> Array:
        Jw = point_jacobians(T, [robot.links[li].end for li in pair_link[k]], D.on_axis[k])
        return -np.einsum("ki,kij->kj", D.normal[k], Jw)  # moving towards the body shrinks d

    return combine_gradient(scenario, a, ga, D.distance, D.exact, distance_gradients)


def combine_gradient(
    scenario: Scenario,
    amsi_value: float,
    amsi_grad: Array,
    distance: Array,
    exact: NDArray[np.bool_] | None,
    distance_gradients: Callable[[NDArray[np.int_]], Array],
    groups: list[list[int]] | None = None,
) -> Array:
    """grad AMSIP = prod g grad AMSI + AMSI sum_l (prod_{l' != l} g) g'(d_l) grad d_l (product mode).

    ``distance`` and ``exact`` (K,) (None: all exact) describe every pair; ``distance_gradients(k)``
    gives the rows d distance / dq (len(k), dof) [m/rad] of pairs k. Each link's potential uses its
    closest pair among ``groups`` (``potential_groups``, computed here when None). Scalar
    arithmetic over the few links: cheaper than numpy calls at this size.
    """
    two_s2 = 2 * scenario.potential.sigma**2
    if groups is None:
        groups = potential_groups(scenario.world, scenario.potential.exempt_target_links)
    dl = distance.tolist()
    k = [min(sel, key=dl.__getitem__) for sel in groups]
    d = [dl[j] for j in k]
    e = [math.exp(-(x * x) / two_s2) for x in d]
    g = [1.0 - ei if x > 0 else 0.0 for x, ei in zip(d, e, strict=True)]  # flat 0 in contact
    out = math.prod(g) * amsi_grad
    live = [i for i, x in enumerate(d) if x > 0 and (exact is None or exact[k[i]])]
    if live:
        # g'(d) = d / sigma^2 exp(-d^2 / (2 sigma^2)), times the other links' potentials
        w = [math.prod(g[:i] + g[i + 1 :]) * 2 * d[i] / two_s2 * e[i] for i in live]
        out = out + amsi_value * (np.asarray(w) @ distance_gradients(np.asarray([k[i] for i in live])))
    return out


def potential_groups(world: Any, exempt: tuple[str, ...]) -> list[list[int]]:
    """Per paired link (ascending) that keeps a pair in the potential, the indices of those pairs."""
    pair_link = np.asarray([li for li, _ in world.pairs], dtype=int)
    keep = world.pair_mask(exempt)
    groups = [np.flatnonzero((pair_link == li) & keep).tolist() for li in world.paired_links]
    return [sel for sel in groups if sel]
