"""AMSIP: AMSI with a potential from the link-object distances (docs/method.md section 3).

Default (``combine="product"``)::

    AMSIP = AMSI * prod_l g(d_l),   g(d) = 1 - exp(-d^2 / (2 sigma^2)) for d > 0, 0 for d <= 0

with d_l the signed minimum distance of moving link l to every body it is paired with in the
:class:`~redopt.geometry.World` (target objects and obstacles; the hand link is not paired with
target objects because the hand must touch them). So AMSIP <= AMSI, equal far from everything
and 0 in contact. Options: ``combine="mean"`` (AMSI times the weighted mean of g over links) and
``combine="additive"`` (AMSI - weight * sum_l (1 - g(d_l)), which can go negative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .checks import require_positive
from .errors import UnknownNameError
from .manipulability import amsi

if TYPE_CHECKING:
    from .geometry import World
    from .robot import Robot

__all__ = [
    "PotentialOptions",
    "potential",
    "combine",
    "potential_distances",
    "amsip_from_distances",
    "amsip",
    "COMBINE_MODES",
    "amsip_symbolic",
]

Array = NDArray[np.float64]
COMBINE_MODES = ("product", "mean", "additive")


@dataclass(frozen=True)
class PotentialOptions:
    """How AMSIP combines AMSI with the link distances.

    Attributes:
        sigma: Width of the potential g [m] (default 0.07).
        combine: "product" (default), "mean" or "additive".
        weight: Scale of the penalty for "additive" [same unit as AMSI].
        cutoff: Pairs farther apart than this [m] (broad phase) count as g = 1; default 8 sigma,
            where 1 - g < 1e-13.
        exempt_target_links: Names of links whose distances to *target* objects are left out of
            the potential, besides the hand link (which is never paired with a target). On the
            PA10 the forearm capsule (0.06 m) ends at the wrist centre, 0.07 m from the flange, so
            with the hand on the target its forearm-target distance can never exceed 0.01 m and
            g stays below 0.01: ``("forearm",)`` takes that factor out.
    """

    sigma: float = 0.07
    combine: Literal["product", "mean", "additive"] = "product"
    weight: float = 0.01
    cutoff: float | None = None
    exempt_target_links: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        require_positive(self.sigma, "sigma")
        require_positive(self.weight, "weight", allow_zero=True)
        if self.combine not in COMBINE_MODES:
            raise UnknownNameError(f"combine: unknown mode {self.combine!r}; valid: {', '.join(COMBINE_MODES)}")

    @property
    def broad_phase_cutoff(self) -> float:
        return 8 * self.sigma if self.cutoff is None else float(self.cutoff)


def potential(d: Array, sigma: float) -> Array:
    """g(d) = 1 - exp(-d^2 / (2 sigma^2)) for d > 0, else 0 (elementwise)."""
    d = np.asarray(d, dtype=float)
    return np.where(d > 0, -np.expm1(-(d * d) / (2 * sigma * sigma)), 0.0)


def combine(amsi_value: Array, link_distance: Array, options: PotentialOptions) -> Array:
    """AMSIP from AMSI (...) and per-link minimum distances (..., L') of the paired links."""
    g = potential(link_distance, options.sigma)
    if options.combine == "product":
        return amsi_value * np.prod(g, axis=-1)
    if options.combine == "mean":
        return amsi_value * np.mean(g, axis=-1)
    return amsi_value - options.weight * np.sum(1.0 - g, axis=-1)


def potential_distances(world: World, distance: Array, options: PotentialOptions) -> Array:
    """Per-link minimum over the pairs that enter the potential, from pair distances (..., K),
    shape (..., L'): one column per link with at least one such pair, in ascending link order."""
    mask = world.pair_mask(exclude_target_links=options.exempt_target_links)
    return world.pairs.per_link_min(distance, mask)


def amsip_from_distances(world: World, amsi_value: Array, distance: Array, options: PotentialOptions) -> Array:
    """AMSIP from AMSI (...) and the pair distances (..., K) of the same configurations."""
    return combine(amsi_value, potential_distances(world, distance, options), options)


def amsip_symbolic(world: World, amsi_value: Any, distance: Any, options: PotentialOptions, sigma: Any) -> Any:
    """The CasADi twin of :func:`amsip_from_distances` for one configuration: AMSIP (SX) from AMSI
    and the pair distances (K x 1 SX) [m], with the potential's width ``sigma`` [m] a number or a
    symbol (the options' own sigma is not read); the same per-link minimum (over the pairs
    :func:`potential_distances` keeps), potential and combination."""
    mask = world.pair_mask(exclude_target_links=options.exempt_target_links)
    links = world.pairs.link
    g = []
    for li in sorted({int(links[k]) for k in range(len(links)) if mask[k]}):
        members = [k for k in range(len(links)) if mask[k] and links[k] == li]
        d = distance[members[0]]
        for k in members[1:]:
            d = ca.fmin(d, distance[k])
        g.append(ca.if_else(d > 0, -ca.expm1(-(d * d) / (2 * sigma * sigma)), 0.0))
    if options.combine == "product":
        return amsi_value * math.prod(g)
    if options.combine == "mean":
        return amsi_value * (sum(g) / len(g) if g else np.nan)
    return amsi_value - options.weight * sum(1.0 - x for x in g)


def amsip(
    robot: Robot, q: Any, world: World, options: PotentialOptions | None = None, mode: str = "structural"
) -> Array:
    """AMSIP of configurations q (..., dof) in ``world``, shape (...)."""
    opts = options or PotentialOptions()
    q = robot.check_q(q)
    d = world.distances_batch(q, cutoff=opts.broad_phase_cutoff)
    return amsip_from_distances(world, amsi(robot, q, mode), d, opts)
