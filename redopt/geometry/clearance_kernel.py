"""Compiled signed distances of every link-body pair at a batch of configurations, and nothing else.

The pair functions are the geometry kernel's (``redopt.geometry.kernel``: a closed form where it
is exact, else the golden-section search), so the values equal ``World.distances_batch(Q,
method="analytic")`` to round-off. The bodies' poses and sizes are an input (:func:`body_values`):
the perturbed instances of a scene and every pose of a moving body share one compile. Callers: the
GA kernel (its fitness) and the QP's period guard (the distances at the RK4 stages of a period).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .. import symbolic
from ..amsi_kernel import robot_key
from ..compiled import FastFunction, fast
from .kernel import _pair_function, pair_kinds

if TYPE_CHECKING:
    from ..robot import Robot
    from .world import World

__all__ = ["ClearanceKernel", "body_values", "pair_distances"]

Array = NDArray[np.float64]
_KERNELS: dict[tuple[Any, ...], FastFunction] = {}  # per robot, pair structure and batch


def body_values(world: World, poses: Array | None = None) -> Array:
    """The bodies' rotations, centres and shape parameters as :func:`pair_distances` reads them
    (per shape kind: rotations side by side, centres, parameters, each column-major); ``poses``
    (N, 3, 4) [rotation | centre, m] overrides the bodies' own."""
    values = []
    for ks in pair_kinds(world).values():
        index = [world.pairs[k][1] for k in ks]
        bodies = [world.bodies[bi] for bi in index]
        if poses is None:
            rot = np.hstack([np.asarray(b.rotation, dtype=float) for b in bodies])
            centre = np.array([b.position for b in bodies], dtype=float).T
        else:
            rot = np.hstack([poses[bi, :, :3] for bi in index])
            centre = np.array([poses[bi, :, 3] for bi in index], dtype=float).T
        values += [
            rot.ravel(order="F"),
            centre.ravel(order="F"),
            np.array([b.shape.params for b in bodies], dtype=float).T.ravel(order="F"),
        ]
    return np.concatenate(values) if values else np.zeros(0)


def pair_distances(world: World, ends: list[tuple[Any, Any]], bodies: Any) -> Any:
    """MX signed distances (K x 1) [m] of every pair from the link segments' ends (world frame,
    one (start, end) per link) and the bodies' data (MX, as :func:`body_values` lays them out)."""
    robot = world.robot
    per_pair: list[Any] = [None] * len(world.pairs)
    at = 0
    for kind, ks in pair_kinds(world).items():
        n_params = len(world.bodies[world.pairs[ks[0]][1]].shape.params)
        count = len(ks)
        R = ca.reshape(bodies[at : at + 9 * count], 3, 3 * count)
        at += 9 * count
        c = ca.reshape(bodies[at : at + 3 * count], 3, count)
        at += 3 * count
        p = ca.reshape(bodies[at : at + n_params * count], n_params, count)
        at += n_params * count
        pair = _pair_function(kind, n_params, full=False)
        for j, k in enumerate(ks):
            li = world.pairs[k][0]
            start, end = ends[li]
            per_pair[k] = pair(start, end, R[:, 3 * j : 3 * j + 3], c[:, j], p[:, j], robot.links[li].radius)
    return ca.vertcat(*per_pair) if per_pair else ca.MX(0, 1)


def _structure(world: World) -> tuple[str, str]:
    robot: Robot = world.robot
    links = [(lk.start, lk.end, lk.radius) for lk in robot.links]
    pairs = [(li, type(world.bodies[bi].shape).kind, len(world.bodies[bi].shape.params)) for li, bi in world.pairs]
    return robot_key(robot), repr((links, pairs))


class ClearanceKernel:
    """The K pair distances of ``batch`` configurations of ``world``'s robot in one call.

    Args:
        world: The robot and bodies (their poses can be given per call).
        batch: Configurations per call.
        label: What it is, in words, for the line announcing its compile.
    """

    def __init__(self, world: World, batch: int, label: str | None = None) -> None:
        self.world, self.batch = world, int(batch)
        self._bodies = body_values(world)
        # for poses given per call: per shape kind, its pairs' body indices and fixed parameters
        self._index = [np.array([world.pairs[k][1] for k in ks]) for ks in pair_kinds(world).values()]
        self._params = [
            np.array([world.bodies[world.pairs[k][1]].shape.params for k in ks], dtype=float).T.ravel(order="F")
            for ks in pair_kinds(world).values()
        ]
        key = (*_structure(world), self.batch)
        cached = _KERNELS.get(key)
        if cached is None:
            robot = world.robot
            q = ca.SX.sym("q", robot.dof)
            ends = symbolic.link_ends(robot, symbolic.frames(robot, q))
            core = ca.Function("clearance_ends", [q], [ca.vertcat(*[e for pair in ends for e in pair])])
            Q, B = ca.MX.sym("q", robot.dof), ca.MX.sym("bodies", len(self._bodies))
            ends_m = core(Q)
            link_ends = [
                (ends_m[6 * li : 6 * li + 3], ends_m[6 * li + 3 : 6 * li + 6]) for li in range(len(robot.links))
            ]
            f = ca.Function(
                f"clearance_{key[0]}", [Q, B], [pair_distances(world, link_ends, B)], ["q", "bodies"], ["d"]
            )
            mapped = f.map(f"clearance_{self.batch}", "serial", self.batch, [1], [])
            label = label or f"the clearance kernel of {world.source} ({self.batch} configurations)"
            cached = _KERNELS[key] = fast(mapped, label=label, optimise="-O1")
        self._f = cached

    @property
    def compiled(self) -> bool:
        """Whether compiled C runs (else CasADi's virtual machine)."""
        return self._f.compiled

    def _values(self, poses: Array) -> Array:
        """:func:`body_values` of ``poses`` (N, 3, 4), vectorised: per kind the rotations' columns,
        the centres, the parameters."""
        parts = []
        for index, params in zip(self._index, self._params, strict=True):
            parts += [poses[index, :, :3].transpose(0, 2, 1).reshape(-1), poses[index, :, 3].reshape(-1), params]
        return np.concatenate(parts) if parts else np.zeros(0)

    def __call__(self, Q: Array, poses: Array | None = None) -> Array:
        """Signed distances (batch, K) [m] at Q (batch, dof) [rad], the bodies at ``poses`` (N, 3, 4)
        or at the world's own (a fresh array)."""
        bodies = self._bodies if poses is None else self._values(np.asarray(poses, dtype=float))
        (d,) = self._f(np.asarray(Q, dtype=float).T, bodies)
        return np.array(d.T, dtype=float).reshape(self.batch, len(self.world.pairs))
