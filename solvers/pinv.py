"""Baselines: the damped pseudo-inverse (l = 0) and Liegeois-style gradient projection of AMSIP."""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsip import amsip_from_distances, potential
from redopt.checks import require_positive
from redopt.errors import ConfigError
from redopt.kinematics import point_jacobians
from redopt.manipulability import amsi, damping
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from redopt.world import Distances

__all__ = ["Pinv", "Gradient", "amsip_gradient", "amsi_gradient_function"]

Array = NDArray[np.float64]


class Pinv(Resolver):
    """Resolved-rate control with the damped pseudo-inverse and no redundancy term (l = 0).

    Args:
        kp: Hand position gain Kp [1/s]; None takes the scenario's.
    """

    name = "pinv"

    def __init__(self, kp: float | None = None) -> None:
        self.kp = None if kp is None else require_positive(kp, "kp", allow_zero=True)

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

    def __init__(
        self,
        gain: float = 200.0,
        kp: float | None = None,
        gradient: Literal["analytic", "fd"] = "analytic",
        fd_step: float = 1e-3,
        max_speed: float = 1.0,
    ) -> None:
        self.gain = require_positive(gain, "gain", allow_zero=True)
        self.kp = None if kp is None else require_positive(kp, "kp", allow_zero=True)
        if gradient not in ("analytic", "fd"):
            raise ConfigError(f"gradient: expected 'analytic' or 'fd', got {gradient!r}")
        self.gradient = gradient
        self.fd_step = require_positive(fd_step, "fd_step")
        self.max_speed = require_positive(max_speed, "max_speed")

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
    # each link's potential uses its closest pair that enters the potential
    pair_link = np.array([li for li, _ in world.pairs])
    keep = world.pair_mask(opts.exempt_target_links)
    closest = []
    for li in world.paired_links:
        sel = np.flatnonzero((pair_link == li) & keep)
        if sel.size:
            closest.append(sel[np.argmin(D.distance[sel])])
    k = np.array(closest, dtype=int)
    d = D.distance[k]
    g = potential(d, opts.sigma)
    live = D.exact[k] & (d > 0)  # the potential is flat (0) in contact and 1 beyond the cutoff
    dg = np.zeros((len(k), robot.dof))
    if np.any(live):
        kl = k[live]
        Jw = point_jacobians(T, [robot.links[li].end for li in pair_link[kl]], D.on_axis[kl])
        dd = -np.einsum("ki,kij->kj", D.normal[kl], Jw)  # moving the link towards the body shrinks d
        slope = d[live] / opts.sigma**2 * np.exp(-(d[live] ** 2) / (2 * opts.sigma**2))
        dg[live] = slope[:, None] * dd
    prod = float(np.prod(g))
    others = np.array([np.prod(np.delete(g, i)) for i in range(len(g))])
    return prod * ga + a * (others @ dg)
