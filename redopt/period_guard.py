"""A guard over one control period: the clearance a held or feedback command keeps at the states
RK4 visits, and the command corrected where it would not (the QP's and the MPC's last line).

For the QP (``solvers.qp``): a damper row bounds the rate n^T J q_dot at t only. Over a period of h the link moves on: a
point sliding past a ball at speed v loses about (v h)^2 / (2 R) of distance that the row never
sees (5 mm at 1 m/s, h = 0.03 s, R = 0.1 m), and a pair outside d_i at t has no row at all.
Joint limits of 10 rad/s (pybullet's iiwa) let the QP spend that speed on a fraction of slack. The
guard checks what the period will do and corrects the command before it leaves the resolver
(the MPC uses steps 1 and 3 on the first control of its plan, or of its fallback):

1. Every pair's distance d_j is computed (the compiled pair distances) at the four states that
   RK4 visits: q + h/2 k1, q + h/2 k2, q + h k3 and the period's end q + h/6 (k1 + 2 k2 + 2 k3 +
   k4) clipped into the joint limits (as the simulator clips it), with k1 = q_dot*. A held
   command has k1 = k2 = k3 = k4. A law is evaluated at the first midpoint for k2; where it moves
   a link point by less than ``law_tolerance`` (0.2 mm) against the held command there, k3 and k4
   are taken equal to k2 (one evaluation); else they are evaluated as RK4 does (three).
2. A pair whose d_j falls more than ``tolerance`` below its floor, min(d_s, d(t)) (a link already
   inside d_s may not go deeper), gets its closest-point row (activated if it was not) bounded by
   what the stage says: with d_lin = d(t) - c_j h g^T q_dot* the row's prediction (g = n^T J, c_j
   the stage's fraction of the period) and e_j = d_lin - d_j what it missed, the row becomes
   g^T q_dot <= (d(t) - floor - e_j) / (c_j h). The QP is solved again, up to ``iterations``
   times.
3. If a state still falls short, q_dot* is scaled back, s q_dot* for s = 1/2, 1/4, 1/8, 0, to the
   first whose states keep their floor; s = 0 keeps the arm where it is (the fail-safe). The task
   is given up, not the clearance.

A period the guard corrected is commanded held (no hand feedback at the stages). Step 1 is
skipped when no pair can reach its floor within the period: a point of link i moves at most
sum_j |q_dot_j| S_i (S_i [m] the length of the chain from the base to the link's farthest end, a
bound on every lever arm; a prismatic joint counts 1 m per m/s), the stage velocities taken within
2 |q_dot*| + 0.1 rad/s of each joint's; a moving body adds its measured speed, and is extrapolated
at it over the period.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .geometry.clearance_kernel import ClearanceKernel
from .geometry.world import World
from .resolver import Observation

__all__ = ["PeriodGuard", "Check", "STAGE_FRACTIONS", "SCALES"]

Array = NDArray[np.float64]

STAGE_FRACTIONS = np.array([0.5, 0.5, 1.0, 1.0])
"""The fractions of the period at which the checked states lie (step 1)."""

SCALES = (0.5, 0.25, 0.125, 0.0)
"""The scale-back factors of step 3, tried in order."""


@dataclass(frozen=True)
class Check:
    """A period's distances (4, K) [m] at the checked states, their floors (4, K) [m], which fall
    more than the tolerance below them (4, K), and the velocities (4, dof) [rad/s] that reach them."""

    distance: Array
    floor: Array
    short: NDArray[np.bool_]
    velocity: Array

    @property
    def safe(self) -> bool:
        """Whether no state falls short."""
        return not bool(self.short.any())


class PeriodGuard:
    """The checks and corrections of the module docstring for one scenario's world.

    Args:
        world: The robot and bodies (the resolver's pairs, in order).
        safety: d_s [m].
        iterations: Re-solves of step 2 before step 3.
        tolerance: [m] below the floor before the guard acts.
        law_tolerance: [m] how far a law may move a link point against the held command at the
            first midpoint before its later stages are evaluated too (step 1).
    """

    def __init__(
        self, world: World, safety: float, iterations: int = 3, tolerance: float = 1e-4, law_tolerance: float = 2e-4
    ) -> None:
        self.world, self.safety, self.iterations, self.tolerance = world, safety, iterations, tolerance
        self.law_tolerance = law_tolerance
        self._kernel = ClearanceKernel(world, len(STAGE_FRACTIONS), label=f"the period guard of {world.source}")
        self._lever = _levers(world)

    def may_fall_short(self, obs: Observation, qdot: Array, d0: Array) -> bool:
        """Whether any pair could reach its floor within the period at the stage speeds the module
        docstring bounds (False: the period needs no check)."""
        speed = self._lever @ (2.0 * np.abs(qdot) + 0.1)  # (K,) [m/s]
        if obs.body_velocity is not None:
            speed = speed + np.linalg.norm(obs.body_velocity[self.world.pairs.body], axis=1)
        return bool(np.any(d0 - np.minimum(self.safety, d0) <= obs.h * speed + self.tolerance))

    def distances_now(self, obs: Observation) -> Array:
        """The pair distances (K,) [m] at obs.q and t (for a caller without its own)."""
        return self._distances(obs, np.broadcast_to(obs.q, (len(STAGE_FRACTIONS), len(obs.q))))[0]

    def check(self, obs: Observation, command: Callable[[float, Array], Array] | None, qdot: Array, d0: Array) -> Check:
        """The check of a period from obs that starts at ``qdot`` [rad/s] and, if ``command`` (t, q)
        is given, follows it at the stages (else holds qdot), the pairs at d0 (K,) [m] at t."""
        t, q, h = obs.t, obs.q, obs.h
        k1 = k2 = k3 = k4 = qdot
        if command is not None:
            k2 = self._clipped(command(t + h / 2, q + h / 2 * k1))
            k3 = k4 = k2
            if h * float(np.max(self._lever @ np.abs(k2 - k1))) > self.law_tolerance:
                k3 = self._clipped(command(t + h / 2, q + h / 2 * k2))
                k4 = self._clipped(command(t + h, q + h * k3))
        end = (k1 + 2 * k2 + 2 * k3 + k4) / 6
        velocity = np.stack([k1, k2, k3, end])
        Q = q + h * STAGE_FRACTIONS[:, None] * velocity
        robot = self.world.robot
        Q[3] = np.clip(Q[3], robot.lower, robot.upper)
        d = self._distances(obs, Q)
        floor = np.broadcast_to(np.minimum(self.safety, d0), d.shape)
        return Check(d, floor, d < floor - self.tolerance, velocity)

    def _clipped(self, u: Array) -> Array:
        vmax = self.world.robot.velocity_limit
        return np.clip(np.asarray(u, dtype=float), -vmax, vmax)

    def _distances(self, obs: Observation, Q: Array) -> Array:
        if obs.body_poses is None:
            return self._kernel(Q)
        # moving bodies: each state's poses extrapolated at the measured velocity (one call per time)
        v = np.zeros((len(obs.body_poses), 3)) if obs.body_velocity is None else obs.body_velocity
        out = np.empty((len(Q), len(self.world.pairs)))
        for frac in np.unique(STAGE_FRACTIONS):
            poses = np.array(obs.body_poses, dtype=float)
            poses[:, :, 3] += frac * obs.h * v
            rows = STAGE_FRACTIONS == frac
            out[rows] = self._kernel(Q, poses)[rows]
        return out

    def guarded(
        self,
        obs: Observation,
        command: Callable[[float, Array], Array] | None,
        qdot: Array,
        d0: Array,
        resolve: Callable[[Check], Array | None] | None = None,
    ) -> tuple[Array | None, int, float]:
        """Steps 1-3 for a resolver's q_dot* [rad/s] and its ``command`` (a law (t, q), None when
        held), the pairs at d0 (K,) [m] at t: (the corrected, held q_dot, or None when no
        correction is needed; the re-solves made; the scale kept). ``resolve(check)`` is step 2
        (the QP: its rows tightened by :meth:`tighten`, solved again; None if that fails); without
        it, step 3 follows step 1."""
        if not self.may_fall_short(obs, qdot, d0):
            return None, 0, 1.0
        check = self.check(obs, command, qdot, d0)
        if check.safe:
            return None, 0, 1.0
        resolves = 0
        while not check.safe and resolve is not None and resolves < self.iterations:
            resolves += 1
            again = resolve(check)
            if again is None:
                break
            qdot = again
            check = self.check(obs, None, qdot, d0)
        if check.safe:
            return qdot, resolves, 1.0
        for scale in SCALES:
            if self.check(obs, None, scale * qdot, d0).safe:
                break
        return scale * qdot, resolves, scale

    @staticmethod
    def tighten(
        check: Check, d0: Array, gradient: Array, h: float, rows: Array, bound: Array, active: NDArray[np.bool_]
    ) -> None:
        """Step 2, in place: the closest-point row of every short pair in ``rows`` (3 K, n) n^T J,
        ``bound`` (3 K,) [m/s] and ``active`` (3 K,), from the pairs' distances d0 (K,) [m] and
        distance gradients (K, n) at t and the period h [s]."""
        g = -gradient  # n^T J = -d distance / dq
        for k in np.flatnonzero(check.short.any(axis=0)):
            j = check.short[:, k]
            c = STAGE_FRACTIONS[j]
            predicted = d0[k] - c * h * (check.velocity[j] @ g[k])
            missed = predicted - check.distance[j, k]
            floor = check.floor[j, k]
            if not active[k]:
                rows[k], bound[k], active[k] = g[k], np.inf, True
            bound[k] = min(bound[k], float(np.min((d0[k] - floor - missed) / (c * h))))


def _levers(world: World) -> Array:
    """(K, dof) [m]: per pair, the bound S on the lever arm of every joint that moves its link
    (0 for joints after the link's frames; 1 for a prismatic joint), see the module docstring."""
    robot = world.robot
    q0 = np.clip(np.zeros(robot.dof), robot.lower, robot.upper)
    T = robot.fk(q0)
    origins = T[:, :3, 3]
    ends = robot.link_ends(T)  # (L, 2, 3)
    steps = np.linalg.norm(np.diff(origins, axis=0), axis=1)
    reach = np.concatenate([[0.0], np.cumsum(steps)])  # chain length from the base to each frame
    prismatic = np.asarray(robot.chain.prismatic, dtype=bool)
    out = np.zeros((len(world.pairs), robot.dof))
    for k, (li, _) in enumerate(world.pairs):
        link = robot.links[li]
        last = max(link.start, link.end)
        offset = max(
            float(np.linalg.norm(ends[li, 0] - origins[link.start])),
            float(np.linalg.norm(ends[li, 1] - origins[link.end])),
        )
        S = reach[last] + offset
        moving = np.arange(robot.dof) < last  # joint j moves frames j + 1 and beyond
        out[k] = np.where(moving, np.where(prismatic, 1.0, S), 0.0)
    return out
