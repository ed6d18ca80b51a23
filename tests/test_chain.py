"""The general joint chain: DH equivalence, any axis, prismatic joints, the CasADi twin, capsules
in link frames. Independent truths: a product of 4x4 matrices written out per joint, finite
differences, the numpy / CasADi twins."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import fd_jacobian
from scipy.spatial.transform import Rotation

import redopt
from redopt import symbolic
from redopt.chain import Chain, rpy_matrix, transform
from redopt.dh import DHTable


def _oblique_chain() -> Chain:
    """Five joints: about x, about -y, an oblique axis, a prismatic slide, about z; rotated origins."""
    origins = [
        transform((0.0, 0.0, 0.2), (0.1, -0.2, 0.3)),
        transform((0.0, 0.1, 0.3), (0.5, 0.0, 0.0)),
        transform((0.25, 0.0, 0.0), (0.0, 0.4, -0.2)),
        transform((0.0, 0.0, 0.2), (-0.3, 0.2, 0.1)),
        transform((0.1, -0.05, 0.1), (0.0, 0.0, 0.7)),
    ]
    axes = [(1, 0, 0), (0, -1, 0), (1, 2, -2), (0, 0, 1), (0, 0, 1)]
    kinds = ["revolute", "revolute", "revolute", "prismatic", "revolute"]
    return Chain.from_joints(origins, axes, kinds, tip=transform((0.0, 0.0, 0.12), (0.2, 0.0, 0.0)))


@pytest.fixture(scope="module")
def oblique() -> redopt.Robot:
    return redopt.Robot(
        "oblique", _oblique_chain(), [-2, -2, -2, -0.1, -2], [2, 2, 2, 0.3, 2], [1] * 5, link_radii=None,
        capsules=[
            redopt.LinkCapsule("base", 0, (0, 0, 0), (0, 0, 0.2), 0.05),
            redopt.LinkCapsule("upper", 2, (0, 0, 0), (0.25, 0, 0), 0.04),
            redopt.LinkCapsule("slide", 4, (0, 0, -0.1), (0.1, -0.05, 0.1), 0.03),
            redopt.LinkCapsule("tool", 5, (0, 0, 0), (0, 0, 0.12), 0.02),
        ],
    )  # fmt: skip


def _by_hand(chain: Chain, q: np.ndarray) -> np.ndarray:
    """The hand transform as the URDF reads: origin_1 M_1 origin_2 M_2 ... origin_n M_n tip."""
    origins, tip = chain.joint_origins()
    T = np.eye(4)
    for k, (O, a) in enumerate(zip(origins, chain.axes, strict=True)):
        M = np.eye(4)
        if chain.prismatic[k]:
            M[:3, 3] = a * q[k]
        else:
            M[:3, :3] = Rotation.from_rotvec(a * q[k]).as_matrix()
        T = T @ O @ M
    return T @ tip


def _pose_fd(robot: redopt.Robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the hand pose: linear rows from positions, angular from the rotation log."""
    cols = []
    for j in range(robot.dof):
        e = np.zeros(robot.dof)
        e[j] = h
        Tp, Tm = robot.hand_pose(q + e), robot.hand_pose(q - e)
        w = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
        cols.append(np.concatenate(((Tp[:3, 3] - Tm[:3, 3]) / (2 * h), w)))
    return np.stack(cols, axis=-1)


