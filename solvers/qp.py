"""QP redundancy resolution: constrained differential IK in the joint velocity, NEO-style.

At each period, with x = (q_dot, delta) (delta: a slack on the hand task)::

    min  1/2 w_q |q_dot - l|^2 + 1/2 w_s |delta|^2
    s.t. J q_dot + delta = r_dot_d + Kp (r_d - r)                 hand task, soft (slack)
         n_k^T J_k q_dot <= xi (d_k - d_s) / (d_i - d_s)          every link-body pair with d_k < d_i
         max(-v_max, damper_lower) <= q_dot <= min(v_max, damper_upper)

l = gain * grad AMSIP (or omega), capped at ``max_speed``, plus ``posture_gain`` (q0 - q): the
objective's linear term pushes AMSIP up inside the null space. The joint dampers are
``xi_q (rho - rho_s) / (rho_i - rho_s)`` for a joint within rho_i of its limit (rho its distance to
it). n_k is the unit normal from the link's witness point towards the body, J_k the Jacobian of
that witness point; each pair has three rows, at the closest axis point and at both segment ends.
A start beyond a limit or inside an obstacle gives bounds that point back, clipped so that the QP
stays feasible.

Kinematics, distances, normals and the rows n^T J come from one call of the compiled geometry
kernel (``redopt.geometry.kernel``): the exact SDF distances of the world's primitive shapes, which agree
with FCL to about 1e-5 m (FCL itself cost 150-220 us a step here, the kernel about 50 us). The
AMSI gradient is compiled too (``redopt.compiled``); the QP data live in preallocated arrays.

Backends: any qpsolvers backend (``backend``), dense ones through ``qpsolvers.solve_qp``; ``osqp``
through its native interface, set up once with a fixed sparsity pattern and warm-started. A solver
failure (an exception, no solution, or a non-finite one) falls back to the damped pseudo-inverse
tracking step plus the clipped redundancy term, and is counted in ``Command.info["qp_fallback"]``.
By default (``hold=False``) the command is a feedback law that equals the QP's q_dot at t and
keeps the hand feedback alive at the RK4 stages (see ``hold``).
"""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import numpy as np
import qpsolvers
import scipy.sparse as sp
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsip_gradient import amsi_gradient_function, combine_gradient, potential_groups
from redopt.compiled import fast
from redopt.errors import ConfigError, UnknownNameError
from redopt.geometry import Geometry, GeometryKernel, World
from redopt.manipulability import damping
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from solvers.checks import collision_distances, flag, number, optional_number
from solvers.pinv import MAX_GAIN_KP

__all__ = ["QP", "installed_backends"]

Array = NDArray[np.float64]
_SLACK_BOUND = 1e3  # [m/s] finite bound of the slack for backends that need finite bounds
_INSTALL = "pip install qpsolvers[open_source_solvers]  (or the backend's own package, e.g. pip install daqp)"


def installed_backends() -> tuple[str, ...]:
    """qpsolvers backends installed here."""
    return tuple(sorted(qpsolvers.available_solvers))


