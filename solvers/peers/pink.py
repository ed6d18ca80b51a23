"""The ``pink`` peer: pin-pink's differential IK on a pinocchio model of our robot and world.

The model is our URDF (``Robot.to_urdf``) read by pinocchio, the collision model our capsules and
bodies as coal (hpp-fcl) shapes with exactly our link-body pairs (:func:`pinocchio_models`). Each
period: ``FrameTask("hand")`` with the target and gain of :func:`~solvers.peers.shared.frame_target`,
pink's ``ConfigurationLimit`` and ``VelocityLimit`` (our speed limits, given explicitly), and a
``SelfCollisionBarrier`` over the world pairs (docs/resolvers.md, "Peers").
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redopt.geometry import World
from redopt.resolver import Observation, setting
from redopt.scenario import Scenario
from redopt.urdf import HAND_LINK, link_capsules
from solvers.peers.shared import QPPeer, frame_target

__all__ = ["Pink", "PinocchioModels", "pinocchio_models", "coal_capsule", "segment_placement"]

Array = NDArray[np.float64]

INACTIVE_BOUND = 1e9
"""[m] barrier value that stands for "no row" beyond the influence distance (finite for the backends)."""


def segment_placement(a: Array, b: Array) -> tuple[Array, Array, float]:
    """Rotation (3, 3) and centre (3,) of a capsule whose z axis runs from a to b [m], and its length [m]."""
    axis = np.asarray(b, float) - np.asarray(a, float)
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z]), (np.asarray(a, float) + np.asarray(b, float)) / 2, length


def coal_capsule(radius: float, length: float) -> Any:
    """A coal capsule of ``radius`` and segment ``length`` [m] along its z axis (a sphere if length is 0)."""
    import coal

    return coal.Capsule(radius, length) if length > 1e-12 else coal.Sphere(radius)


@dataclass(frozen=True)
class PinocchioModels:
    """Our robot and world in pinocchio.

    Attributes:
        model: ``pin.Model`` of the exported URDF (joints in our order).
        collision_model: ``pin.GeometryModel``: one coal capsule per link (named as the link), one
            shape per body (named as the body), collision pairs exactly ``world.pairs`` in order.
        hand: The hand frame's name (the URDF's hand link).
    """

    model: Any
    collision_model: Any
    hand: str = HAND_LINK


def pinocchio_models(world: World) -> PinocchioModels:
    """Build the pinocchio model and collision model of ``world`` (its robot, capsules and bodies)."""
    import pinocchio as pin

    robot = world.robot
    with tempfile.TemporaryDirectory() as folder:
        model = pin.buildModelFromUrdf(str(robot.to_urdf(Path(folder) / "arm.urdf")))
    if model.nq != robot.dof:
        raise RuntimeError(
            f"pink peer: pinocchio read {model.nq} joints from the URDF of {robot.name}, not {robot.dof}"
        )
    geometry = pin.GeometryModel()
    for link, a, b in link_capsules(robot):
        frame = model.getFrameId(f"link{link.end}")
        R, centre, length = segment_placement(a, b)
        placement = model.frames[frame].placement * pin.SE3(R, centre)
        shape = coal_capsule(link.radius, length)
        geometry.addGeometryObject(
            pin.GeometryObject(link.name, model.frames[frame].parentJoint, frame, placement, shape)
        )
    for body in world.bodies:
        placement = pin.SE3(np.asarray(body.rotation, float), np.asarray(body.position, float))
        geometry.addGeometryObject(pin.GeometryObject(body.name, 0, 0, placement, body.shape.coal_geometry()))
    for li, bi in world.pairs:
        first, second = geometry.getGeometryId(robot.links[li].name), geometry.getGeometryId(world.bodies[bi].name)
        geometry.addCollisionPair(pin.CollisionPair(first, second))
    return PinocchioModels(model, geometry)


class Pink(QPPeer):
    """pin-pink's differential IK (FrameTask, configuration and velocity limits, a collision barrier)
    on pinocchio, with our task, limits, capsules and bodies."""

    name = "pink"
    geometry = "coal"
    requires = ("pink", "pinocchio", "coal")

    limit_gain: float = setting(
        "pink's config_limit_gain: dq <= gain (q_max - q) per step (pink's default)",
        default=0.5,
        low=0.0,
        high=1.0,
        low_open=True,
    )
    safe_displacement_gain: float = setting(
        "pink's barrier safe_displacement_gain r: adds r / |J_h|^2 |dq|^2 to the cost (pink's default 1; "
        "0 leaves it out, as our qp has no such term)",
        default=0.0,
        low=0.0,
        high=1e6,
    )

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        import pink
        import pinocchio as pin
        from pink.barriers import SelfCollisionBarrier
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask

        self._pin, self._pink = pin, pink
        models = pinocchio_models(scenario.world)
        self.models = models
        model = models.model
        collision = self.uses_collisions
        self.configuration = pink.Configuration(
            model,
            model.createData(),
            np.asarray(scenario.q0, dtype=float),
            collision_model=models.collision_model if collision else None,
        )
        self.task = FrameTask(
            models.hand,
            position_cost=1.0,
            orientation_cost=1.0 if self._task == "pose" else 0.0,
            gain=self._kp * scenario.h,
        )
        self.limits = [
            ConfigurationLimit(model, config_limit_gain=self.limit_gain),
            VelocityLimit(model, velocity_limit=np.asarray(scenario.robot.velocity_limit, dtype=float)),
        ]
        self.barriers: list[Any] = []
        if collision:
            span = self.influence_distance - self.safety_distance
            barrier = SelfCollisionBarrier(
                n_collision_pairs=len(scenario.world.pairs),
                gain=self.collision_gain / span,
                safe_displacement_gain=self.safe_displacement_gain,
                d_min=self.safety_distance,
            )
            # our damper: a row only within d_i, and never asking more than xi away from a body
            barrier.gain_function = lambda x: max(x, -span) if x < span else INACTIVE_BOUND
            self.barriers.append(barrier)

    def solve(self, obs: Observation) -> tuple[Array | None, int]:
        pin, pink = self._pin, self._pink
        conf = self.configuration
        if obs.dynamic and obs.body_poses is not None:  # a dynamic scene: the bodies where they are seen at t
            objects = self.models.collision_model.geometryObjects
            for body, pose in zip(obs.world.bodies, obs.body_poses, strict=True):
                objects[self.models.collision_model.getGeometryId(body.name)].placement = pin.SE3(
                    np.array(pose[:, :3]), np.array(pose[:, 3])
                )
        conf.update(np.asarray(obs.q, dtype=float))
        hand = conf.get_transform_frame_to_world(self.models.hand)
        target = frame_target(obs, self._kp, hand.rotation)
        self.task.set_target(pin.SE3(target.rotation, target.position))
        active = 0
        if self.barriers:
            d = [r.min_distance for r in conf.collision_data.distanceResults]
            active = int(np.count_nonzero(np.asarray(d) < self.influence_distance))
        try:
            qdot = pink.solve_ik(
                conf,
                [self.task],
                obs.h,
                solver=self.backend,
                damping=self.damping,
                limits=self.limits,
                barriers=self.barriers or None,
                safety_break=False,
            )
        except pink.exceptions.NoSolutionFound:
            return None, active
        return np.asarray(qdot, dtype=float), active
