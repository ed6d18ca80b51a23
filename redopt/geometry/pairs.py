"""The link-body pairs of a world and the per-link reductions over them."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

__all__ = ["Pairs", "LinkGroups", "per_link_min"]

Array = NDArray[np.float64]
Index = NDArray[np.int_]


def per_link_min(values: Array, pair_link: Sequence[int] | Index, keep: NDArray[np.bool_] | None = None) -> Array:
    """Per-link minimum of pair values (..., K) over the (kept) pairs of each link: shape (..., L'),
    one column per link with at least one kept pair, in ascending link order."""
    link = np.asarray(pair_link, dtype=int)
    kept = np.ones(len(link), bool) if keep is None else keep
    cols = [values[..., kept & (link == li)].min(axis=-1) for li in np.unique(link[kept])]
    return np.stack(cols, axis=-1) if cols else np.zeros(values.shape[:-1] + (0,))


@dataclass(frozen=True)
class Pairs:
    """The K link-body pairs whose distances a world computes, in the order of every per-pair array.

    Attributes:
        link: (K,) link index of each pair (into ``Robot.links``).
        body: (K,) body index of each pair (into ``World.bodies``).
        radius: (K,) the pair's link capsule radius [m].
        names: "link/body" of each pair.
    """

    link: Index
    body: Index
    radius: Array
    names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return zip(self.link.tolist(), self.body.tolist(), strict=True)

    def __getitem__(self, k: int) -> tuple[int, int]:
        return int(self.link[k]), int(self.body[k])

    @property
    def links(self) -> Index:
        """Indices of the links that have at least one pair, ascending."""
        return np.unique(self.link)

    def link_groups(self, keep: NDArray[np.bool_] | None = None) -> LinkGroups:
        """The kept pairs (all by default) of each link that has at least one."""
        kept = np.ones(len(self), bool) if keep is None else keep
        members = [np.flatnonzero((self.link == li) & kept).tolist() for li in self.links]
        links = [int(li) for li, m in zip(self.links, members, strict=True) if m]
        return LinkGroups(np.array(links, dtype=int), tuple(tuple(m) for m in members if m), len(self))

    def per_link_min(self, values: Array, keep: NDArray[np.bool_] | None = None) -> Array:
        """:func:`per_link_min` over these pairs."""
        return per_link_min(values, self.link, keep)


@dataclass(frozen=True)
class LinkGroups:
    """Per link (ascending), the pairs that enter a per-link reduction (e.g. AMSIP's potential).

    Attributes:
        links: (L',) the links' indices.
        members: Each link's pair indices.
        count: K, the number of pairs of the world.
    """

    links: Index
    members: tuple[tuple[int, ...], ...]
    count: int

    def __len__(self) -> int:
        return len(self.members)

    @cached_property
    def table(self) -> Index:
        """``members`` as an (L', S) array padded with K (an index past the last pair); built once
        (the MPC's linearisation reads it every period)."""
        width = max((len(m) for m in self.members), default=0)
        rows = [list(m) + [self.count] * (width - len(m)) for m in self.members]
        table = np.array(rows, dtype=int).reshape(len(rows), width)
        table.setflags(write=False)
        return table

    def closest(self, distance: Array) -> list[int] | Index:
        """Index of the closest pair of each link (the first one on ties): for distances (K,) a
        list of L' ints (plain Python: faster than numpy at this size, in the control loop), for a
        batch (..., K) an array (..., L')."""
        if distance.ndim == 1:
            d = distance.tolist()
            return [min(m, key=d.__getitem__) for m in self.members]
        table = self.table
        pad = np.full(distance.shape[:-1] + (1,), np.inf)
        padded = np.concatenate([distance, pad], axis=-1)[..., table]  # (..., L', S)
        pick = np.argmin(padded, axis=-1)
        return np.take_along_axis(np.broadcast_to(table, padded.shape), pick[..., None], axis=-1)[..., 0]