def test_dh_chain_is_the_dh_product(rng):
    dh = DHTable(d=(0.3, 0.0, 0.4), a=(0.1, 0.2, 0.0), alpha=(0.5, -1.0, 0.3), offset=(0.1, 0.0, -0.2))
    chain = Chain.from_dh(dh)
    q = rng.uniform(-2, 2, 3)
    T = np.eye(4)
    for k in range(3):
        th = q[k] + dh.offset[k]
        Rz = np.eye(4)
        Rz[:2, :2] = [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
        T = T @ Rz @ transform((0, 0, dh.d[k])) @ transform((dh.a[k], 0, 0)) @ transform(rpy=(dh.alpha[k], 0, 0))
    np.testing.assert_allclose(chain.frames(q)[-1], T, atol=1e-14)
    np.testing.assert_allclose(_by_hand(chain, q), T, atol=1e-14)  # the URDF form of a DH chain


def test_general_chain_matches_the_urdf_product(oblique, rng):
    for q in oblique.random_configurations(rng, 5):
        np.testing.assert_allclose(oblique.hand_pose(q), _by_hand(oblique.chain, q), atol=1e-14)


@pytest.mark.parametrize("name", ["oblique", "pa10", "panda", "iiwa14"])
def test_pose_jacobian_matches_finite_differences(name, oblique, rng):
    robot = oblique if name == "oblique" else redopt.load_robot(name)
    for q in robot.random_configurations(rng, 4):
        np.testing.assert_allclose(robot.hand_jacobian(q, rows="pose"), _pose_fd(robot, q), atol=1e-8)
        np.testing.assert_allclose(robot.point_jacobians(q), fd_jacobian(robot.point_positions, q), atol=1e-8)


def test_prismatic_column_is_the_world_axis(oblique, rng):
    q = oblique.random_configurations(rng, ())
    T = oblique.fk(q)
    J = oblique.hand_jacobian(q, rows="pose")
    axis = T[3, :3, :3] @ oblique.chain.axes[3]  # joint 4 slides along its axis in frame 3
    np.testing.assert_allclose(J[:3, 3], axis, atol=1e-14)
    np.testing.assert_array_equal(J[3:, 3], 0.0)


def test_symbolic_twin_matches_numpy(oblique, rng):
    for robot in (oblique, redopt.panda(), redopt.pa10().with_task("pose")):
        qs = ca.SX.sym("q", robot.dof)
        T = symbolic.frames(robot, qs)
        f = ca.Function("f", [qs], [ca.vertcat(*[ca.vec(Tk) for Tk in T]), symbolic.task_jacobian(robot, qs)])
        for q in robot.random_configurations(rng, 3):
            frames, J = (np.asarray(x) for x in f(q))
            np.testing.assert_allclose(frames.reshape(-1, 4, 4).transpose(0, 2, 1), robot.fk(q), atol=1e-13)
            np.testing.assert_allclose(J, robot.task_jacobian(q), atol=1e-13)


def test_capsules_in_link_frames_follow_their_link(oblique, rng):
    """A capsule of link k moves with the URDF frame of link k: F_k C_k^-1 (by hand product)."""
    q = oblique.random_configurations(rng, ())
    ends = oblique.link_ends(oblique.fk(q))
    origins, _ = oblique.chain.joint_origins()
    T = np.eye(4)
    link_frames = [T]
    for k, O in enumerate(origins):
        M = np.eye(4)
        a = oblique.chain.axes[k]
        if oblique.chain.prismatic[k]:
            M[:3, 3] = a * q[k]
        else:
            M[:3, :3] = Rotation.from_rotvec(a * q[k]).as_matrix()
        T = T @ O @ M
        link_frames.append(T)
    slide = link_frames[4] @ np.array([0.1, -0.05, 0.1, 1.0])
    np.testing.assert_allclose(ends[2, 1], slide[:3], atol=1e-14)
    assert oblique.links[0].fixed and not oblique.links[1].fixed
    assert [l.is_hand for l in oblique.links] == [False, False, False, True]


def test_dh_robots_keep_segment_links():
    pa10 = redopt.pa10()
    assert [(l.start, l.end) for l in pa10.links] == [(0, 1), (2, 3), (4, 5), (6, 7)]
    assert all(l.points == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for l in pa10.links)


def test_pose_task_drops_points_the_self_motion_cannot_move():
    panda = redopt.panda()
    assert panda.point_names == ("shoulder", "elbow", "forearm", "wrist")
    pose = panda.with_task("pose")
    # with the hand pose held the wrist (joint 7's origin, on the hand's last axis) cannot move
    assert pose.point_names == ("shoulder", "elbow", "forearm") and pose.ranks.tolist() == [1, 1, 1]
    assert pose.task_dim == 6 and pose.with_task("position").task_rows == (0, 1, 2)
    assert redopt.planar(3).with_task("pose").task_rows == (0, 1, 5)


def test_presets_at_known_poses():
    ready = np.deg2rad([0, -45, 0, -135, 0, 90, 45])
    T = redopt.panda().hand_pose(ready)  # Franka's ready pose: flange at (0.307, 0, 0.590), pointing down
    np.testing.assert_allclose(T[:3, 3] - 0.1034 * T[:3, 2], [0.307, 0.0, 0.590], atol=5e-4)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(redopt.iiwa14().hand_position(np.zeros(7)), [0, 0, 1.306], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(origins=[np.eye(4)], axes=[(0, 0, 0)]), r"axes\[0\]"),
        (dict(origins=[np.eye(4)], axes=[(0, 0, 1)], kinds=["ball"]), r"kinds\[0\]: expected one of revolute"),
        (dict(origins=[np.diag([2.0, 1, 1, 1])], axes=[(0, 0, 1)]), r"base: expected a rigid transform"),
        (dict(origins=[], axes=[]), r"at least one moving joint"),
    ],
)
def test_bad_chains(kwargs, match):
    with pytest.raises(redopt.RedoptError, match=match):
        Chain.from_joints(**kwargs)


def test_rpy_is_urdf_convention():
    r, p, y = 0.3, -0.4, 1.1
    np.testing.assert_allclose(rpy_matrix((r, p, y)), Rotation.from_euler("xyz", [r, p, y]).as_matrix(), atol=1e-15)
