"""The GA's evaluation of a whole generation in one call of compiled code (``redopt.compiled``).

For every individual of the P populations of N: the damped-least-squares repair onto its hand
target (the arithmetic of :func:`redopt.ik.solve_position`, its iterations unrolled: an individual
that has converged stays put), AMSI of the repaired configuration (:mod:`redopt.amsi_kernel`), the
exact SDF distance of every link-body pair (the geometry kernel's, ``World.distances_batch(
method="analytic")``), and the fitness: AMSIP (:func:`redopt.amsip.amsip_symbolic`), 0 for an
individual off its target or beyond a joint limit; as a CasADi map over the P N individuals. An
individual whose pseudo-inverse the numpy AMSI would damp gets the numpy values
(:meth:`GAKernel.__call__`).

The values equal the numpy evaluation's to round-off, not bit for bit: the GA is chaotic (which
individual wins can turn on the last bit), so a run differs from the numpy path's
(``kernel = "numpy"``) after a few periods; docs/benchmarks.md gives the effect on the suites.
The bodies' poses and sizes are inputs: the perturbed instances of a scene share one compile (and,
within a process, one kernel). Position tasks only: a pose task's GA keeps the numpy evaluation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsi_kernel import _cholesky_inverse, amsi_expressions, robot_key
from redopt.amsip import PotentialOptions, amsip_from_distances, amsip_symbolic
from redopt.compiled import FastFunction, fast
from redopt.geometry.clearance_kernel import body_values, pair_distances
from redopt.manipulability import DAMPING_EPS, amsi

if TYPE_CHECKING:
    from redopt.geometry import World
    from redopt.robot import Robot

__all__ = ["GAKernel", "repair_expressions"]

Array = NDArray[np.float64]
_KERNELS: dict[tuple[Any, ...], FastFunction] = {}  # per robot, pair structure, potential, batch, iterations


def repair_expressions(robot: Robot, q: Any, target: Any, params: Any, iterations: int) -> tuple[Any, Any]:
    """SX (repaired q, hand error [m]) of :func:`redopt.ik.solve_position` for one configuration
    q (dof x 1) and target (3 x 1) [m]; ``params`` = (tol [m], damping [m], max_step [rad])."""
    tol, lam, max_step = params[0], params[1], params[2]
    rows = [r for r in robot.task_rows if r < 3]
    lower, upper = ca.DM(robot.lower), ca.DM(robot.upper)
    err = None
    for done in range(iterations + 1):
        T = symbolic.frames(robot, q)
        e = (target - T[-1][:3, 3])[rows]
        err = ca.norm_2(e)
        if done == iterations:
            break
        J = _linear_jacobian(robot, T)[rows, :]
        G = ca.mtimes(J, J.T) + lam**2 * ca.SX.eye(len(rows))
        Linv = _cholesky_inverse(G)
        dq = ca.mtimes(J.T, ca.mtimes(Linv.T, ca.mtimes(Linv, e)))
        scale = ca.fmax(1.0, ca.mmax(ca.fabs(dq)) / max_step)
        q = ca.if_else(err >= tol, ca.fmin(ca.fmax(q + dq / scale, lower), upper), q)
    return q, err


def _linear_jacobian(robot: Robot, T: list[Any]) -> Any:
    """The hand's position Jacobian (3 x dof) from the frames T (geometric, as the numpy code)."""
    chain, n = robot.chain, robot.dof
    p = T[-1][:3, 3]
    cols = []
    for j in range(n):
        w = T[j][:3, 2] if chain._about_z else ca.mtimes(T[j][:3, :3], ca.DM(chain.axes[j]))
        if chain.prismatic[j]:
            cols.append(w)
        else:
            o = p - T[j][:3, 3]
            cols.append(ca.vertcat(w[1] * o[2] - w[2] * o[1], w[2] * o[0] - w[0] * o[2], w[0] * o[1] - w[1] * o[0]))
    return ca.horzcat(*cols)


