"""Damped least squares (Wampler 1986; Nakamura and Hanafusa 1986), held over the period:
q_dot = J^T (J J^T + lambda^2 I)^-1 (r_dot_d + Kp (r_d - r)), J the hand Jacobian's task rows."""

from __future__ import annotations

import numpy as np

from redopt import Command, Observation, Resolver, Scenario
from redopt.geometry import hand_kernel
from redopt.resolver import KP_SETTING, setting


class DLS(Resolver):
    """Damped least squares with a constant damping; no redundancy term."""

    name = "dls"
    stochastic = False  # no random draws: one run stands for every seed of an unperturbed scene
    geometry = ""  # no distances in step

    damping: float = setting("Damping factor lambda", default=0.05, unit="m/rad", low=0.0, high=1.0)
    kp: float | None = KP_SETTING  # the hand gain [1/s]; none: the scenario's

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)  # stores scenario, robot, rng
        self.kinematics = hand_kernel(scenario.robot)  # compiled q -> (hand, J), built once per robot
        self.rows = list(scenario.robot.task_rows)
        self.damped = self.damping**2 * np.eye(len(self.rows))

    def step(self, obs: Observation) -> Command:
        hand, J = self.kinematics(obs.q)  # its buffers: overwritten by the next call
        J = J[self.rows]
        task = (obs.target_velocity + self.hand_gain * (obs.target - hand))[self.rows]
        qdot = J.T @ np.linalg.solve(J @ J.T + self.damped, task)
        return Command(qdot=qdot, info={"task_error": float(np.linalg.norm(J @ qdot - task))})
