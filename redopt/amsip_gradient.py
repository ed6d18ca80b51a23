"""The gradient of AMSIP (docs/method.md section 3), analytic and by finite differences.

grad AMSIP = prod_l g(d_l) grad AMSI + AMSI sum_l (prod_{l' != l} g(d_l')) g'(d_l) grad d_l (product
mode), with d_l the distance of link l's closest pair and grad d_l = -n^T J of its closest axis
point. The gradient and QP resolvers and the MPC use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import symbolic
from .amsip import amsip_from_distances
from .manipulability import amsi, damping

if TYPE_CHECKING:
    from .geometry import Distances, World
    from .geometry.pairs import LinkGroups
    from .scenario import Scenario

__all__ = [
    "AmsipGradientKernel",
    "amsi_gradient_function",
    "amsip_gradient",
    "combine_gradient",
    "combine_gradient_symbolic",
    "potential_groups",
]

Array = NDArray[np.float64]
_SQRT_EPS = 1e-9  # keeps d sqrt / d e finite where a volume vanishes; changes AMSI by < 1e-15


def amsi_gradient_function(scenario: Scenario) -> Any:
    """CasADi (q, lambda^2) -> (AMSI, grad AMSI), with the numpy damping passed in as lambda^2."""
    q = ca.SX.sym("q", scenario.robot.dof)
    lam2 = ca.SX.sym("lambda2")
    a = symbolic.amsi(scenario.robot, q, sqrt_eps=_SQRT_EPS, damping2=lam2)
    return ca.Function("amsi_grad", [q, lam2], [a, ca.gradient(a, q)])


class AmsipGradientKernel:
    """grad AMSIP (product mode) at one configuration from one call of compiled code: the AMSI
    gradient of :func:`amsi_gradient_function` and the geometry kernel's exact distances of every
    pair and their gradients (``redopt.geometry.kernel``), the potential combined in
    :func:`combine_gradient`. Equal to :func:`amsip_gradient` to round-off, except that no pair is
    left to the broad phase (far pairs, whose potential differs from 1 by < 1e-13, count exactly).
    Compiled once per scene instance (the bodies are constants of the geometry kernel), cached.
    """

    def __init__(self, scenario: Scenario, label: str | None = None) -> None:
        from .compiled import fast
        from .geometry import GeometryKernel

        robot, world = scenario.robot, scenario.world
        self.scenario = scenario
        q, lam2 = ca.SX.sym("q", robot.dof), ca.SX.sym("lambda2")
        a = symbolic.amsi(robot, q, sqrt_eps=_SQRT_EPS, damping2=lam2)
        J = symbolic.task_jacobian(robot, q)
        amsi_part = ca.Function("amsi_part", [q, lam2], [a, ca.gradient(a, q), ca.densify(ca.mtimes(J, J.T))])
        geometry = GeometryKernel(world, compile=False)._f.function  # its CasADi function, called
        names = geometry.name_out()
        qm, lm = ca.MX.sym("q", robot.dof), ca.MX.sym("lambda2")
        outs = geometry.call([qm])
        outputs = [*amsi_part.call([qm, lm]), *(outs[names.index(k)] for k in ("distance", "distance_gradient"))]
        f = ca.Function("amsip_gradient_kernel", [qm, lm], outputs)
        # -O1: the large generated code compiles several times faster than with -O2 and runs as fast
        self._f = fast(f, label=label or f"the AMSIP gradient kernel of {world.source}", optimise="-O1")
        self._groups = potential_groups(world, scenario.potential.exempt_target_links)
        self._K, self._n = len(world.pairs), robot.dof

    @property
    def compiled(self) -> bool:
        """Whether compiled C runs (else CasADi's virtual machine)."""
        return self._f.compiled

    def __call__(self, q: Array) -> Array:
        """grad AMSIP (dof,) at q (dof,) [rad]."""
        a, ga, G, dist, dgrad = self._f(q, 0.0)
        lam2 = float(damping(G.copy()))
        if lam2:  # near a singularity: AMSI with the numpy damping (a second call)
            a, ga, G, dist, dgrad = self._f(q, lam2)
        grad = dgrad.reshape(self._K, self._n)
        return combine_gradient(self.scenario, float(a[0]), ga.copy(), dist, None, grad.__getitem__, self._groups)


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
    J = robot.jacobians_from_frames(T, robot.task_rows)
    a, ga = amsi_grad(q, float(damping(J @ J.T)))
    a, ga = float(a), np.asarray(ga).ravel()
    D = distances if distances is not None else world.distances(q, cutoff, frames=T)

    def distance_gradients(k: NDArray[np.int_]) -> Array:
        Jw = robot.jacobians_at(T, [robot.links[li].end for li in world.pairs.link[k]], D.on_axis[k])
        return -np.einsum("ki,kij->kj", D.normal[k], Jw)  # moving towards the body shrinks d

    return combine_gradient(scenario, a, ga, D.distance, D.exact, distance_gradients)


def combine_gradient(
    scenario: Scenario,
    amsi_value: float,
    amsi_grad: Array,
    distance: Array,
    exact: NDArray[np.bool_] | None,
    distance_gradients: Callable[[NDArray[np.int_]], Array],
    groups: LinkGroups | None = None,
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
    k = groups.closest(distance)
    d = [float(distance[j]) for j in k]
    e = [math.exp(-(x * x) / two_s2) for x in d]
    g = [1.0 - ei if x > 0 else 0.0 for x, ei in zip(d, e, strict=True)]  # flat 0 in contact
    out = math.prod(g) * amsi_grad
    live = [i for i, x in enumerate(d) if x > 0 and (exact is None or exact[k[i]])]
    if live:
        # g'(d) = d / sigma^2 exp(-d^2 / (2 sigma^2)), times the other links' potentials
        w = [math.prod(g[:i] + g[i + 1 :]) * 2 * d[i] / two_s2 * e[i] for i in live]
        out = out + amsi_value * (np.asarray(w) @ distance_gradients(np.asarray([k[i] for i in live])))
    return out


def combine_gradient_symbolic(
    sigma: Any, amsi_value: Any, amsi_grad: Any, distance: Any, distance_gradient: Any, groups: LinkGroups
) -> Any:
    """The CasADi twin of :func:`combine_gradient` (every pair exact): grad AMSIP (dof x 1 SX) from
    AMSI, its gradient (dof x 1), the pair distances (K x 1) [m] and their gradients (K x dof)
    [m/rad]; ``sigma`` [m] a number or a symbol. The same closest pair (the first on ties) and the
    same arithmetic."""
    two_s2 = 2 * sigma**2
    g, dg = [], []
    for members in groups.members:
        d, row = distance[members[0]], distance_gradient[members[0], :]
        for k in members[1:]:
            closer = distance[k] < d
            d, row = ca.if_else(closer, distance[k], d), ca.if_else(closer, distance_gradient[k, :], row)
        e = ca.exp(-(d * d) / two_s2)
        g.append(ca.if_else(d > 0, 1.0 - e, 0.0))  # flat 0 in contact
        dg.append(ca.if_else(d > 0, 2 * d / two_s2 * e, 0.0) * row.T)
    out = math.prod(g) * amsi_grad if g else amsi_grad
    for i, row in enumerate(dg):
        out = out + amsi_value * math.prod(g[:i] + g[i + 1 :]) * row
    return out


def potential_groups(world: World, exempt: tuple[str, ...]) -> LinkGroups:
    """The pairs of each link that enter the potential (all but the ``exempt`` links' pairs with
    target objects)."""
    return world.pairs.link_groups(world.pair_mask(exempt))
