"""The exact-SDF distance backend (numpy): what :meth:`World.distances` computes.

Each pair's distance is the minimum of its body's SDF along the link's axis segment, minus the
link radius (:mod:`redopt.geometry.segment`); the closest axis point and the normal (minus the SDF
gradient there) come with it. A broad phase (capsule AABB against body AABB) can skip pairs farther
apart than a cutoff. All pairs of one configuration go through one golden-section search, each
shape kind evaluating its own slice; batches of configurations are fully vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..robot import freeze
from .distances import Distances
from .segment import FD_STEP, segment_argmin, segment_min
from .shapes import Shape

if TYPE_CHECKING:
    from .world import World

__all__ = ["SDFDistances", "ShapeGroup", "shape_groups"]

Array = NDArray[np.float64]
Index = NDArray[np.int_]


@dataclass(frozen=True)
class ShapeGroup:
    """The pairs of one shape kind: their indices (k,), body rotations (k, 3, 3) and centres
    (k, 3), and shape parameters (k, P)."""

    kind: type[Shape]
    index: Index
    rotation: Array
    centre: Array
    params: Array


def shape_groups(world: World, pairs: list[tuple[int, int]]) -> list[ShapeGroup]:
    """``pairs`` (link, body) grouped by the kind of their body's shape, in order of first appearance."""
    kinds: dict[type[Shape], list[int]] = {}
    for k, (_, bi) in enumerate(pairs):
        kinds.setdefault(type(world.bodies[bi].shape), []).append(k)
    out = []
    for kind, ks in kinds.items():
        bodies = [world.bodies[pairs[k][1]] for k in ks]
        out.append(
            ShapeGroup(
                kind,
                np.array(ks, dtype=int),
                np.array([b.rotation for b in bodies], dtype=float),
                np.array([b.position for b in bodies], dtype=float),
                np.array([b.shape.params for b in bodies], dtype=float),
            )
        )
    return out