class GAKernel:
    """Repair, AMSI, pair distances and fitness of ``batch`` individuals of ``world``'s robot in one call.

    Args:
        world: The robot and bodies.
        batch: Individuals per call (P N).
        iterations: Repair iterations (``GASettings.ik_iterations``).
        potential: AMSIP's potential (its sigma is a parameter of the compiled code, its combine
            mode and exempt links part of it).
        label: What it is, in words, for the line announcing its compile.
    """

    def __init__(
        self, world: World, batch: int, iterations: int, potential: PotentialOptions, label: str | None = None
    ) -> None:
        robot = world.robot
        self.robot, self.world, self.batch, self.potential = robot, world, int(batch), potential
        self._params = np.zeros(5)
        self._f: FastFunction
        self._bodies = body_values(world)
        links = [(li, lk.start, lk.end, lk.radius, lk.points) for li, lk in enumerate(robot.links)]
        structure = [
            (li, type(world.bodies[bi].shape).kind, len(world.bodies[bi].shape.params)) for li, bi in world.pairs
        ]
        mask = world.pair_mask(exclude_target_links=potential.exempt_target_links).tolist()
        scored = (potential.combine, potential.weight, mask)
        key = (robot_key(robot), repr(links), repr(structure), repr(scored), self.batch, iterations)
        cached = _KERNELS.get(key)
        if cached is not None:
            self._f = cached
            return
        n, L, K = robot.dof, len(robot.links), len(world.pairs)
        q, target, params = ca.SX.sym("q", n), ca.SX.sym("target", 3), ca.SX.sym("params", 5)
        q_rep, err = repair_expressions(robot, q, target, params, iterations)
        a, bound, _ = amsi_expressions(robot, q_rep, DAMPING_EPS)
        ends = symbolic.link_ends(robot, symbolic.frames(robot, q_rep))
        core = ca.Function(
            "ga_core", [q, target, params], [q_rep, err, a, bound, ca.vertcat(*[e for pair in ends for e in pair])]
        )
        # scoring: AMSIP of the repaired configuration, 0 off target or beyond a limit
        dist_s, err_s, a_s = ca.SX.sym("distance", K), ca.SX.sym("error"), ca.SX.sym("amsi")
        within = ca.logic_and(ca.mmin(q - ca.DM(robot.lower)) >= 0, ca.mmin(ca.DM(robot.upper) - q) >= 0)
        ok = ca.logic_and(err_s < params[3], within)
        fitness = ca.if_else(ok, amsip_symbolic(world, a_s, dist_s, potential, params[4]), 0.0)
        score = ca.Function("ga_score", [q, err_s, a_s, dist_s, params], [fitness, ca.if_else(ok, 1.0, 0.0)])
        Q, T, Pm = ca.MX.sym("q", n), ca.MX.sym("target", 3), ca.MX.sym("params", 5)
        B = ca.MX.sym("bodies", len(self._bodies))
        q_m, err_m, a_m, bound_m, ends_m = core(Q, T, Pm)
        link_ends = [(ends_m[6 * li : 6 * li + 3], ends_m[6 * li + 3 : 6 * li + 6]) for li in range(L)]
        distance = pair_distances(world, link_ends, B)
        fit_m, ok_m = score(q_m, err_m, a_m, distance, Pm)
        f = ca.Function(
            f"ga_kernel_{robot_key(robot)}",
            [Q, T, Pm, B],
            [q_m, fit_m, ok_m, bound_m, distance],
            ["q", "target", "params", "bodies"],
            ["q_repaired", "fitness", "ok", "bound", "distance"],
        )
        mapped = f.map(f"ga_kernel_{self.batch}", "serial", self.batch, [2, 3], [])
        label = label or f"the GA kernel of {world.source} ({self.batch} individuals)"
        # -O1: the large generated code compiles several times faster than with -O2 and runs as fast
        self._f = _KERNELS[key] = fast(mapped, label=label, optimise="-O1")

    @property
    def compiled(self) -> bool:
        """Whether compiled C runs (else CasADi's virtual machine)."""
        return self._f.compiled

    def __call__(
        self, Q: Array, targets: Array, tol: float, damping: float, hand_tolerance: float, max_step: float = 0.3
    ) -> tuple[Array, Array]:
        """(repaired Q (B, dof), fitness (B,)) of Q (B, dof) [rad] and the targets (B, 3) [m]: the
        repair of ``solve_position(robot, targets, Q, iterations, tol, damping, max_step)``, and
        AMSIP of each repaired individual whose hand is within ``hand_tolerance`` [m] of its
        target and whose joints are within their limits, else 0 (fresh arrays)."""
        self._params[:] = (tol, damping, max_step, hand_tolerance, self.potential.sigma)
        q_rep, fitness, ok, bound, dist = self._f(Q.T, targets.T, self._params, self._bodies)
        q_rep, fitness = q_rep.T.copy(), fitness.ravel().copy()
        risky = ~(bound.ravel() <= 1.0)
        if risky.any():  # the numpy AMSI (damped near a singularity) for these few
            a = amsi(self.robot, q_rep[risky])
            score = amsip_from_distances(self.world, a, dist.T[risky], self.potential)
            fitness[risky] = np.where(ok.ravel()[risky] > 0.5, score, 0.0)
        return q_rep, fitness
