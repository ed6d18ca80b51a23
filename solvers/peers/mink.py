"""The ``mink`` peer: mink's differential IK on a MuJoCo model of our robot and world.

The model is our URDF (``Robot.to_urdf``) read by ``mujoco.MjSpec`` with its geometry replaced by
our capsules (native MuJoCo capsules) and our bodies added as static (mocap) bodies
(:func:`mujoco_model`). Each period: ``FrameTask("hand")`` with the target and gain of
:func:`~solvers.peers.shared.frame_target`, mink's ``ConfigurationLimit``, ``VelocityLimit`` (our
speed limits: a URDF's velocity limits do not reach MuJoCo) and ``CollisionAvoidanceLimit`` over
exactly our link-body pairs (docs/resolvers.md, "Peers").
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redopt.geometry import World
from redopt.resolver import Observation, setting
from redopt.scenario import Scenario
from redopt.urdf import HAND_LINK, link_capsules
from solvers.peers.shared import QPPeer, frame_target

__all__ = ["Mink", "mujoco_model", "collision_gain"]

Array = NDArray[np.float64]


def collision_gain(xi: float, influence: float, safety: float, h: float) -> float:
    """mink's ``CollisionAvoidanceLimit`` gain that gives our damper's bound.

    mink bounds the displacement: -n^T J dq <= gain (d - d_min) / dt. Ours bounds the speed:
    -n^T J q_dot <= xi (d - d_s) / (d_i - d_s). With dq = q_dot h and dt = h: gain = xi h^2 / (d_i - d_s).
    """
    return xi * h * h / (influence - safety)


def mujoco_model(world: World) -> Any:
    """The ``mujoco.MjModel`` of ``world``: joints, limits and frames from our URDF, one capsule geom
    per link (named as the link, on body ``link<end>``), one mocap body and geom per body (named
    as the body), the hand as body ``hand``."""
    import mujoco

    robot = world.robot
    with tempfile.TemporaryDirectory() as folder:
        spec = mujoco.MjSpec.from_file(str(robot.to_urdf(Path(folder) / "arm.urdf")))
    spec.compiler.degree = False  # the URDF's angles are radians; degrees would shrink the limits 57x
    spec.compiler.fusestatic = False  # keep link0 and the hand as bodies of their own
    for geom in list(spec.geoms):
        spec.delete(geom)
    bodies = {b.name: b for b in spec.bodies}
    for link, a, b in link_capsules(robot):
        size = [link.radius, 0.0, 0.0]
        if np.linalg.norm(b - a) > 1e-12:
            bodies[f"link{link.end}"].add_geom(
                name=link.name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=size, fromto=np.r_[a, b]
            )
        else:
            bodies[f"link{link.end}"].add_geom(name=link.name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=size, pos=a)
    for body in world.bodies:
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(body.rotation, float).ravel())
        # mocap: static, but not welded to the world, whose geoms mink pairs with no child of the base
        holder = spec.worldbody.add_body(name=body.name, mocap=True, pos=body.position, quat=quat)
        kw = body.shape.mujoco_geom()
        if "mesh" in kw:
            spec.add_mesh(name=body.name, uservert=kw.pop("mesh"))
            kw["meshname"] = body.name
        holder.add_geom(name=body.name, **kw)
    model = spec.compile()
    if model.nq != robot.dof or model.body(HAND_LINK).id < 0:
        raise RuntimeError(f"mink peer: MuJoCo read {model.nq} joints from the URDF of {robot.name}, not {robot.dof}")
    return model


class Mink(QPPeer):
    """mink's differential IK (FrameTask, configuration, velocity and collision-avoidance limits) on
    MuJoCo, with our task, limits, capsules and bodies."""

    name = "mink"
    geometry = "mujoco"
    requires = ("mink", "mujoco")

    limit_gain: float = setting(
        "mink's ConfigurationLimit gain: dq <= gain (q_max - q) per step (mink's default)",
        default=0.95,
        low=0.0,
        high=1.0,
        low_open=True,
    )

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        import mink

        self._mink = mink
        robot, world = scenario.robot, scenario.world
        self.model = model = mujoco_model(world)
        self.configuration = mink.Configuration(model, np.asarray(scenario.q0, dtype=float))
        self.task = mink.FrameTask(
            HAND_LINK,
            "body",
            position_cost=1.0,
            orientation_cost=1.0 if self._task == "pose" else 0.0,
            gain=self._kp * scenario.h,
        )
        joints = [model.joint(model.dof_jntid[k]).name for k in range(model.nv)]
        self.limits: list[Any] = [
            mink.ConfigurationLimit(model, gain=self.limit_gain),
            mink.VelocityLimit(model, dict(zip(joints, robot.velocity_limit.tolist(), strict=True))),
        ]
        self._pairs = 0
        if self.uses_collisions:
            pairs = [([robot.links[li].name], [world.bodies[bi].name]) for li, bi in world.pairs]
            limit = mink.CollisionAvoidanceLimit(
                model,
                pairs,
                gain=collision_gain(self.collision_gain, self.influence_distance, self.safety_distance, scenario.h),
                minimum_distance_from_collisions=self.safety_distance,
                collision_detection_distance=self.influence_distance,
            )
            if len(limit.geom_id_pairs) != len(pairs):
                raise RuntimeError(f"mink peer: mink kept {len(limit.geom_id_pairs)} of the {len(pairs)} pairs")
            self.limits.append(limit)
            self._pairs = len(pairs)

    def solve(self, obs: Observation) -> tuple[Array | None, int]:
        import qpsolvers

        mink = self._mink
        conf = self.configuration
        if obs.dynamic and obs.body_poses is not None:  # a dynamic scene: the mocap bodies where they are seen at t
            import mujoco

            for body, pose in zip(obs.world.bodies, obs.body_poses, strict=True):
                mocap = int(self.model.body(body.name).mocapid[0])
                conf.data.mocap_pos[mocap] = pose[:, 3]
                mujoco.mju_mat2Quat(conf.data.mocap_quat[mocap], np.ascontiguousarray(pose[:, :3]).ravel())
        conf.update(np.asarray(obs.q, dtype=float))
        hand = conf.get_transform_frame_to_world(HAND_LINK, "body")
        target = frame_target(obs, self._kp, hand.rotation().as_matrix())
        self.task.set_target(
            mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rotation), target.position)
        )
        # mink.solve_ik, unrolled to count the active collision rows (the last ones, finite bounds)
        problem = mink.build_ik(conf, [self.task], obs.h, damping=self.damping, limits=self.limits)
        active = int(np.count_nonzero(np.isfinite(problem.h[len(problem.h) - self._pairs :]))) if self._pairs else 0
        result = qpsolvers.solve_problem(problem, solver=self.backend)
        if not result.found or result.x is None:
            return None, active
        return np.asarray(result.x, dtype=float) / obs.h, active
