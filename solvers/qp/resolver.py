"""The QP resolver: constrained differential IK in x = (q_dot, delta), NEO-style.

At each period, with delta a slack on the hand task (docs/resolvers.md, "The QP resolver")::

    min  1/2 w_q |q_dot - l|^2 + 1/2 w_s |delta|^2                  RedundancyObjective
    s.t. J q_dot + delta = r_dot_d + Kp (r_d - r)   (m rows)         HandTask
         n_k^T J_k q_dot <= xi (d_k - d_s) / (d_i - d_s),  d_k < d_i  CollisionDampers
         max(-v_max, damper_lower) <= q_dot <= min(v_max, damper_upper)  JointDampers

A pose task (``Robot.task_rows`` with angular rows) has J the m task rows of the 6-row hand
Jacobian and appends omega_d + Kp e_R to the right-hand side (``HandTask``); the slack, the
objective's P and the law handed to the simulator have m entries or rows likewise.
``QP.problem(obs)`` builds this :class:`~solvers.qp.problem.Problem` from the pieces without
solving it; ``step`` solves it with the backend adapter (``make_backend``: DAQP and OSQP native,
every other installed solver through qpsolvers). Kinematics, distances, the index gradient and
the dampers' rows come from one call of the compiled geometry kernel (``redopt.geometry.kernel``
with the terms of ``solvers.qp.terms``). A failed solve (status 1 no
solution, 2 non-finite, 3 the backend raised) falls back to the damped pseudo-inverse tracking
step plus the clipped redundancy term, counted in ``Command.info["qp_fallback"]``. By default
(``hold=False``) the command is a feedback law that equals the QP's q_dot at t and keeps the hand
feedback alive at the RK4 stages (see ``hold``).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from redopt.errors import UnknownNameError
from redopt.geometry import GeometryKernel, World
from redopt.manipulability import damping
from redopt.period_guard import Check, PeriodGuard
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import KP_SETTING, Command, Observation, Resolver, setting
from redopt.scenario import Scenario, require_start_clear
from redopt.settings import require_less
from solvers.qp.backend import Backend
from solvers.qp.collision_dampers import CollisionDampers
from solvers.qp.daqp_backend import DAQPBackend
from solvers.qp.hand_task import HandTask
from solvers.qp.joint_dampers import JointDampers
from solvers.qp.osqp_backend import OSQPBackend
from solvers.qp.problem import Problem
from solvers.qp.qpsolvers_backend import QpsolversBackend
from solvers.qp.redundancy_objective import RedundancyObjective
from solvers.qp.terms import qp_params, qp_terms

__all__ = ["QP", "DamperIK", "installed_backends", "make_backend", "NATIVE_BACKENDS"]

_INSTALL = "pip install qpsolvers[open_source_solvers]  (or the backend's own package, e.g. pip install daqp)"

NATIVE_BACKENDS: dict[str, type[Backend]] = {"daqp": DAQPBackend, "osqp": OSQPBackend}
"""The backends with a native adapter; every other installed one goes through qpsolvers."""


def installed_backends() -> tuple[str, ...]:
    """qpsolvers backends installed here."""
    import qpsolvers  # imported on use: a command refused before solving does not load the solvers

    return tuple(sorted(qpsolvers.available_solvers))


def make_backend(name: str, problem: Problem) -> Backend:
    """The adapter of backend ``name``, set up for problems of the shape of ``problem``; an
    UnknownNameError lists the installed ones and how to install more."""
    if name not in installed_backends():
        raise UnknownNameError(
            f"backend: {name!r} is not installed; installed backends: {', '.join(installed_backends())}. "
            f"Install more with: {_INSTALL}"
        )
    native = NATIVE_BACKENDS.get(name)
    return native(problem) if native is not None else QpsolversBackend(problem, name)


class DamperIK(Resolver):
    """Differential IK with collision and joint velocity dampers and a redundancy objective: the
    problem and the period guard that ``qp`` (a weighted QP) and ``hqp`` (strict priorities) share.
    A subclass says how the problem is solved (:meth:`make_solver`) and weighted (:meth:`weights`)."""

    geometry = "kernel"
    stochastic = False

    kp: float | None = KP_SETTING
    objective: Literal["amsip", "omega", "none"] = setting("The index pushed up in the null space", default="amsip")
    gain: float = setting(
        "Gain k of the objective's gradient",
        default=200.0,
        unit="rad/s per unit of the index gradient",
        low=0.0,
        high=1e6,
    )
    max_speed: float = setting("Cap on |k grad|", default=1.0, unit="rad/s", low=0.0, high=100.0, low_open=True)
    posture_gain: float = setting(
        "Pull toward the start posture q0 (0: off)", default=0.0, unit="1/s", low=0.0, high=1e3
    )
    collisions: bool = setting("Whether to add the collision rows", default=True)
    influence_distance: float = setting(
        "d_i: pairs closer than this get a collision row", default=0.1, unit="m", low=0.0, high=10.0, low_open=True
    )
    safety_distance: float = setting("d_s: the distance the damper keeps", default=0.005, unit="m", low=0.0, high=10.0)
    collision_gain: float = setting(
        "xi: approach speed allowed at d_i", default=0.2, unit="m/s", low=0.0, high=100.0, low_open=True
    )
    joint_influence: float = setting(
        "rho_i: joints closer than this to a limit get a damper",
        default=0.3,
        unit="rad",
        low=0.0,
        high=2 * np.pi,
        low_open=True,
    )
    joint_margin: float = setting(
        "rho_s: the distance to a limit the damper keeps", default=0.05, unit="rad", low=0.0, high=2 * np.pi
    )
    joint_gain: float = setting(
        "xi_q: joint speed toward the limit allowed at rho_i",
        default=1.0,
        unit="rad/s",
        low=0.0,
        high=100.0,
        low_open=True,
    )
    guard: bool = setting(
        "Check each period's RK4 stages against the safety distance and correct the command "
        "(redopt/period_guard.py): tightened rows, then a held, scaled-back q_dot",
        default=True,
    )
    hold: bool = setting(
        "Hold the QP's q_dot over the period (true), or (false) re-apply its task velocity at the RK4 stages: "
        "q_dot* + J^+ (r_dot_ref - delta - J q_dot*), the QP's own command at t with the hand feedback kept",
        default=False,
    )

    def check_settings(self) -> None:
        super().check_settings()
        require_less(self, "safety_distance", "influence_distance")
        require_less(self, "joint_margin", "joint_influence")

    def weights(self) -> tuple[float, float]:
        """(w_q, w_s): the weights of |q_dot - l|^2 and of the task slack in the problem's objective."""
        return 1.0, 1.0

    def make_solver(self, problem: Problem) -> Backend:
        """What solves ``problem`` each period (a :class:`~solvers.qp.backend.Backend`)."""
        raise NotImplementedError

    # -- set-up ---------------------------------------------------------------------------------
    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        if self.collisions:
            require_start_clear(scenario, self.safety_distance, self.name)
        robot, world = scenario.robot, scenario.world
        n, m, K = robot.dof, len(robot.task_rows), len(world.pairs)
        self._n, self._K = n, K
        self._rows = list(robot.task_rows)
        self._kp = self.hand_gain
        self._objective = RedundancyObjective(
            scenario,
            self.objective,
            self.gain,
            self.max_speed,
            self.posture_gain,
            *self.weights(),
        )
        self._task = HandTask(n, robot.task_rows, self._kp)
        self._joint_dampers = JointDampers(robot, m, self.joint_influence, self.joint_margin, self.joint_gain)
        self._collision_dampers = CollisionDampers(
            K, n, m, self.influence_distance, self.safety_distance, self.collision_gain
        )
        # kinematics, distances, the index gradient and the dampers in one compiled call (solvers.qp.terms)
        needs_geometry = bool(K) and (self.collisions or (self.objective == "amsip" and self.gain > 0))
        self._kernel = GeometryKernel(
            world if needs_geometry else World(robot, (), source=world.source),
            label=f"the QP's {'geometry' if needs_geometry else 'kinematics'} kernel for {scenario.name!r}",
            terms=qp_terms(scenario, self._objective, needs_geometry, self.collisions),
        )
        self._params = qp_params(scenario.potential.sigma, self._collision_dampers.params, self._joint_dampers.params)
        self._damped = self._objective.uses_index and self.objective == "amsip"
        self._problem = Problem.assemble(
            self._objective.record, self._task.record, self._joint_dampers.record, self._collision_dampers.record
        )
        self._backend = self.make_solver(self._problem)
        self._vmax = robot.velocity_limit.copy()
        self._vmin = -self._vmax
        self._fallbacks = 0
        self._guard = PeriodGuard(world, self.safety_distance) if self.guard and self.collisions and K else None
        self._d0, self._gradient = np.zeros(K), np.zeros((K, n))

    # -- each period --------------------------------------------------------------------------
    def problem(self, obs: Observation) -> Problem:
        """The QP at ``obs`` (after ``reset``), built but not solved. Its arrays are the
        resolver's buffers, overwritten by the next call or step (``Problem.copy`` keeps one)."""
        q, p, kernel = obs.q, self._params, self._kernel
        # a dynamic scene: the bodies as seen at t (the kernel takes their poses as parameters)
        poses = obs.body_poses if kernel.dynamic and obs.dynamic else None
        geo = kernel(q, poses, p)
        terms = kernel.terms
        if self._damped:  # AMSI with the pseudo-inverse's damping near a singularity: a second call
            lam2 = float(damping(terms["gram"]))
            if lam2:
                p[0] = lam2
                geo = kernel(q, poses, p)
                p[0] = 0.0
        if self._guard is not None:
            self._d0[:] = geo.distance
            self._gradient[:] = geo.distance_gradient
        J = terms["task_rows"]  # the task rows of the 6-row hand Jacobian (m, n)
        self._objective.compute(q, terms["index_gradient"])
        self._task.compute(obs, J, geo.hand, geo.rotation)
        self._joint_dampers.compute(terms["lower"], terms["upper"])
        if self.collisions and self._K:
            self._collision_dampers.compute(terms["rows"], terms["bound"], terms["active"], geo, obs.pair_velocity())
        return self._problem

    def step(self, obs: Observation) -> Command:
        problem = self.problem(obs)
        x, status = self._backend.solve(problem)
        info = {
            "qp_fallback": 0,
            "qp_active_collisions": int(np.count_nonzero(problem.active)),
            "qp_slack_norm": 0.0,
            "qp_guard_resolves": 0,
            "qp_guard_scale": 1.0,
            "qp_status": status,
        }
        command = self._command(obs, x, info)
        if self._guard is not None:
            held, info["qp_guard_resolves"], info["qp_guard_scale"] = self._guard.guarded(
                obs,
                command.law,
                command.evaluate(obs.t, obs.q),
                self._d0,
                lambda check: self._resolve(obs, check, info),
            )
            if held is not None:  # corrected: held, so that the states checked are the states visited
                command = Command(qdot=held, info=info)
        self._fallbacks += int(info["qp_fallback"])
        info["qp_fallbacks_total"] = self._fallbacks
        return command

    def _resolve(self, obs: Observation, check: Check, info: dict[str, float]) -> np.ndarray | None:
        """The guard's step 2: the problem's rows tightened where ``check`` falls short, solved
        again; the new q_dot (clipped), or None when the solve fails."""
        problem = self._problem
        PeriodGuard.tighten(check, self._d0, self._gradient, obs.h, problem.G[:, : self._n], problem.h, problem.active)
        x, info["qp_status"] = self._backend.solve(problem)
        if x is None:
            return None
        info["qp_slack_norm"] = math.sqrt(float(x[self._n :] @ x[self._n :]))
        return np.minimum(np.maximum(x[: self._n], self._vmin), self._vmax)

    def _command(self, obs: Observation, x: np.ndarray | None, info: dict[str, float]) -> Command:
        """The command of the QP's solution x (None: the fallback), its counts in ``info``."""
        q, n = obs.q, self._n
        if x is None:
            l = self._problem.l
            qdot = ResolvedRateLaw(obs, self._kp, lambda t, qq: l)(obs.t, q)
            info["qp_fallback"], info["qp_slack_norm"] = 1, 0.0
        else:
            qdot = x[:n]
            slack = x[n:]
            info["qp_fallback"], info["qp_slack_norm"] = 0, math.sqrt(float(slack @ slack))
        qdot = np.minimum(np.maximum(qdot, self._vmin), self._vmax)  # a fresh array
        if self.hold or x is None:
            return Command(qdot=qdot, info=info)
        # at (t, q(t)) the law equals the QP's q_dot (J q_dot + slack = task): returned as is
        law = ResolvedRateLaw(obs, self._kp, lambda t, qq: qdot, task_offset=x[n:].copy(), at_start=qdot)
        return Command(law=law, info=info)


class QP(DamperIK):
    """Constrained differential IK as a QP with collision velocity dampers and an AMSIP objective."""

    name = "qp"

    backend: str = setting(
        "qpsolvers backend (see installed_backends())",
        default="daqp",
        choices=installed_backends,
        hint=f"Install more with: {_INSTALL}",
    )
    velocity_weight: float = setting("w_q, weight of |q_dot - l|^2", default=1.0, low=0.0, high=1e12, low_open=True)
    slack_weight: float = setting(
        "w_s, weight of the hand-task slack; large: tracking first",
        default=1e6,
        unit="per (m/s)^2",
        low=0.0,
        high=1e12,
        low_open=True,
    )

    def weights(self) -> tuple[float, float]:
        return self.velocity_weight, self.slack_weight

    def make_solver(self, problem: Problem) -> Backend:
        return make_backend(self.backend, problem)
