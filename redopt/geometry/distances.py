"""Distances: the record every distance backend returns for the link-body pairs of a world."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .pairs import Pairs

__all__ = ["Distances"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Distances:
    """Signed distances of every link-body pair at one configuration (or a batch: a leading axis).

    Attributes:
        pairs: The world's pairs (the order of every per-pair array).
        ends: (..., L, 2, 3) start and end of each link capsule's axis segment [m].
        distance: (..., K) signed distance [m], negative = penetration depth.
        axis_s: (..., K) where on its link's segment (0 start, 1 end) the pair's closest axis point
            lies; NaN where the pair was not computed exactly.
        normal: (..., K, 3) unit vector from that axis point towards the body (for d < 0, the
            direction that separates them); NaN where not exact.
        exact: (..., K) False where the broad phase skipped the pair (its AABB gap exceeded the
            cutoff); there ``distance`` is that gap, a lower bound.

    Take distance derivatives at ``on_axis``: a capsule is symmetric about its axis, so a joint
    that spins the link about its axis moves ``on_link`` but not the distance.
    """

    pairs: Pairs
    ends: Array
    distance: Array
    axis_s: Array
    normal: Array
    exact: NDArray[np.bool_]

    @property
    def on_axis(self) -> Array:
        """(..., K, 3) the point of the link's axis segment closest to the body [m]."""
        A, B = self.ends[..., self.pairs.link, 0, :], self.ends[..., self.pairs.link, 1, :]
        return A + self.axis_s[..., None] * (B - A)

    @property
    def on_link(self) -> Array:
        """(..., K, 3) witness point on the link capsule's surface [m]."""
        return self.on_axis + self.pairs.radius[:, None] * self.normal

    @property
    def on_body(self) -> Array:
        """(..., K, 3) witness point on the body's surface [m]."""
        return self.on_axis + (self.distance + self.pairs.radius)[..., None] * self.normal
