"""The ``drake`` peer: pydrake's ``DoDifferentialInverseKinematics`` on a MultibodyPlant of our robot.

The plant is our URDF (``Robot.to_urdf``) parsed by drake, its base link welded to the world
(:func:`drake_plant`). Each period drake gets our task velocity itself as the desired spatial
velocity of the hand, V = (omega_d + Kp e_R, dr_d + Kp (r_d - r)) in world axes (only the linear
part counts for a position task: end-effector velocity flags (0, 0, 0, 1, 1, 1)), our joint
position and speed limits and time step h, no joint centering. It solves

    max alpha, min |P (v - 0)|^2   s.t.  J v = alpha V, 0 <= alpha <= 1, limits on q + h v and v

(P a basis of J's null space): with no limit active, v = J^+ V, our pinv law. It has no collision
rows (its collision constraint belongs to ``DifferentialInverseKinematicsSystem``, a systems
diagram with a SceneGraph), so it is a tracking-and-limits peer (docs/resolvers.md, "Peers").
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redopt.orientation import orientation_error
from redopt.resolver import Observation
from redopt.robot import Robot
from redopt.scenario import Scenario
from redopt.urdf import HAND_LINK
from solvers.peers.shared import Peer

__all__ = ["Drake", "DrakePlant", "drake_plant"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DrakePlant:
    """Our robot in drake.

    Attributes:
        plant: The finalised ``MultibodyPlant`` (positions in our joint order).
        context: A context of it.
        hand: The hand frame (the URDF's hand link).
    """

    plant: Any
    context: Any
    hand: Any


def drake_plant(robot: Robot) -> DrakePlant:
    """Parse the URDF of ``robot`` into a MultibodyPlant with link0 welded to the world."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    with tempfile.TemporaryDirectory() as folder:
        Parser(plant).AddModels(robot.to_urdf(Path(folder) / "arm.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("link0"))
    plant.Finalize()
    if plant.num_positions() != robot.dof:
        raise RuntimeError(f"drake peer: drake read {plant.num_positions()} joints of {robot.name}, not {robot.dof}")
    return DrakePlant(plant, plant.CreateDefaultContext(), plant.GetFrameByName(HAND_LINK))


class Drake(Peer):
    """pydrake's DoDifferentialInverseKinematics (direction-preserving velocity scaling, joint and
    speed limits; no collision rows) with our task velocity and limits."""

    name = "drake"
    requires = ("pydrake",)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsParameters

        robot = scenario.robot
        n = robot.dof
        self.drake = drake_plant(robot)
        params: Any = DifferentialInverseKinematicsParameters(n, n)  # (pydrake's stubs want float64 arrays)
        params.set_time_step(scenario.h)
        params.set_joint_position_limits((np.asarray(robot.lower, float), np.asarray(robot.upper, float)))
        vmax = np.asarray(robot.velocity_limit, float)
        params.set_joint_velocity_limits((-vmax, vmax))
        params.set_joint_centering_gain(np.zeros((n, n)))
        params.set_nominal_joint_position(np.asarray(scenario.q0, float))
        flags = np.ones(6, dtype=bool) if self._task == "pose" else np.r_[np.zeros(3, bool), np.ones(3, bool)]
        params.set_end_effector_velocity_flag(flags)
        self.params = params
        self._zero = np.zeros(n)

    def solve(self, obs: Observation) -> tuple[Array | None, int]:
        from pydrake.multibody.inverse_kinematics import DoDifferentialInverseKinematics

        d = self.drake
        d.plant.SetPositionsAndVelocities(d.context, np.r_[obs.q, self._zero])
        X = d.plant.CalcRelativeTransform(d.context, d.plant.world_frame(), d.hand)
        linear = obs.target_velocity + self._kp * (obs.target - X.translation())
        angular = np.zeros(3)
        if obs.target_rotation is not None and obs.target_angular_velocity is not None:
            R = X.rotation().matrix()
            angular = obs.target_angular_velocity + self._kp * orientation_error(obs.target_rotation, R)
        result = DoDifferentialInverseKinematics(d.plant, d.context, np.r_[angular, linear], d.hand, self.params)
        v = result.joint_velocities
        return (None if v is None else np.asarray(v, dtype=float).ravel()), 0