class SDFDistances:
    """Exact SDF distances of a world's pairs (see the module docstring).

    Args:
        world: The robot and bodies.
    """

    name = "sdf"

    def __init__(self, world: World) -> None:
        self.world = world
        self.pairs = world.pairs
        robot = world.robot
        self._link_radius = np.array([l.radius for l in robot.links])
        self._groups = shape_groups(world, list(self.pairs))
        lo, hi = zip(*(b.aabb() for b in world.bodies), strict=True) if world.bodies else ((), ())
        self._body_lo = np.array(lo).reshape(-1, 3)
        self._body_hi = np.array(hi).reshape(-1, 3)
        freeze(*vars(self).values(), *self._groups)

    def ends(self, T: Array) -> Array:
        """Segment ends (..., L, 2, 3) of the link capsules from the frames T (..., dof+1, 4, 4)."""
        return self.world.robot.link_ends(T)

    def distances(self, q: Array, cutoff: float = np.inf, frames: Array | None = None) -> Distances:
        """Signed distances of all pairs at one configuration q (dof,) (checked by the caller).

        ``cutoff`` [m]: pairs whose AABB gap exceeds it are not computed (``exact`` False; their
        distance is the gap, a lower bound). ``frames``: the FK of q when the caller has it."""
        ends = self.ends(self.world.robot.fk(q) if frames is None else frames)
        K = len(self.pairs)
        gap = self.aabb_gaps(ends)
        exact = gap <= cutoff
        dist = gap.copy()
        axis_s = np.full(K, np.nan)
        normal = np.full((K, 3), np.nan)
        todo = np.flatnonzero(exact)
        if todo.size:
            d, s, n = self.narrow(ends, self._groups, self.pairs.link, todo)
            dist[todo], axis_s[todo], normal[todo] = d, s, n
        return Distances(self.pairs, ends, dist, axis_s, normal, exact)

    def narrow(
        self, ends: Array, groups: list[ShapeGroup], pair_link: Index, todo: Index
    ) -> tuple[Array, Array, Array]:
        """Exact distances of pairs ``todo`` at one configuration, segment ends (L, 2, 3): signed
        distance (k,), closest axis point's segment parameter (k,), unit normal link -> body (k, 3)."""
        k = len(todo)
        d_body, s, normal = np.empty(k), np.empty(k), np.empty((k, 3))
        where = np.full(len(pair_link), -1)
        where[todo] = np.arange(k)
        # every kind's pairs in one golden-section search (one loop, not one per kind): the
        # evaluator applies each kind's SDF to its slice of the stacked segments
        parts: list[tuple[type[Shape], Array, Array, Array, Index, Index]] = []
        for g in groups:
            pos = where[g.index]
            sel = pos >= 0
            if np.any(sel):
                parts.append((g.kind, g.rotation[sel], g.centre[sel], g.params[sel], pos[sel], pair_link[g.index[sel]]))
        if not parts:
            return np.empty(0), np.empty(0), np.empty((0, 3))
        Rk = np.concatenate([part[1] for part in parts])
        ck = np.concatenate([part[2] for part in parts])
        out = np.concatenate([part[4] for part in parts])
        li = np.concatenate([part[5] for part in parts])
        a = np.einsum("ki,kij->kj", ends[li, 0] - ck, Rk)  # segment ends in the body frames
        b = np.einsum("ki,kij->kj", ends[li, 1] - ck, Rk)
        bounds = np.cumsum([0] + [len(part[4]) for part in parts])
        slices = [slice(int(bounds[i]), int(bounds[i + 1])) for i in range(len(parts))]
        kinds = [(part[0], part[3], sl) for part, sl in zip(parts, slices, strict=True)]

        def evaluate(x: Array, grad: bool = False) -> Array:
            res = np.empty(x.shape if grad else x.shape[:-1])
            for kind, pk, sl in kinds:
                xs = x[..., sl, :]
                if grad:
                    res[..., sl, :] = kind.grad(xs, pk)
                else:
                    res[..., sl] = kind.sdf(xs, pk)
            return res

        closed = [(kind.closest_point(a[sl], b[sl]), sl) for kind, _, sl in kinds]
        forms = [c for c, _ in closed if c is not None]
        if len(forms) == len(closed):
            sk = np.concatenate(forms) if len(forms) > 1 else forms[0]
        else:
            _, sk = segment_argmin(evaluate, a, b)
            for c, sl in closed:  # closed forms replace the search's point where a kind has one
                if c is not None:
                    sk[sl] = c
        p = a + sk[:, None] * (b - a)
        dk = evaluate(p)
        n = -np.einsum("kij,kj->ki", Rk, evaluate(p, grad=True))  # towards the body
        none = np.linalg.norm(n, axis=1) < 0.5  # the axis point is a centre: any direction across the link
        if np.any(none):
            n[none] = _across(ends[li[none], 1] - ends[li[none], 0])
        d_body[out], s[out], normal[out] = dk, sk, n
        return d_body - self._link_radius[pair_link[todo]], s, normal

    def aabb_gaps(self, ends: Array) -> Array:
        """Gap between each pair's capsule AABB and body AABB [m] (0 when they overlap), from
        segment ends (..., L, 2, 3); shape (..., K)."""
        r = self._link_radius[:, None]
        lo = ends.min(axis=-2) - r
        hi = ends.max(axis=-2) + r
        li, bi = self.pairs.link, self.pairs.body
        sep = np.maximum(0.0, np.maximum(lo[..., li, :] - self._body_hi[bi], self._body_lo[bi] - hi[..., li, :]))
        return np.linalg.norm(sep, axis=-1)

    def batch(self, Q: Array) -> Array:
        """Exact signed distances (..., K) of every pair at configurations Q (..., dof) (checked by the caller)."""
        E = self.ends(self.world.robot.fk(Q))  # (..., L, 2, 3)
        out = np.empty(Q.shape[:-1] + (len(self.pairs),))
        for g in self._groups:
            li = self.pairs.link[g.index]
            # segment ends in each pair's body frame: (p - c) R
            a = np.einsum("...ki,kij->...kj", E[..., li, 0, :] - g.centre, g.rotation)
            b = np.einsum("...ki,kij->...kj", E[..., li, 1, :] - g.centre, g.rotation)
            s = g.kind.closest_point(a, b)
            if s is not None:
                d = g.kind.sdf(a + s[..., None] * (b - a), g.params)
            else:
                d = segment_min(lambda p, kind=g.kind, h=g.params: kind.sdf(p, h), a, b)
            out[..., g.index] = d - self._link_radius[li]
        return out

    def point_distances(self, points: Array, body_index: Index) -> tuple[Array, Array]:
        """Signed distances [m] of points (k, 3) to bodies ``body_index`` (k,) by their exact SDFs,
        and unit normals (k, 3) from each point towards its body (minus the central-difference SDF
        gradient, as the compiled kernel's)."""
        d = np.empty(len(points))
        n = np.empty((len(points), 3))
        E = np.vstack([np.eye(3), -np.eye(3)]) * FD_STEP
        for bi in np.unique(body_index):
            sel = np.flatnonzero(body_index == bi)
            body = self.world.bodies[bi]
            R, c = np.asarray(body.rotation), np.asarray(body.position)
            local = (points[sel] - c) @ R
            kind, params = type(body.shape), np.asarray(body.shape.params)
            d[sel] = kind.sdf(local, params)
            vals = kind.sdf(local[:, None, :] + E[None], params)  # (k, 6)
            grad = (vals[:, :3] - vals[:, 3:]) / (2 * FD_STEP)
            grad /= np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
            n[sel] = -grad @ R.T
        return d, n


def _across(axis: Array) -> Array:
    """Unit vectors (k, 3) perpendicular to the link axes (k, 3) (any unit vector for a zero axis)."""
    helper = np.where(
        (np.abs(axis[:, :1]) < 0.9 * np.linalg.norm(axis, axis=1, keepdims=True)), [[1.0, 0, 0]], [[0, 1.0, 0]]
    )
    v = np.cross(helper, axis)
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-15, v / np.maximum(n, 1e-300), [[1.0, 0, 0]])