class QP(Resolver):
    """Constrained differential IK as a QP with collision velocity dampers and an AMSIP objective.

    Args:
        backend: qpsolvers backend ("daqp" default; see ``installed_backends()``).
        kp: Hand position gain Kp [1/s]; None takes the scenario's.
        objective: "amsip", "omega" or "none": the index pushed up in the null space.
        gain: Gain k of the objective's gradient [rad/s per unit of the index gradient].
        max_speed: Cap on |k grad| [rad/s].
        posture_gain: Pull toward the start posture q0 [1/s] (0: off).
        velocity_weight: w_q, weight of |q_dot - l|^2.
        slack_weight: w_s, weight of the hand-task slack [per (m/s)^2]; large: tracking first.
        collisions: Whether to add the collision rows.
        influence_distance: d_i [m]: pairs closer than this get a collision row.
        safety_distance: d_s [m]: the distance the damper keeps.
        collision_gain: xi [m/s]: approach speed allowed at d_i.
        joint_influence: rho_i [rad]: joints closer than this to a limit get a damper.
        joint_margin: rho_s [rad]: the distance to a limit the damper keeps.
        joint_gain: xi_q [rad/s]: joint speed toward the limit allowed at rho_i.
        hold: Hold the QP's q_dot over the period (True), or (False, default) re-apply its task
            velocity at the RK4 stages: q_dot* + J^+ (r_dot_ref - delta - J q_dot*), the QP's
            own command at t, with the hand feedback kept inside the period.
    """

    name = "qp"
    stochastic = False

    def __init__(
        self,
        backend: str = "daqp",
        kp: float | None = None,
        objective: Literal["amsip", "omega", "none"] = "amsip",
        gain: float = 200.0,
        max_speed: float = 1.0,
        posture_gain: float = 0.0,
        velocity_weight: float = 1.0,
        slack_weight: float = 1e6,
        collisions: bool = True,
        influence_distance: float = 0.1,
        safety_distance: float = 0.005,
        collision_gain: float = 0.2,
        joint_influence: float = 0.3,
        joint_margin: float = 0.05,
        joint_gain: float = 1.0,
        hold: bool = False,
    ) -> None:
        if not isinstance(backend, str) or backend not in qpsolvers.available_solvers:
            shown = repr(backend) if len(repr(backend)) <= 60 else repr(backend)[:55] + "...'"
            raise UnknownNameError(
                f"backend: {shown} is not installed; installed backends: {', '.join(installed_backends())}. "
                f"Install more with: {_INSTALL}"
            )
        if objective not in ("amsip", "omega", "none"):
            raise ConfigError(f"objective: expected 'amsip', 'omega' or 'none', got {objective!r}")
        self.backend, self.objective = backend, objective
        self.kp = optional_number(kp, "kp", 0.0, MAX_GAIN_KP, unit="1/s")
        self.gain = number(gain, "gain", 0.0, 1e6)
        self.max_speed = number(max_speed, "max_speed", 0.0, 100.0, unit="rad/s", low_open=True)
        self.posture_gain = number(posture_gain, "posture_gain", 0.0, 1e3, unit="1/s")
        self.velocity_weight = number(velocity_weight, "velocity_weight", 0.0, 1e12, low_open=True)
        self.slack_weight = number(slack_weight, "slack_weight", 0.0, 1e12, low_open=True)
        self.collisions = flag(collisions, "collisions")
        self.influence_distance, self.safety_distance = collision_distances(influence_distance, safety_distance)
        self.collision_gain = number(collision_gain, "collision_gain", 0.0, 100.0, unit="m/s", low_open=True)
        self.joint_influence = number(joint_influence, "joint_influence", 0.0, 2 * np.pi, unit="rad", low_open=True)
        self.joint_margin = number(joint_margin, "joint_margin", 0.0, 2 * np.pi, unit="rad")
        if self.joint_margin >= self.joint_influence:
            raise ConfigError(
                f"joint_margin: expected less than joint_influence ({joint_influence} rad), got {joint_margin}"
            )
        self.joint_gain = number(joint_gain, "joint_gain", 0.0, 100.0, unit="rad/s", low_open=True)
        self.hold = flag(hold, "hold")

    # -- set-up ---------------------------------------------------------------------------------
    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        robot, world = scenario.robot, scenario.world
        n, m, K = robot.dof, len(robot.task_rows), len(world.pairs)
        self._n, self._m, self._K = n, m, K
        self._rows = list(robot.task_rows)
        self._kp = self.kp if self.kp is not None else scenario.kp
        self._grad: Any = None
        if self.objective == "amsip":
            if scenario.potential.combine != "product":
                raise ConfigError("qp: objective 'amsip' supports the AMSIP combine mode 'product' only")
            self._grad = fast(amsi_gradient_function(scenario))
        elif self.objective == "omega":
            qs = ca.SX.sym("q", n)
            w = symbolic.omega(robot, qs, sqrt_eps=1e-9)  # finite gradient at a singularity
            self._grad = fast(ca.Function("omega_grad", [qs], [w, ca.gradient(w, qs)]))
        # kinematics, distances, normals and Jacobians in one compiled call (redopt.geometry.kernel)
        needs_geometry = K and (self.collisions or (self.objective == "amsip" and self.gain > 0))
        self._kernel = GeometryKernel(world if needs_geometry else World(robot, (), source=world.source))
        self._groups = potential_groups(world, scenario.potential.exempt_target_links)
        # preallocated problem data
        self._P = np.diag(np.r_[np.full(n, self.velocity_weight), np.full(m, self.slack_weight)])
        self._c = np.zeros(n + m)
        self._A = np.zeros((m, n + m))
        self._A[:, n:] = np.eye(m)
        self._b = np.zeros(m)
        self._lb = np.r_[np.zeros(n), np.full(m, -_SLACK_BOUND)]
        self._ub = np.r_[np.zeros(n), np.full(m, _SLACK_BOUND)]
        # collision rows: per pair its closest point, then its segment's two end points (a capsule
        # nearly parallel to a face has its closest point jump between the ends)
        self._G = np.zeros((3 * K, n + m))
        self._h = np.zeros(3 * K)
        self._dist3 = np.zeros(3 * K)
        self._lower, self._upper = robot.lower.tolist(), robot.upper.tolist()
        self._vmax = robot.velocity_limit.tolist()
        self._fallbacks = 0
        self._no_rows = np.zeros(3 * K, dtype=bool)
        rows = m + 3 * K
        self._daqp_A = np.zeros((rows, n + m))
        self._daqp_up = np.zeros(n + m + rows)
        self._daqp_lo = np.full(n + m + rows, -1e30)
        self._daqp_sense = np.zeros(n + m + rows, dtype=np.int32)
        self._daqp_sense[n + m : n + 2 * m] = 5  # the task rows are equalities
        self._osqp: Any = None
        if self.backend == "osqp":
            self._setup_osqp()

    def _setup_osqp(self) -> None:
        import osqp

        n, m, K = self._n, self._m, 3 * self._K
        # constraint rows: task equality (m), collision rows (3 per pair), velocity bounds (n); slack
        # bounds are left to the equality. The dense blocks keep a full, fixed sparsity pattern.
        dense = np.zeros((m + K + n, n + m))
        dense[:m, :] = 1.0
        dense[m : m + K, :n] = 1.0
        dense[m + K :, :n] = np.eye(n)
        pattern = sp.csc_matrix(dense)
        self._osqp_A = pattern.copy()
        self._osqp_rows, self._osqp_cols = _csc_coordinates(pattern)
        self._osqp = osqp.OSQP()
        self._osqp.setup(
            P=sp.csc_matrix(np.triu(self._P)),
            q=self._c,
            A=self._osqp_A,
            l=np.zeros(m + K + n),
            u=np.zeros(m + K + n),
            verbose=False,
            warm_starting=True,
            polishing=True,
            eps_abs=1e-7,
            eps_rel=1e-7,
            max_iter=20000,
        )

    # -- each period --------------------------------------------------------------------------
    def step(self, obs: Observation) -> Command:
        robot, q, n = self.robot, obs.q, self._n
        geo = self._kernel(q)
        J = geo.jacobian[self._rows]
        # objective: pull toward l in the null space
        l = self._redundancy(q, J, geo)
        self._c[:n] = -self.velocity_weight * l
        # task equality
        self._A[:, :n] = J
        self._b[:] = (obs.target_velocity + self._kp * (obs.target - geo.hand))[self._rows]
        self._joint_bounds(q)
        active = self._collision_rows(geo) if self.collisions and self._K else self._no_rows
        x, status = self._solve(active)
        info = {"qp_fallback": 0, "qp_active_collisions": int(active.sum()), "qp_slack_norm": 0.0}
        if x is None:
            self._fallbacks += 1
            qdot = ResolvedRateLaw(obs, self._kp, lambda t, qq: l)(obs.t, q)
            info["qp_fallback"] = 1
        else:
            qdot = x[:n]
            info["qp_slack_norm"] = float(np.linalg.norm(x[n:]))
        info["qp_fallbacks_total"] = self._fallbacks
        info["qp_status"] = status
        vmax = robot.velocity_limit
        qdot = np.clip(qdot, -vmax, vmax)
        if self.hold or x is None:
            return Command(qdot=qdot, info=info)
        slack = x[n:].copy()
        # at (t, q(t)) the law equals the QP's q_dot (J q_dot + slack = task): returned as is
        law = ResolvedRateLaw(obs, self._kp, lambda t, qq: qdot, task_offset=slack, at_start=qdot)
        return Command(law=law, info=info)

    def _joint_bounds(self, q: Array) -> None:
        """Speed limits and the joint dampers xi_q (rho - rho_s) / (rho_i - rho_s) for a joint within
        rho_i of a limit (rho its distance to it), clipped so that lb <= ub always holds. Scalar
        arithmetic: cheaper than numpy calls for a few joints."""
        ri, rm, gain = self.joint_influence, self.joint_margin, self.joint_gain
        lb, ub = self._lb, self._ub
        for j, (qj, lo, hi, v) in enumerate(zip(q.tolist(), self._lower, self._upper, self._vmax, strict=True)):
            up, down = hi - qj, qj - lo
            u = min(v, gain * (up - rm) / (ri - rm)) if up < ri else v
            d = min(v, gain * (down - rm) / (ri - rm)) if down < ri else v
            u = min(max(u, -v), v)
            ub[j], lb[j] = u, min(max(-d, -v), u)

    def _collision_rows(self, geo: Geometry) -> NDArray[np.bool_]:
        """Fill the damper rows n^T J_p q_dot <= xi (d - d_s) / (d_i - d_s) for the closest axis
        point and both segment ends of every pair (a capsule nearly parallel to a face has its
        closest point jump between the ends); return which rows are active (d < d_i)."""
        K, n = self._K, self._n
        dist, G = self._dist3, self._G
        dist[:K] = geo.distance
        dist[K:] = geo.end_distance.T.ravel()
        G[:K, :n] = geo.distance_gradient
        G[K:, :n] = geo.end_distance_gradient.transpose(1, 0, 2).reshape(2 * K, n)
        active = dist < self.influence_distance
        G[:, :n] *= np.where(active, -1.0, 0.0)[:, None]  # n^T J = -d distance / dq
        ratio = (dist - self.safety_distance) / (self.influence_distance - self.safety_distance)
        self._h[:] = np.where(active, np.maximum(self.collision_gain * ratio, -self.collision_gain), 1e9)
        return active

    def _redundancy(self, q: Array, J: Array, geo: Geometry) -> Array:
        l = np.zeros(self._n)
        if self._grad is not None and self.gain > 0:
            if self.objective == "amsip":
                a, ga = self._grad(q, damping(J @ J.T))
                grad = geo.distance_gradient
                g = combine_gradient(self.scenario, float(a[0]), ga, geo.distance, None, grad.__getitem__, self._groups)
            else:
                g = self._grad(q)[1]
            l = self.gain * g
            norm = np.linalg.norm(l)
            if norm > self.max_speed:
                l *= self.max_speed / norm
        if self.posture_gain:
            l = l + self.posture_gain * (self.scenario.q0 - q)
        return l

    def _solve(self, active: NDArray[np.bool_]) -> tuple[Array | None, int]:
        """(x, status): status 0 solved, 1 no solution, 2 non-finite, 3 the backend raised."""
        try:
            if self._osqp is not None:
                x = self._solve_osqp()
            elif self.backend == "daqp":
                x = self._solve_daqp()
            else:
                G = self._G[active] if np.any(active) else None
                h = self._h[active] if np.any(active) else None
                x = qpsolvers.solve_qp(
                    self._P, self._c, G, h, self._A, self._b, self._lb, self._ub, solver=self.backend
                )
        except Exception:  # a backend's failure must not leave the control loop
            return None, 3
        if x is None:
            return None, 1
        if not np.all(np.isfinite(x)):
            return None, 2
        return np.asarray(x, dtype=float), 0

    def _solve_daqp(self) -> Array | None:
        """DAQP through its native interface: simple bounds on x, then the task equality (sense 5)
        and every collision row (inactive ones carry an upper bound of 1e9)."""
        import daqp

        n, m = self._n, self._m
        nx = n + m
        A = self._daqp_A
        A[:m] = self._A
        A[m:] = self._G
        self._daqp_up[:nx], self._daqp_lo[:nx] = self._ub, self._lb
        self._daqp_up[nx : nx + m] = self._b
        self._daqp_lo[nx : nx + m] = self._b
        self._daqp_up[nx + m :] = self._h
        x, _, exitflag, _ = daqp.solve(self._P, self._c, A, self._daqp_up, self._daqp_lo, self._daqp_sense)
        return np.asarray(x) if exitflag >= 1 else None

    def _solve_osqp(self) -> Array | None:
        n, m, K = self._n, self._m, 3 * self._K
        full = np.zeros((m + K + n, n + m))
        full[:m] = self._A
        full[m : m + K] = self._G
        full[m + K :, :n] = np.eye(n)
        l = np.r_[self._b, np.full(K, -np.inf), self._lb[:n]]
        u = np.r_[self._b, self._h, self._ub[:n]]
        self._osqp.update(q=self._c, Ax=full[self._osqp_rows, self._osqp_cols], l=l, u=u)
        res = self._osqp.solve(raise_error=False)
        status = getattr(res.info, "status_val", None)
        if status not in (1, 2):  # solved, solved inaccurate
            return None
        return np.asarray(res.x)


def _csc_coordinates(M: sp.csc_matrix) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Row and column of every stored entry of a CSC matrix, in storage order (OSQP's Ax order)."""
    cols = np.repeat(np.arange(M.shape[1]), np.diff(M.indptr))
    return M.indices.copy(), cols
