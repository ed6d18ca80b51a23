"""Receding-horizon redundancy resolution with CasADi (multiple shooting), built once per scenario.

State q, control q_dot, N steps of length dt (a multiple of h)::

    min  sum_k  w_track |r(q_k) - r_d(t + k dt)|^2 - w_amsi AMSI(q_k) + w_u |u_k|^2 + w_du |u_k - u_{k-1}|^2
    s.t. q_{k+1} = q_k + dt u_k,  q_0 = q(t),  joint limits on q_k,  speed limits on u_k,
         d_p(q_k) ~ d_p(q^_k) + grad d_p(q^_k) (q_k - q^_k) >= d_s   for pairs within d_i at q^_k

The targets are the previewed path points the measurement block sees (beyond the window: its edge).
FCL distances cannot be differentiated by CasADi: they are linearised around the shifted previous
plan q^ (distance and -n^T J_axis of the closest axis point, passed as parameters); the error of
that model is second order in |q_k - q^_k|. AMSI is the smooth closed form of ``redopt.symbolic``.
The first control is applied, held over the period. The NLP is solved by IPOPT (exact Hessian,
the graph expanded to SX), warm-started from the shifted previous solution and multipliers. A
real-time iteration with CasADi's ``sqpmethod`` and qpOASES was tried and is not offered: its
QPs failed on these scenes and the hand drifted 0.79 m RMS. A failed solve applies the shifted
previous plan's next control (or, at the first step, the damped pseudo-inverse tracking step)
and is counted in ``Command.info``.
"""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.checks import require_positive
from redopt.errors import ConfigError
from redopt.kinematics import point_jacobians
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario

__all__ = ["MPC"]

Array = NDArray[np.float64]


