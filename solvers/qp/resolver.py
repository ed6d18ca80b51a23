"""The QP resolver: constrained differential IK in x = (q_dot, delta), NEO-style.

At each period, with delta a slack on the hand task (docs/resolvers.md, "The QP resolver")::

    min  1/2 w_q |q_dot - l|^2 + 1/2 w_s |delta|^2                  RedundancyObjective
    s.t. J q_dot + delta = r_dot_d + Kp (r_d - r)                    HandTask
         n_k^T J_k q_dot <= xi (d_k - d_s) / (d_i - d_s),  d_k < d_i  CollisionDampers
         max(-v_max, damper_lower) <= q_dot <= min(v_max, damper_upper)  JointDampers

``QP.problem(obs)`` builds this :class:`~solvers.qp.problem.Problem` from the pieces without
solving it; ``step`` solves it with the backend adapter (``make_backend``: DAQP and OSQP native,
every other installed solver through qpsolvers). Kinematics, distances and the rows n^T J come
from one call of the compiled geometry kernel (``redopt.kernel``). A failed solve (status 1 no
solution, 2 non-finite, 3 the backend raised) falls back to the damped pseudo-inverse tracking
step plus the clipped redundancy term, counted in ``Command.info["qp_fallback"]``. By default
(``hold=False``) the command is a feedback law that equals the QP's q_dot at t and keeps the hand
feedback alive at the RK4 stages (see ``hold``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import qpsolvers

from redopt.errors import ConfigError, UnknownNameError
from redopt.kernel import Geometry, GeometryKernel
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver
from redopt.scenario import Scenario
from redopt.world import World
from solvers.checks import collision_distances, flag, number, optional_number
from solvers.pinv import MAX_GAIN_KP
from solvers.qp.backend import Backend
from solvers.qp.collision_dampers import CollisionDampers
from solvers.qp.daqp_backend import DAQPBackend
from solvers.qp.hand_task import HandTask
from solvers.qp.joint_dampers import JointDampers
from solvers.qp.osqp_backend import OSQPBackend
from solvers.qp.problem import Problem
from solvers.qp.qpsolvers_backend import QpsolversBackend
from solvers.qp.redundancy_objective import RedundancyObjective

__all__ = ["QP", "installed_backends", "make_backend", "NATIVE_BACKENDS"]

_INSTALL = "pip install qpsolvers[open_source_solvers]  (or the backend's own package, e.g. pip install daqp)"

NATIVE_BACKENDS: dict[str, type[Backend]] = {"daqp": DAQPBackend, "osqp": OSQPBackend}
"""The backends with a native adapter; every other installed one goes through qpsolvers."""


def installed_backends() -> tuple[str, ...]:
    """qpsolvers backends installed here."""
    return tuple(sorted(qpsolvers.available_solvers))


def make_backend(name: str, problem: Problem) -> Backend:
    """The adapter of backend ``name``, set up for problems of the shape of ``problem``; an
    UnknownNameError lists the installed ones and how to install more."""
    if name not in qpsolvers.available_solvers:
        raise UnknownNameError(
            f"backend: {name!r} is not installed; installed backends: {', '.join(installed_backends())}. "
            f"Install more with: {_INSTALL}"
        )
    native = NATIVE_BACKENDS.get(name)
    return native(problem) if native is not None else QpsolversBackend(problem, name)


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
        self._n, self._K = n, K
        self._rows = list(robot.task_rows)
        self._kp = self.kp if self.kp is not None else scenario.kp
        self._objective = RedundancyObjective(
            scenario,
            self.objective,
            self.gain,
            self.max_speed,
            self.posture_gain,
            self.velocity_weight,
            self.slack_weight,
        )
        # kinematics, distances, normals and Jacobians in one compiled call (redopt.kernel)
        needs_geometry = K and (self.collisions or (self.objective == "amsip" and self.gain > 0))
        self._kernel = GeometryKernel(world if needs_geometry else World(robot, (), source=world.source))
        self._task = HandTask(n, robot.task_rows, self._kp)
        self._joint_dampers = JointDampers(robot, m, self.joint_influence, self.joint_margin, self.joint_gain)
        self._collision_dampers = CollisionDampers(
            K, n, m, self.influence_distance, self.safety_distance, self.collision_gain
        )
        self._problem = Problem.assemble(
            self._objective.record, self._task.record, self._joint_dampers.record, self._collision_dampers.record
        )
        self._backend = make_backend(self.backend, self._problem)
        self._fallbacks = 0

    # -- each period --------------------------------------------------------------------------
    def problem(self, obs: Observation) -> Problem:
        """The QP at ``obs`` (after ``reset``), built but not solved. Its arrays are the
        resolver's buffers, overwritten by the next call or step (``Problem.copy`` keeps one)."""
        q = obs.q
        geo: Geometry = self._kernel(q)
        J = geo.jacobian[self._rows]
        self._objective.compute(q, J, geo)
        self._task.compute(obs, J, geo.hand)
        self._joint_dampers.compute(q)
        if self.collisions and self._K:
            self._collision_dampers.compute(geo)
        return self._problem

    def step(self, obs: Observation) -> Command:
        robot, q, n = self.robot, obs.q, self._n
        problem = self.problem(obs)
        x, status = self._backend.solve(problem)
        info = {"qp_fallback": 0, "qp_active_collisions": int(problem.active.sum()), "qp_slack_norm": 0.0}
        if x is None:
            self._fallbacks += 1
            l = problem.l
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
