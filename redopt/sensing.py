"""Sensing: which bodies of a dynamic scene a resolver sees at t, and what it sees of them.

A body is *visible* at t once ``t >= visible_from`` and, for the bodies a scenario's ``[sensing]``
rule covers, once the rule has detected it at some control period since then; it stays visible
afterwards (once seen, a body is tracked: its pose is known from then on, as a camera that keeps
tracking what it found, or a map). Rules:

- ``range``: the body's surface is within ``range`` [m] of the hand (the exact SDF at the hand).
- ``view``: the body's bounding box overlaps a box of ``size`` [m] centred at the hand plus
  ``offset`` [m] (world axes): a view area that moves with the hand, like the paper's camera area.

What a resolver gets (``redopt.resolver.Observation``): ``obs.world``, the scene with the visible
bodies at their true poses at t and every other body *parked* at :data:`PARK` (50 m below the
base, where no distance is small: a placeholder that carries neither its position nor its motion),
``obs.body_poses`` (N, 3, 4) of the same, ``obs.body_velocity`` (N, 3), the measured velocity of a
visible body (its displacement over the last period divided by h; zero for the others) and
``obs.visible`` (N,). The simulator, the metrics and the log always use the true scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .geometry import World

__all__ = ["Sensing", "SENSING_KINDS", "PARK", "visible_now", "observed_poses", "MAX_RANGE"]

Array = NDArray[np.float64]
SENSING_KINDS = ("range", "view")
PARK = (0.0, 0.0, -50.0)
"""Where a body that is not visible is placed in a resolver's world [m]."""
MAX_RANGE = 10.0
"""Largest sensing range and view box size [m]."""


@dataclass(frozen=True)
class Sensing:
    """A scenario's sensing rule (see the module docstring).

    Attributes:
        kind: "range" or "view".
        range: Detection range [m] from the hand (``range``).
        size: View box edge lengths [m] (``view``).
        offset: View box centre relative to the hand [m], world axes (``view``).
        bodies: Names of the bodies the rule covers (empty: every obstacle).
    """

    kind: Literal["range", "view"]
    range: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bodies: tuple[str, ...] = ()

    def covers(self, world: World) -> NDArray[np.bool_]:
        """(N,) True for the bodies the rule applies to."""
        if self.bodies:
            return np.array([b.name in self.bodies for b in world.bodies], dtype=bool)
        return np.array([b.role == "obstacle" for b in world.bodies], dtype=bool)

    def detects(self, world: World, hand: Array) -> NDArray[np.bool_]:
        """(N,) whether the rule detects each body of ``world`` (at its current poses) from the hand
        position ``hand`` (3,) [m] (bodies the rule does not cover: True)."""
        n = len(world.bodies)
        out = ~self.covers(world)
        idx = np.flatnonzero(~out)
        if not idx.size:
            return out
        if self.kind == "range":
            d, _ = world.point_distances(np.tile(np.asarray(hand, float), (idx.size, 1)), idx)
            out[idx] = d <= self.range
            return out
        centre = np.asarray(hand, float) + np.asarray(self.offset)
        half = np.asarray(self.size) / 2
        for i in idx:
            lo, hi = world.bodies[i].aabb()
            out[i] = bool(np.all(lo <= centre + half) and np.all(hi >= centre - half))
        return out.reshape(n)


def visible_now(
    world: World, world_t: World, t: float, hand: Array, seen: NDArray[np.bool_], sensing: Sensing | None
) -> None:
    """Update ``seen`` (N,) in place: bodies of ``world`` (the scene, with their ``visible_from``)
    that are visible at t (``world_t``: its bodies placed at t, ``hand`` the hand position [m]);
    once True, an entry stays True."""
    due = np.array([t >= b.visible_from - 1e-12 for b in world.bodies], dtype=bool).reshape(len(world.bodies))
    if sensing is not None:
        due &= sensing.detects(world_t, hand)
    seen |= due


def observed_poses(true_poses: Array, seen: NDArray[np.bool_]) -> Array:
    """The poses (N, 3, 4) a resolver sees: the true ones of the seen bodies, :data:`PARK` for the others."""
    out = np.array(true_poses, dtype=float)
    out[~seen, :, :3] = np.eye(3)
    out[~seen, :, 3] = PARK
    return out