class MPC(Resolver):
    """CasADi receding-horizon resolver.

    Args:
        horizon: Number N of steps.
        steps_per_interval: dt = steps_per_interval * h [s].
        track_weight: w_track [per m^2].
        amsi_weight: w_amsi (0: pure tracking).
        effort_weight: w_u [per (rad/s)^2].
        smooth_weight: w_du [per (rad/s)^2].
        collisions: Whether to add the linearised clearance constraints.
        influence_distance: d_i [m]: pairs within it at the previous plan get a constraint.
        safety_distance: d_s [m].
        solver: "ipopt" (the only one offered for now; see the module docstring).
        max_iter: Iteration limit of the solver.
        hessian: "exact" (default) or "limited-memory" (IPOPT's L-BFGS, which did not converge in 100
            iterations on the PA10 scenes).
    """

    name = "mpc"

    def __init__(
        self,
        horizon: int = 10,
        steps_per_interval: int = 1,
        track_weight: float = 1e4,
        amsi_weight: float = 1.0,
        effort_weight: float = 1e-3,
        smooth_weight: float = 1e-2,
        collisions: bool = True,
        influence_distance: float = 0.1,
        safety_distance: float = 0.005,
        solver: Literal["ipopt"] = "ipopt",
        max_iter: int = 100,
        hessian: Literal["exact", "limited-memory"] = "exact",
    ) -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ConfigError(f"horizon: expected a whole number N >= 1, got {horizon!r}")
        if int(steps_per_interval) != steps_per_interval or steps_per_interval < 1:
            raise ConfigError(f"steps_per_interval: expected a whole number >= 1, got {steps_per_interval!r}")
        if solver != "ipopt":
            raise ConfigError(f"solver: expected 'ipopt', got {solver!r}")
        self.horizon, self.steps_per_interval = int(horizon), int(steps_per_interval)
        self.track_weight = require_positive(track_weight, "track_weight")
        self.amsi_weight = require_positive(amsi_weight, "amsi_weight", allow_zero=True)
        self.effort_weight = require_positive(effort_weight, "effort_weight", allow_zero=True)
        self.smooth_weight = require_positive(smooth_weight, "smooth_weight", allow_zero=True)
        self.collisions = bool(collisions)
        self.influence_distance = require_positive(influence_distance, "influence_distance")
        self.safety_distance = require_positive(safety_distance, "safety_distance", allow_zero=True)
        self.solver, self.max_iter = solver, int(max_iter)
        if hessian not in ("exact", "limited-memory"):
            raise ConfigError(f"hessian: expected 'exact' or 'limited-memory', got {hessian!r}")
        self.hessian = hessian

    # -- build once -----------------------------------------------------------------------------
    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        robot, world = scenario.robot, scenario.world
        n, N, K = robot.dof, self.horizon, len(world.pairs)
        self._n, self._N, self._K = n, N, K
        self._dt = self.steps_per_interval * scenario.h
        qs = ca.SX.sym("q", n)
        f_hand = ca.Function("hand", [qs], [symbolic.hand_position(robot, qs)])
        f_amsi = ca.Function("amsi", [qs], [symbolic.amsi(robot, qs, sqrt_eps=1e-9, damping2=1e-8)])
        X = ca.MX.sym("X", n, N + 1)
        U = ca.MX.sym("U", n, N)
        x0, u_prev = ca.MX.sym("x0", n), ca.MX.sym("u_prev", n)
        R = ca.MX.sym("R", 3, N)
        Dlin, Glin, Xbar = ca.MX.sym("D", K, N), ca.MX.sym("G", K * n, N), ca.MX.sym("Xbar", n, N)
        cost: Any = 0
        g = [X[:, 0] - x0]
        for k in range(N):
            g.append(X[:, k + 1] - X[:, k] - self._dt * U[:, k])
            e = f_hand(X[:, k + 1]) - R[:, k]
            cost += self.track_weight * ca.sumsqr(e) - self.amsi_weight * f_amsi(X[:, k + 1])
            du = U[:, k] - (u_prev if k == 0 else U[:, k - 1])
            cost += self.effort_weight * ca.sumsqr(U[:, k]) + self.smooth_weight * ca.sumsqr(du)
        n_eq = n * (N + 1)
        if self.collisions and K:
            for k in range(N):
                Gk = ca.reshape(Glin[:, k], n, K).T  # (K, n)
                g.append(Dlin[:, k] + ca.mtimes(Gk, X[:, k + 1] - Xbar[:, k]))
        w = ca.veccat(X, U)
        p = ca.veccat(x0, u_prev, R, Dlin, Glin, Xbar)
        nlp = {"x": w, "f": cost, "g": ca.vertcat(*g), "p": p}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.max_iter": self.max_iter,
            "ipopt.sb": "yes",
            "ipopt.warm_start_init_point": "yes",
            "ipopt.tol": 1e-6,
            "expand": True,
            "ipopt.hessian_approximation": self.hessian,
        }
        self._solve = ca.nlpsol("mpc", self.solver, nlp, opts)  # type: ignore[arg-type]
        n_g = n_eq + (K * N if self.collisions and K else 0)
        self._lbg = np.zeros(n_g)
        self._ubg = np.zeros(n_g)
        if n_g > n_eq:
            self._lbg[n_eq:] = self.safety_distance
            self._ubg[n_eq:] = np.inf
        vmax = robot.velocity_limit
        self._lbx = np.concatenate([np.tile(robot.lower, N + 1), np.tile(-vmax, N)])
        self._ubx = np.concatenate([np.tile(robot.upper, N + 1), np.tile(vmax, N)])
        self._X = np.tile(scenario.q0[:, None], (1, N + 1))
        self._U = np.zeros((n, N))
        self._lam_g: Any = None
        self._lam_x: Any = None
        self._u_last = np.zeros(n)
        self._failures = 0
        self._attach = np.array([robot.links[li].end for li, _ in world.pairs], dtype=int)

    # -- each period ------------------------------------------------------------------------------
    def _linearise(self, Xbar: Array) -> tuple[Array, Array]:
        robot, world, n, N, K = self.robot, self.scenario.world, self._n, self._N, self._K
        D = np.ones((K, N))
        G = np.zeros((K * n, N))
        if not (self.collisions and K):
            return D, G
        for k in range(N):
            q = np.clip(Xbar[:, k], robot.lower, robot.upper)
            T = robot.fk(q)
            d = world.distances(q, cutoff=self.influence_distance, frames=T)
            near = np.flatnonzero(d.exact & (d.distance < self.influence_distance) & np.all(np.isfinite(d.normal), 1))
            if near.size == 0:
                continue
            Jp = point_jacobians(T, self._attach[near], d.on_axis[near])
            grad = -np.einsum("ki,kij->kj", d.normal[near], Jp)  # d distance / d q
            Dk = np.ones(K)
            Gk = np.zeros((K, n))
            Dk[near] = d.distance[near]
            Gk[near] = grad
            D[:, k] = Dk
            G[:, k] = Gk.reshape(-1)
        return D, G

    def step(self, obs: Observation) -> Command:
        n, N = self._n, self._N
        q = np.asarray(obs.q)
        # warm start: the previous plan shifted by one period
        X0 = np.concatenate([self._X[:, 1:], self._X[:, -1:]], axis=1)
        X0[:, 0] = q
        U0 = np.concatenate([self._U[:, 1:], self._U[:, -1:]], axis=1)
        times = np.minimum(obs.t + self._dt * np.arange(1, N + 1), obs.t + obs.window)
        R = np.stack([obs.target_at(float(tk))[0] for tk in times], axis=1)
        Xbar = X0[:, 1:]
        D, G = self._linearise(Xbar)
        p = np.concatenate(
            [q, self._u_last, R.ravel(order="F"), D.ravel(order="F"), G.ravel(order="F"), Xbar.ravel(order="F")]
        )
        w0 = np.concatenate([X0.ravel(order="F"), U0.ravel(order="F")])
        args: dict[str, Any] = {
            "x0": w0,
            "p": p,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if self._lam_g is not None:
            args["lam_g0"], args["lam_x0"] = self._lam_g, self._lam_x
        failed, iterations = False, -1
        try:
            sol = self._solve(**args)
            stats = self._solve.stats()
            iterations = int(stats.get("iter_count", -1))
            failed = not stats.get("success", False)
            wopt = np.asarray(sol["x"]).ravel()
            if not np.all(np.isfinite(wopt)):
                failed = True
        except Exception:  # a solver crash must not leave the control loop
            failed = True
        if failed:
            self._failures += 1
            u = U0[:, 0] if np.any(self._U) else ResolvedRateLaw(obs, self.scenario.kp)(obs.t, q)
        else:
            Xs = wopt[: n * (N + 1)].reshape((n, N + 1), order="F")
            Us = wopt[n * (N + 1) :].reshape((n, N), order="F")
            self._X, self._U = Xs, Us
            self._lam_g, self._lam_x = sol["lam_g"], sol["lam_x"]
            u = Us[:, 0]
        u = np.clip(u, -self.robot.velocity_limit, self.robot.velocity_limit)
        self._u_last = u
        info = {"mpc_failed": int(failed), "mpc_failures_total": self._failures, "mpc_iterations": iterations}
        return Command(qdot=u, info=info)
