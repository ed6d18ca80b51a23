"""``mppi``: model-predictive path integral control (Williams et al. 2017; the sampling MPC of STORM
and cuRobo) over the redundancy, the sampling counterpart of the paper's GA.

Each period, K rollouts of N stages of dt = ``steps_per_stage`` h start at q(t). Rollout k at stage j moves
with the resolved-rate step and a perturbed null-space velocity::

    u_kj = J^+ v_j + (I - J^+ J) (U_j + eps_kj),   eps_kj ~ N(0, sigma^2 I)   [rad/s]
    q_k,j+1 = clip(q_kj + dt clip(u_kj, -v_max, v_max), lower, upper)

with v_j = dr_d(t_j) + Kp (r_d(t_j) - r(q_kj)) the task velocity (a pose task adds its angular
rows), J^+ the damped pseudo-inverse, U the plan of null-space velocities. Its cost is

    S_k = sum_j [ w_c sum_pairs max(0, (d_i - d)/(d_i - d_s))^2 + 1e3 #(d <= d_s)
                + w_l sum_joints max(0, (rho - dq)/rho)^2 + w_e dt |U_j + eps_kj|^2 ]
          - w_a AMSIP(q_kN) / max(AMSIP(q(t)), max_k AMSIP(q_kN))

(the clearance barrier, the joint-limit barrier, dq a joint's distance to its nearer limit, and
the null-space effort, which keeps the plan from drifting along directions nothing else scores, at
every stage; AMSIP at the end). The plan moves to the weighted mean of
the samples, U <- U + sum_k w_k eps_k with w_k proportional to exp(-(S_k - min S) / (lambda
median(S - min S))) (the temperature lambda in units of the median excess cost, so that a few
colliding rollouts do not flatten the weights), and the command is the resolved-
rate law with U_0 as its redundancy term (Eq. 1); the plan is then shifted by a stage for the
next period. Kinematics and distances come from the compiled geometry kernel over all K samples
at once; the draws from the run's generator, so a seed reproduces a run.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redopt.amsip import amsip_from_distances
from redopt.geometry import GeometryKernel, World
from redopt.manipulability import amsi
from redopt.orientation import orientation_error
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import KP_SETTING, Command, Observation, Resolver, setting
from redopt.scenario import Scenario
from redopt.settings import require_less
from solvers.mpc import predicted_poses

__all__ = ["MPPI"]

Array = NDArray[np.float64]
_DAMPING2 = 1e-6  # [m^2] the damped pseudo-inverse's lambda^2 in the rollouts
_COLLISION_COST = 1e3  # per stage and pair at or inside the safety distance


class MPPI(Resolver):
    """Model-predictive path integral control: K seeded rollouts of null-space perturbations."""

    name = "mppi"
    geometry = "kernel"

    kp: float | None = KP_SETTING
    samples: int = setting("K, rollouts per period", default=64, low=2, high=4096)
    horizon: int = setting("N, stages of a rollout", default=8, low=1, high=200)
    steps_per_stage: int = setting(
        "Periods per rollout stage: a stage lasts dt = steps_per_stage * h [s]", default=4, low=1, high=100
    )
    noise: float = setting(
        "sigma of the null-space velocity perturbations", default=0.3, unit="rad/s", low=0.0, high=10.0, low_open=True
    )
    temperature: float = setting(
        "lambda, in units of the median excess cost of the rollouts over the best",
        default=0.3,
        low=0.0,
        high=100.0,
        low_open=True,
    )
    amsip_weight: float = setting("w_a, weight of AMSIP at the rollout's end", default=1.0, low=0.0, high=1e6)
    clearance_weight: float = setting("w_c, weight of the clearance barrier", default=100.0, low=0.0, high=1e9)
    limit_weight: float = setting("w_l, weight of the joint-limit barrier", default=100.0, low=0.0, high=1e9)
    effort_weight: float = setting(
        "w_e, weight of the null-space effort sum_j |U_j + eps_kj|^2 dt",
        default=0.0,
        unit="per rad^2/s",
        low=0.0,
        high=1e9,
    )
    joint_margin: float = setting(
        "rho: joints closer than this to a limit cost", default=0.1, unit="rad", low=0.0, high=3.0, low_open=True
    )
    influence_distance: float = setting(
        "d_i: pairs closer than this cost", default=0.1, unit="m", low=0.0, high=10.0, low_open=True
    )
    safety_distance: float = setting("d_s: the barrier's zero", default=0.005, unit="m", low=0.0, high=10.0)

    def check_settings(self) -> None:
        super().check_settings()
        require_less(self, "safety_distance", "influence_distance")

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        robot, world = scenario.robot, scenario.world
        self._n, self._rows = robot.dof, list(robot.task_rows)
        self._pose = max(robot.task_rows) >= 3
        self._pairs = len(world.pairs)
        self._kernel = GeometryKernel(
            world if self._pairs else World(robot, (), source=world.source),
            batch=self.samples,
            label=f"the MPPI's batched geometry kernel for {scenario.name!r} ({self.samples} samples)",
        )
        self._plan = np.zeros((self.horizon, self._n))  # U: the null-space velocities of the stages
        self._vmax = robot.velocity_limit.copy()

    def _task_velocity(self, obs: Observation, t: float, hand: Array, rotation: Array | None) -> Array:
        """v_j of every sample (K, m) at time t (within the visibility window)."""
        target, velocity = obs.target_at(t)
        linear = velocity + self.hand_gain * (target - hand)
        if not self._pose:
            return linear[:, self._rows]
        assert rotation is not None
        R_d, omega_d = obs.orientation_at(t)
        angular = omega_d + self.hand_gain * orientation_error(R_d, rotation)
        return np.concatenate([linear, angular], axis=-1)[:, self._rows]

    def rollout_costs(self, obs: Observation, eps: Array) -> Array:
        """S_k of the K rollouts of the plan perturbed by ``eps`` (K, N, n), from q(t)."""
        K, N, n = eps.shape
        robot, world, h = self.robot, obs.world, obs.h * self.steps_per_stage
        dynamic = self._kernel.dynamic and obs.dynamic
        stages = predicted_poses(obs, h, N) if dynamic else None
        Q = np.repeat(obs.q[None], K, axis=0)
        cost = np.zeros(K)
        span = self.influence_distance - self.safety_distance
        eye = np.eye(n)
        for j in range(N + 1):
            poses = None
            if dynamic:
                at = obs.body_poses if j == 0 else stages[j - 1]  # type: ignore[index]
                poses = np.repeat(np.asarray(at)[None], K, axis=0)
            geo = self._kernel(Q, poses)
            if self._pairs:
                d = geo.distance  # (K, pairs)
                cost += self.clearance_weight * (np.maximum(0.0, (self.influence_distance - d) / span) ** 2).sum(-1)
                cost += _COLLISION_COST * (d <= self.safety_distance).sum(-1)
            near = np.minimum(Q - robot.lower, robot.upper - Q)  # (K, n): to the nearer limit
            cost += self.limit_weight * (np.maximum(0.0, (self.joint_margin - near) / self.joint_margin) ** 2).sum(-1)
            if j == N:
                break
            t = min(obs.t + j * h, obs.t + obs.window)  # targets beyond the window: the window's last
            J = geo.task_jacobian if self._pose else geo.jacobian[:, self._rows]
            assert J is not None  # a pose task's kernel has its task rows
            v = self._task_velocity(obs, t, geo.hand, geo.rotation if self._pose else None)
            Jp = np.swapaxes(J, 1, 2) @ np.linalg.inv(J @ np.swapaxes(J, 1, 2) + _DAMPING2 * np.eye(J.shape[1]))
            null = eye - Jp @ J
            pull = self._plan[j] + eps[:, j]  # (K, n): the stage's null-space velocity
            cost += self.effort_weight * h * np.einsum("kn,kn->k", pull, pull)
            u = (Jp @ v[..., None])[..., 0] + (null @ pull[..., None])[..., 0]
            Q = np.clip(Q + h * np.clip(u, -self._vmax, self._vmax), robot.lower, robot.upper)
        if self.amsip_weight:
            end = amsip_from_distances(world, amsi(robot, Q), geo.distance, self.scenario.potential)
            now = amsip_from_distances(
                world, amsi(robot, obs.q), world.distances(obs.q).distance, self.scenario.potential
            )
            scale = max(float(now), float(end.max()))  # AMSIP is 0 where a link is inside a body
            if scale > 0:
                cost -= self.amsip_weight * end / scale
        return cost

    def step(self, obs: Observation) -> Command:
        K, N, n = self.samples, self.horizon, self._n
        eps = self.rng.normal(0.0, self.noise, (K, N, n))
        S = self.rollout_costs(obs, eps)
        excess = S - S.min()
        spread = float(np.median(excess))  # robust: a few colliding rollouts do not flatten the weights
        w = np.exp(-excess / (self.temperature * spread)) if spread > 0 else np.ones(K)
        w /= w.sum()
        self._plan += np.einsum("k,kjn->jn", w, eps)
        l = self._plan[0].copy()
        self._plan[:-1] = self._plan[1:].copy()  # the next period starts one stage on
        info = {"mppi_cost_min": float(S.min()), "mppi_effective_samples": float(1.0 / np.sum(w * w))}
        return Command(law=ResolvedRateLaw(obs, self.hand_gain, lambda t, q: l), info=info)
