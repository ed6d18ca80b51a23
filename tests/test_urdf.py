"""URDF import and export (redopt.urdf) against independent libraries: pinocchio, adam-robotics
(CasADi) and MuJoCo load the files we write and the files we read, and their forward kinematics and
world-aligned hand Jacobians agree with ours to 1e-10; the round trip write -> load reproduces every
preset; the third-party Panda URDF of example-robot-data gives the Panda preset's hand and capsules.
Each library is optional: its tests skip without it.

Hostile inputs on the robot surfaces of a scenario: ``robot = { urdf = ..., tip = ... }`` (the
file, its XML, its chain, its meshes), ``task`` and the path's ``orientation_rpy_deg`` /
``orientation_s``. Every refusal is one line on stderr naming the file and the field, exit status
2, nothing written. The arms are made up here: 3 joints, cylinders, a few hundred bytes."""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import time
import warnings
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import redopt
from redopt import chain, urdf
from redopt.chain import rpy_matrix
from redopt.cli import main
from redopt.errors import ConfigError
from redopt.presets import iiwa14, load_robot, pa10, panda, planar
from redopt.urdf import HAND_LINK, fit_capsule, load_urdf, matrix_rpy, write_urdf

DATA = Path(__file__).parent / "data"

SKEW = DATA / "skew_arm" / "urdf" / "skew_arm.urdf"

ROOT = Path(__file__).resolve().parents[1]

PRESETS = {"pa10": pa10, "panda": panda, "iiwa14": iiwa14, "planar3": lambda: planar(3)}

TOL = 1e-10

SAMPLES = 20


def _configs(robot, count=SAMPLES, seed=7):
    return robot.random_configurations(np.random.default_rng(seed), count)


def _link_frames(robot, T):
    """URDF link frames 1..n (link k = frame k C_k^-1) from the chain's frames T (..., n+1, 4, 4)."""
    return T[..., 1:, :, :] @ np.linalg.inv(robot.chain.after)


def _erd_panda(name):
    """A Panda URDF file of example-robot-data (its share folder inside pip's cmeel prefix)."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    path = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots/panda_description/urdf"))) / name
    if not path.is_file():
        pytest.skip(f"example-robot-data has no {name}")
    return path


# -- pinocchio ------------------------------------------------------------------------------------
class Pinocchio:
    """pinocchio's kinematics of a URDF file, for our joints (by name) and a frame."""

    def __init__(self, path, joint_names, frame):
        self.pin = pin = pytest.importorskip("pinocchio")
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        self.joints = [self.model.joints[self.model.getJointId(n)] for n in joint_names]
        assert all(j.idx_q >= 0 for j in self.joints), "a joint pinocchio does not know"
        self.cols = [j.idx_v for j in self.joints]
        self.frame = self.model.getFrameId(frame)
        assert self.frame < self.model.nframes, f"pinocchio has no frame {frame}"

    def config(self, q):
        x = self.pin.neutral(self.model)
        for j, value in zip(self.joints, q, strict=True):
            if j.nq == 2:  # a continuous joint: (cos, sin)
                x[j.idx_q : j.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                x[j.idx_q] = value
        return x

    def __call__(self, q):
        """Frame pose (4, 4), its LOCAL_WORLD_ALIGNED Jacobian (6, n) and the joints' placements."""
        pin, model, data = self.pin, self.model, self.data
        x = self.config(q)
        pin.forwardKinematics(model, data, x)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, x)
        J = pin.getFrameJacobian(model, data, self.frame, pin.LOCAL_WORLD_ALIGNED)[:, self.cols]
        joints = np.array([data.oMi[j.id].homogeneous for j in self.joints])
        return data.oMf[self.frame].homogeneous.copy(), np.array(J), joints


def _compare_pinocchio(robot, path, frame, joint_links=True):
    ref = Pinocchio(path, robot.chain.joint_names, frame)
    worst = {"pose": 0.0, "jacobian": 0.0, "links": 0.0}
    for q in _configs(robot):
        T_ref, J_ref, links_ref = ref(q)
        T = robot.fk(q)
        worst["pose"] = max(worst["pose"], float(np.abs(T[-1] - T_ref).max()))
        worst["jacobian"] = max(worst["jacobian"], float(np.abs(robot.hand_jacobian(q, rows="pose") - J_ref).max()))
        if joint_links:
            worst["links"] = max(worst["links"], float(np.abs(_link_frames(robot, T) - links_ref).max()))
    assert max(worst.values()) < TOL, worst
    return worst


@pytest.mark.parametrize("preset", PRESETS)
def test_exported_presets_match_pinocchio(preset, tmp_path):
    robot = PRESETS[preset]()
    path = write_urdf(robot, tmp_path / f"{preset}.urdf")
    _compare_pinocchio(robot, path, HAND_LINK)


@pytest.mark.parametrize("preset", PRESETS)
def test_round_trip_reproduces_every_preset(preset, tmp_path):
    robot = PRESETS[preset]()
    back = load_urdf(robot.to_urdf(tmp_path / "arm.urdf"), tip=HAND_LINK)
    assert back.dof == robot.dof and back.name == robot.name
    assert back.chain.joint_names == robot.chain.joint_names
    np.testing.assert_array_equal(back.chain.prismatic, robot.chain.prismatic)
    for field in ("lower", "upper", "velocity_limit"):
        np.testing.assert_array_equal(getattr(back, field), getattr(robot, field))
    q = _configs(robot)
    T, T_back = robot.fk(q), back.fk(q)
    assert np.abs(T[..., :3, 3] - T_back[..., :3, 3]).max() < 1e-12  # every frame's origin
    assert np.abs(T[..., -1, :, :] - T_back[..., -1, :, :]).max() < 1e-12  # the hand pose
    assert [l.radius for l in back.links] == [l.radius for l in robot.links]
    assert [l.name for l in back.links] == [l.name for l in robot.links]
    assert [(l.fixed, l.is_hand) for l in back.links] == [(l.fixed, l.is_hand) for l in robot.links]
    assert np.abs(robot.link_ends(T) - back.link_ends(T_back)).max() < 1e-12


@pytest.mark.parametrize("preset", PRESETS)
def test_exported_presets_match_adam(preset, tmp_path):
    """adam 0.5 for revolute arms only: it rotates by |axis| q about an axis that is not unit, and
    slides a prismatic joint in its parent's axes (before the joint origin's rotation)."""
    pytest.importorskip("liecasadi")
    adam = pytest.importorskip("adam.casadi")
    robot = PRESETS[preset]()
    path = write_urdf(robot, tmp_path / "arm.urdf")
    kd = adam.KinDynComputations(str(path), list(robot.chain.joint_names))
    fk, jac = kd.forward_kinematics_fun(HAND_LINK), kd.jacobian_fun(HAND_LINK)
    worst = [0.0, 0.0]
    for q in _configs(robot):
        T = np.array(fk(np.eye(4), q))
        J = np.array(jac(np.eye(4), q))[:, 6:]  # mixed representation: world-aligned at the frame
        worst[0] = max(worst[0], float(np.abs(robot.hand_pose(q) - T).max()))
        worst[1] = max(worst[1], float(np.abs(robot.hand_jacobian(q, rows="pose") - J).max()))
    assert max(worst) < TOL, worst


@pytest.mark.parametrize("preset", ["panda", "pa10", "skew_arm"])
def test_mujoco_loads_the_exported_file(preset, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    robot = load_urdf(SKEW) if preset == "skew_arm" else PRESETS[preset]()
    path = write_urdf(robot, tmp_path / "arm.urdf")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    n = robot.dof
    assert model.njnt == n
    qadr = [model.joint(name).qposadr[0] for name in robot.chain.joint_names]
    last = model.body(f"link{n}").id  # MuJoCo fuses the fixed hand link into link n
    worst = [0.0, 0.0]
    for q in _configs(robot):
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        links = np.tile(np.eye(4), (n, 1, 1))
        for k in range(n):
            body = model.body(f"link{k + 1}").id
            links[k, :3, :3] = data.xmat[body].reshape(3, 3)
            links[k, :3, 3] = data.xpos[body]
        T = robot.fk(q)
        worst[0] = max(worst[0], float(np.abs(_link_frames(robot, T) - links).max()))
        hand = links[-1] @ robot.chain.after[-1]
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, jacr, hand[:3, 3], last)
        J = np.vstack([jacp, jacr])[:, [model.joint(name).dofadr[0] for name in robot.chain.joint_names]]
        worst[1] = max(worst[1], float(np.abs(robot.hand_jacobian(q, rows="pose") - J).max()))
    assert max(worst) < TOL, worst
    # every capsule became a cylinder with two end spheres, or a sphere
    geoms = sum(1 if np.allclose(*l.points) and l.start == l.end else 3 for l in robot.links)
    assert model.ngeom == geoms


# -- the hand-written arm -------------------------------------------------------------------------
def test_skew_arm_reads_as_written():
    robot = load_urdf(SKEW)  # one leaf: the tool
    assert robot.name == "skew_arm" and robot.dof == 6
    assert robot.chain.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    np.testing.assert_array_equal(robot.chain.prismatic, [False, False, True, False, False, False])
    np.testing.assert_allclose(robot.chain.axes[[1, 2, 3, 5]], [[1, 0, 0], [0, -1, 0], [0.48, 0.6, 0.64], [0, 0, 1]])
    np.testing.assert_allclose(robot.lower, [-2.5, -1.5, 0.0, -2.0, -np.pi, -3.0])
    np.testing.assert_allclose(robot.upper, [2.5, 1.5, 0.25, 2.0, np.pi, 3.0])  # j5 is continuous
    np.testing.assert_allclose(robot.velocity_limit, [1.5, 2.0, 0.5, 2.5, 3.0, 3.0])
    names = [l.name for l in robot.links]
    # link1's sphere lies in its cylinder's capsule; link2's does not; link3_ext and the tool hang
    # from link3 and link6 through fixed joints
    assert names == ["base", "link1", "link2_1", "link2_2", "link3", "link3_ext", "link4", "link5", "link6", "tool"]
    assert [l.start for l in robot.links] == [0, 1, 2, 2, 3, 3, 4, 5, 6, 6]
    radii = {l.name: l.radius for l in robot.links}
    assert radii["link2_2"] == 0.03 and np.allclose(*robot.links[3].points)  # a sphere: zero length
    assert radii["link4"] == pytest.approx(0.015)  # the mesh scaled by 0.5 across its axis


def test_skew_arm_matches_pinocchio_and_finite_differences():
    robot = load_urdf(SKEW)
    _compare_pinocchio(robot, SKEW, "tool")
    h = 1e-6
    for q in _configs(robot, 5):
        J = robot.hand_jacobian(q, rows="pose")
        fd = np.zeros_like(J)
        for j in range(robot.dof):
            e = np.zeros(robot.dof)
            e[j] = h
            plus, minus = robot.hand_pose(q + e), robot.hand_pose(q - e)
            fd[:3, j] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
            fd[3:, j] = _log(plus[:3, :3] @ minus[:3, :3].T) / (2 * h)
        assert np.abs(J - fd).max() < 1e-8


def _log(R):
    """The rotation vector of R (rotation angle below pi)."""
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    return w if angle < 1e-12 else w * angle / np.sin(angle)


def test_skew_arm_capsules_hold_their_geometry():
    robot = load_urdf(SKEW)
    T = robot.fk(np.zeros(robot.dof))
    by_name = dict(zip([l.name for l in robot.links], robot.link_ends(T), strict=True))
    radius = {l.name: l.radius for l in robot.links}
    world = T[0] @ np.linalg.inv(robot.chain.base)  # the root link (world) frame: identity
    np.testing.assert_allclose(world, np.eye(4), atol=1e-15)
    # the base box (0.2 x 0.16 x 0.1, turned 0.3 rad about z) in the world: base link = mount origin
    base = _pose((0.1, -0.2, 0.3), (0.1, -0.2, 0.3)) @ _pose((0, 0, 0.05), (0, 0, 0.3))
    corners = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.08, 0.08) for z in (-0.05, 0.05)])
    _assert_inside(corners @ base[:3, :3].T + base[:3, 3], by_name["base"], radius["base"])
    # the mesh: every scaled vertex of tool.obj in link4's capsule (link 4 frame = frame 4 C_4^-1)
    link4 = T[4] @ np.linalg.inv(robot.chain.after[3]) @ _pose((0, 0, 0.05), (0.1, 0, 0))
    v = np.array([[float(x) for x in line.split()[1:]] for line in _obj_lines()]) * [0.5, 0.5, 1.0]
    _assert_inside(v @ link4[:3, :3].T + link4[:3, 3], by_name["link4"], radius["link4"])


def _obj_lines():
    return [line for line in (DATA / "skew_arm" / "meshes" / "tool.obj").read_text().splitlines() if line[:2] == "v "]


def _pose(xyz, rpy):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rpy_matrix(rpy), xyz
    return T


def _assert_inside(points, ends, r, tol=1e-12):
    a, b = ends
    ab = b - a
    s = np.clip((points - a) @ ab / max(ab @ ab, 1e-300), 0, 1)
    d = np.linalg.norm(points - (a + s[:, None] * ab), axis=1)
    assert d.max() <= r + tol, (d.max(), r)


def test_skew_arm_round_trip(tmp_path):
    robot = load_urdf(SKEW)
    back = load_urdf(write_urdf(robot, tmp_path / "skew.urdf"), tip=HAND_LINK)
    q = _configs(robot)
    T, T_back = robot.fk(q), back.fk(q)
    assert np.abs(T[..., :3, 3] - T_back[..., :3, 3]).max() < 1e-12
    assert np.abs(T[..., -1, :, :] - T_back[..., -1, :, :]).max() < 1e-12
    assert np.abs(robot.link_ends(T) - back.link_ends(T_back)).max() < 1e-12
    assert [l.radius for l in back.links] == [l.radius for l in robot.links]
    _compare_pinocchio(back, tmp_path / "skew.urdf", HAND_LINK)


def test_box_capsule_is_smallest_and_fit_capsule_holds_points():
    from redopt.urdf import _box_capsule

    e, rho = 0.1, 0.05
    h, r = _box_capsule(e, rho)
    volume = lambda h: (np.hypot(e - h, rho) ** 2) * (2 * h + 4 * np.hypot(e - h, rho) / 3)  # noqa: E731
    assert all(volume(h) <= volume(x) + 1e-15 for x in np.linspace(0, e, 201))
    assert r == pytest.approx(np.hypot(e - h, rho))
    rng = np.random.default_rng(3)
    for scale in ([0.3, 0.05, 0.02], [0.05, 0.05, 0.05]):
        pts = rng.normal(size=(200, 3)) * scale @ _pose((0, 0, 0), rng.uniform(-3, 3, 3))[:3, :3] + [0.1, 0.2, 0.3]
        a, b, r = fit_capsule(pts)
        _assert_inside(pts, (a, b), r)


def test_matrix_rpy_inverts_rpy_matrix():
    rng = np.random.default_rng(4)
    rpys = [*rng.uniform(-3, 3, (50, 3)), (0.3, np.pi / 2, -0.2), (1.0, -np.pi / 2, 0.5), (0, 0, 0)]
    for rpy in rpys:
        R = rpy_matrix(rpy)
        assert np.abs(rpy_matrix(matrix_rpy(R)) - R).max() < 1e-15


# -- the third-party Panda ------------------------------------------------------------------------
def test_example_robot_data_panda_matches_pinocchio_and_the_preset():
    path = _erd_panda("panda.urdf")
    with pytest.warns(UserWarning, match="panda_leftfinger, panda_rightfinger"):
        robot = load_urdf(path, tip="panda_hand")
    _compare_pinocchio(robot, path, "panda_hand")
    preset = panda()
    for field in ("lower", "upper", "velocity_limit"):
        np.testing.assert_array_equal(getattr(robot, field), getattr(preset, field))
    with pytest.warns(UserWarning):
        tcp = load_urdf(path, tip="panda_hand_tcp")
    q = _configs(preset)
    assert np.abs(tcp.hand_pose(q) - preset.hand_pose(q)).max() < 1e-12  # the preset's hand is the TCP
    # panda_hand sits 0.1034 m before the TCP along the hand's z axis
    hand = robot.hand_pose(q)
    np.testing.assert_allclose(hand[..., :3, 3] + 0.1034 * hand[..., :3, 2], preset.hand_position(q), atol=1e-12)
    # one capsule fitted to each collision mesh (the links and the hand), radii 5 .. 12 cm
    assert [l.name for l in robot.links] == [f"panda_link{k}" for k in range(8)] + ["panda_hand"]
    assert all(0.04 < l.radius < 0.13 for l in robot.links)


def _visual_poses_agree_with_yourdfpy(robot, path, q_samples):
    """Each visual's world pose (its link frame from our chain, times its origin) equals yourdfpy's
    forward kinematics of its URDF link times the <visual> origin in the file."""
    import yourdfpy

    from redopt.viewer.scene import link_frames

    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    own = {link.name: [np.eye(4) if v.origin is None else v.origin for v in link.visuals] for link in urdf.robot.links}
    worst = 0.0
    for q in q_samples:
        urdf.update_cfg(dict(zip(robot.chain.joint_names, q, strict=True)))
        F = link_frames(robot, robot.fk(q))
        seen: dict[str, int] = {}
        for v in robot.visuals:
            i = seen[v.name] = seen.get(v.name, -1) + 1
            expected = urdf.get_transform(v.name) @ own[v.name][i]
            worst = max(worst, float(np.abs(F[v.link] @ np.asarray(v.origin) - expected).max()))
    assert worst < TOL, worst


def test_example_robot_data_panda_keeps_its_visual_meshes():
    path = _erd_panda("panda.urdf")
    with pytest.warns(UserWarning, match="panda_leftfinger"):  # the fingers: no capsules, no visuals
        robot = load_urdf(path, tip="panda_hand")
    names = [f"panda_link{k}" for k in range(8)] + ["panda_hand"]
    assert [v.name for v in robot.visuals] == names
    assert [v.link for v in robot.visuals] == [*range(8), 7]  # the hand hangs from link 7 (fixed joints)
    meshes = path.parents[1] / "meshes" / "visual"
    assert [Path(v.file) for v in robot.visuals] == [meshes / f"{n.removeprefix('panda_')}.dae" for n in names]
    assert all(Path(v.file).is_absolute() and Path(v.file).is_file() for v in robot.visuals)
    assert all(v.shape == "mesh" and v.scale == (1.0, 1.0, 1.0) for v in robot.visuals)
    hand = robot.visuals[-1]  # panda_link8 (0.107 m along link 7's z) and the hand's turn of -pi/4 about z
    np.testing.assert_allclose(np.asarray(hand.origin)[:3, 3], [0, 0, 0.107], atol=1e-12)
    np.testing.assert_allclose(np.asarray(hand.origin)[:3, :3], rpy_matrix([0, 0, -np.pi / 4]), atol=1e-12)
    _visual_poses_agree_with_yourdfpy(robot, path, _configs(robot, 5))
    assert robot.with_task("pose").visuals == robot.visuals
    for make in PRESETS.values():
        assert make().visuals == ()


def test_example_robot_data_collision_panda_gives_the_preset_capsules():
    path = _erd_panda("panda_collision.urdf")
    with pytest.warns(UserWarning):
        robot = load_urdf(path, tip="panda_hand_tcp")
    _compare_pinocchio(robot, path, "panda_hand_tcp")
    preset = panda()
    # the end spheres fall into their cylinders' capsules: one capsule per cylinder
    assert len(robot.links) == 11
    assert [round(l.radius, 3) for l in robot.links] == [0.09] * 6 + [0.055, 0.08, 0.07, 0.045, 0.05]
    # each preset capsule but the fingers' is one of the file's, at the same place
    q = _configs(preset, 5)
    ends, ends_preset = robot.link_ends(robot.fk(q)), preset.link_ends(preset.fk(q))
    for i, link in enumerate(preset.links):
        if link.name == "fingers":
            continue
        gaps = [
            min(np.abs(ends[:, j] - ends_preset[:, i]).max(), np.abs(ends[:, j, ::-1] - ends_preset[:, i]).max())
            for j in range(len(robot.links))
        ]
        j = int(np.argmin(gaps))
        assert gaps[j] < 1e-4 and robot.links[j].radius == link.radius, (link.name, gaps[j])


# -- visual meshes --------------------------------------------------------------------------------
MESH_ARM = DATA / "mesh_arm" / "urdf" / "mesh_arm.urdf"


def test_mesh_arm_keeps_its_visuals_by_path_scale_origin_and_colour():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_urdf(MESH_ARM)
    meshes = MESH_ARM.parents[1] / "meshes"
    got = [(v.name, v.link, v.shape, v.file, v.scale, v.size, v.color) for v in robot.visuals]
    assert got == [
        ("base", 0, "box", "", (1, 1, 1), (0.16, 0.16, 0.1), (0.25, 0.25, 0.3, 1.0)),  # a named material
        ("link1", 1, "mesh", str(meshes / "prism.obj"), (1, 1, 0.3), (), (0.95, 0.55, 0.1, 1.0)),  # package://
        ("link2", 2, "mesh", str(meshes / "prism.obj"), (1, 1, 0.3), (), None),  # ../meshes/prism.obj
        ("link3", 3, "mesh", str(meshes / "prism_blue.obj"), (0.8, 0.8, 0.25), (), None),
        ("link4", 4, "cylinder", "", (1, 1, 1), (0.03, 0.1), None),
        ("hand", 4, "sphere", "", (1, 1, 1), (0.035,), (0.9, 0.9, 0.9, 1.0)),  # a fixed link: on link 4
    ]
    hand = np.asarray(robot.visuals[-1].origin)  # hand_joint's origin, then the visual's
    from redopt.chain import transform

    np.testing.assert_allclose(hand, transform((0, 0, 0.1), (0.3, 0, 0)) @ transform((0, 0, 0.01), (0, 0, 0.5)))
    _visual_poses_agree_with_yourdfpy(robot, MESH_ARM, _configs(robot, 5))
    with pytest.raises(AttributeError, match="read-only"):
        robot.visuals = ()


def test_a_missing_visual_mesh_is_dropped_with_a_warning(tmp_path):
    shutil.copytree(MESH_ARM.parents[1], tmp_path / "mesh_arm")
    (tmp_path / "mesh_arm" / "meshes" / "prism_blue.obj").unlink()
    with pytest.warns(UserWarning, match=r"not drawn: link3: package://mesh_arm/meshes/prism_blue\.obj"):
        robot = load_urdf(tmp_path / "mesh_arm" / "urdf" / "mesh_arm.urdf")
    assert [v.name for v in robot.visuals] == ["base", "link1", "link2", "link4", "hand"]
    assert len(robot.links) == 5  # the capsules do not depend on the visuals


def test_robot_checks_its_visuals():
    from redopt.robot import Robot, Visual

    arm = planar(3)
    spec = dict(name="p", chain=arm.chain, lower=arm.lower, upper=arm.upper, velocity_limit=arm.velocity_limit)
    eye = tuple(tuple(row) for row in np.eye(4).tolist())
    robot = Robot(**spec, link_radii=[0.03] * 3, visuals=[Visual(3, eye, shape="sphere", size=(0.05,))])
    assert robot.visuals == (Visual(3, eye, shape="sphere", size=(0.05,)),)
    with pytest.raises(redopt.ValueRangeError, match=r"visuals\[0\]: expected a Visual on a link in \[0, 3\]"):
        Robot(**spec, link_radii=[0.03] * 3, visuals=[Visual(4, eye)])


# -- errors ---------------------------------------------------------------------------------------
ARM = """<robot name="tiny">
  <link name="base"/>
  <link name="a"><collision><geometry><cylinder radius="0.05" length="0.3"/></geometry></collision></link>
  <link name="b"/>
  <joint name="j1" type="{type}"><parent link="base"/><child link="a"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/>{limit}</joint>
  <joint name="j2" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0 0 0.3"/></joint>
  {extra}
</robot>"""

LIMIT = '<limit lower="-1" upper="1" velocity="1" effort="1"/>'


def _arm(tmp_path, type="revolute", limit=LIMIT, extra=""):
    path = tmp_path / "tiny.urdf"
    path.write_text(ARM.format(type=type, limit=limit, extra=extra))
    return path


def _one_line(excinfo):
    assert "\n" not in str(excinfo.value)
    return str(excinfo.value)


def test_a_small_arm_loads(tmp_path):
    robot = load_urdf(_arm(tmp_path))
    np.testing.assert_allclose(robot.hand_position(np.zeros(1)), [0, 0, 0.4])
    assert [l.name for l in robot.links] == ["a"]


def test_errors_are_one_clear_line(tmp_path):
    finger = '<link name="c"/><joint name="j3" type="fixed"><parent link="a"/><child link="c"/></joint>'
    with pytest.raises(redopt.ConfigError, match=r"tip: .*2 leaf links; name the hand link: b, c") as e:
        load_urdf(_arm(tmp_path, extra=finger))
    _one_line(e)
    with pytest.raises(redopt.UnknownNameError, match=r"tip: unknown link 'bb'; links: base, a, b") as e:
        load_urdf(_arm(tmp_path), tip="bb")
    assert "did you mean 'b'" in _one_line(e)
    with pytest.raises(redopt.ConfigError, match=r"joint 'j1' is floating") as e:
        load_urdf(_arm(tmp_path, type="floating"))
    _one_line(e)
    with pytest.raises(redopt.ConfigError, match=r"joint 'j1' is planar"):
        load_urdf(_arm(tmp_path, type="planar"))
    with pytest.raises(redopt.ConfigError, match=r"nowhere\.urdf: no such file") as e:
        load_urdf(tmp_path / "nowhere.urdf")
    _one_line(e)
    with pytest.raises(redopt.ConfigError, match=r"joint 'j1': expected a velocity limit in \(0, 10000\]") as e:
        load_urdf(_arm(tmp_path, limit='<limit lower="-1" upper="1" effort="1"/>'))
    _one_line(e)
    with pytest.raises(redopt.ConfigError, match=r"joint 'j1': expected position limits"):
        load_urdf(_arm(tmp_path, limit='<limit velocity="1" effort="1"/>'))
    mimic = '<mimic joint="j0"/>' + LIMIT
    with pytest.raises(redopt.ConfigError, match=r"joint 'j1' mimics 'j0'"):
        load_urdf(_arm(tmp_path, limit=mimic))
    mesh = '<link name="m"><collision><geometry><mesh filename="package://none/x.stl"/></geometry></collision></link>'
    mesh += '<joint name="j4" type="fixed"><parent link="b"/><child link="m"/></joint>'
    with pytest.raises(redopt.ConfigError, match=r"link 'm': mesh 'package://none/x.stl' not found") as e:
        load_urdf(_arm(tmp_path, extra=mesh), tip="b")
    _one_line(e)
    bare = tmp_path / "bare.urdf"
    bare.write_text(_arm(tmp_path).read_text().replace('<collision><geometry><cylinder radius="0.05" length="0.3"/>'
                                                       "</geometry></collision>", ""))  # fmt: skip
    with pytest.warns(UserWarning, match=r"no collision geometry on the links that move"):
        load_urdf(bare)  # for kinematics (test_a_urdf_without_collision_geometry_loads_...)
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'><joint></robot>")
    with pytest.raises(redopt.ConfigError, match=r"broken\.urdf"):
        load_urdf(broken)


def test_continuous_joint_needs_only_a_velocity(tmp_path):
    robot = load_urdf(_arm(tmp_path, type="continuous", limit='<limit velocity="2" effort="1"/>'))
    assert (robot.lower[0], robot.upper[0], robot.velocity_limit[0]) == (-np.pi, np.pi, 2.0)


# -- load_robot and scenarios ---------------------------------------------------------------------
def test_load_robot_by_name_and_by_path(tmp_path):
    assert load_robot("panda").name == "Panda" and load_robot("pa10").dof == 7
    robot = load_robot(SKEW)
    assert robot.name == "skew_arm"
    exported = iiwa14().to_urdf(tmp_path / "iiwa.urdf")
    back = load_robot(str(exported), tip=HAND_LINK)
    q = _configs(back)
    assert np.abs(back.hand_pose(q) - iiwa14().hand_pose(q)).max() < 1e-12
    with pytest.raises(redopt.UnknownNameError, match="tip: unknown link"):
        load_robot(exported, tip="flange")


def test_scenario_with_a_urdf_robot(tmp_path):
    shutil.copytree(SKEW.parents[1], tmp_path / "skew_arm")  # the mesh travels with it (package://)
    robot = load_urdf(SKEW)
    q0 = np.zeros(robot.dof)
    p = robot.hand_position(q0)
    (tmp_path / "scene.toml").write_text(
        f"""name = "skew"
robot = {{ urdf = "skew_arm/urdf/skew_arm.urdf", tip = "tool" }}
q0_deg = [0, 0, 0, 0, 0, 0]
start = "as_is"
h = 0.03
[path]
type = "segment"
start = {p.tolist()}
end = {(p + [0.0, 0.0, 0.01]).tolist()}
duration = 1.0
"""
    )
    scenario = redopt.load_scenario(tmp_path / "scene.toml")
    assert scenario.robot.name == "skew_arm"
    np.testing.assert_allclose(scenario.robot.hand_position(scenario.q0), p, atol=1e-12)
    (tmp_path / "bad.toml").write_text((tmp_path / "scene.toml").read_text().replace('"tool"', '"tol"'))
    with pytest.raises(redopt.ConfigError, match=r"bad\.toml: robot\.urdf: tip: unknown link 'tol'"):
        redopt.load_scenario(tmp_path / "bad.toml")


# -- the docs page --------------------------------------------------------------------------------
def test_robots_page_examples_run(tmp_path, monkeypatch):
    page = (ROOT / "docs" / "robots.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```(?:\s*?\n```text\n(.*?)```)?", page, flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    for i, (code, stated) in enumerate(blocks):
        printed = io.StringIO()
        with warnings.catch_warnings(), contextlib.redirect_stdout(printed):
            warnings.simplefilter("error")
            exec(compile(code, f"robots.md, python block {i + 1}", "exec"), {"__name__": "__main__"})
        if stated:
            assert printed.getvalue().split("\n") == stated.split("\n"), f"robots.md, python block {i + 1}"


@pytest.mark.parametrize("layout", ["ros", "pybullet"])
def test_package_meshes_resolve_from_the_urdf_not_the_working_directory(tmp_path, monkeypatch, layout):
    """``package://pkg/rest`` is found in a parent folder named pkg (ROS) or as pkg/rest beside
    the URDF (pybullet strips the directive), from whatever folder the process runs in; a missing
    mesh's error lists the places looked in."""
    text = SKEW.read_text()
    if layout == "ros":
        shutil.copytree(SKEW.parents[1], tmp_path / "skew_arm")
        urdf = tmp_path / "skew_arm" / "urdf" / "skew_arm.urdf"
    else:  # pybullet's files: package://meshes/... with meshes/ beside the URDF
        (tmp_path / "arm").mkdir()
        shutil.copytree(SKEW.parents[1] / "meshes", tmp_path / "arm" / "meshes")
        urdf = tmp_path / "arm" / "skew_arm.urdf"
        urdf.write_text(text.replace("package://skew_arm/meshes/", "package://meshes/"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_urdf(urdf).dof == load_urdf(SKEW).dof
    urdf.write_text(urdf.read_text().replace("tool.obj", "gone.obj"))
    with pytest.raises(redopt.ConfigError, match=r"mesh '.*gone\.obj' not found .*\(looked in .*gone\.obj, ") as e:
        load_urdf(urdf)
    assert str(urdf.parent / "meshes" / "gone.obj") in str(e.value) or layout == "ros"


def test_a_urdf_without_collision_geometry_loads_for_kinematics_and_takes_a_radius(tmp_path):
    """No <collision> on the chain: zero-radius segments (centre lines) with a warning, enough for
    kinematics; a scenario with bodies refuses it in one line unless it gives robot.radius, which
    puts capsules of that radius on the segments between the joints."""
    from redopt.scenario import scenario_from_dict

    bare = tmp_path / "bare.urdf"
    text = (Path(__file__).parent / "data" / "gantry" / "gantry.urdf").read_text()
    bare.write_text(re.sub(r"\s*<collision>.*?</collision>", "", text, flags=re.S))
    with pytest.warns(UserWarning, match="no collision geometry on the links that move"):
        robot = load_urdf(bare)
    assert robot.dof == 3 and all(link.radius == 0 for link in robot.links)
    np.testing.assert_allclose(robot.hand_position(np.array([0.1, 0.2, 0.3])), [0.1, 0.2, 0.8])
    assert {link.radius for link in load_urdf(bare, radius=0.04).links} == {0.04}
    scene = {
        "name": "bare",
        "robot": {"urdf": str(bare)},
        "q0_deg": [0, 0, 0],
        "start": "as_is",
        "path": {"type": "segment", "start": [0, 0, 0.5], "end": [0.1, 0, 0.5], "duration": 1.0},
        "bodies": [{"name": "ball", "shape": "sphere", "radius": 0.05, "position": [0.5, 0.5, 0.5]}],
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one line: the refusal, no warning before it
        with pytest.raises(redopt.ConfigError, match=r"s.toml: robot: the URDF has no collision geometry.*radius"):
            scenario_from_dict(scene, "s.toml")
    sc = scenario_from_dict({**scene, "robot": {"urdf": str(bare), "radius": 0.03}}, "s.toml")
    assert sc.world.distances(sc.q0).distance.min() > 0


# -- the files a robot was read from -------------------------------------------------------------
def _sha(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def test_a_robot_records_its_urdf_and_every_mesh_it_read_with_their_hashes(tmp_path):
    arm = tmp_path / "mesh_arm"
    shutil.copytree(MESH_ARM.parents[1], arm)
    urdf, meshes = arm / "urdf" / "mesh_arm.urdf", arm / "meshes"
    robot = load_urdf(urdf)
    assert robot.files == {  # the URDF first, each mesh once (prism.obj draws two links)
        str(urdf.resolve()): _sha(urdf),
        str((meshes / "prism.obj").resolve()): _sha(meshes / "prism.obj"),
        str((meshes / "prism_blue.obj").resolve()): _sha(meshes / "prism_blue.obj"),
    }
    collision = load_urdf(SKEW)  # a collision mesh read for a capsule fit is recorded too
    assert any(f.endswith((".stl", ".obj")) for f in collision.files), collision.files
    assert planar(3).files == {} and pa10().files == {}


def _arm_text(
    n: int = 3, head: str = "", limit: str = 'lower="-2" upper="2"', axis: str = "0 0 1", extra: str = ""
) -> str:
    """A URDF arm of ``n`` revolute joints (the first about ``axis``, the others about y), a
    cylinder on each link; ``head`` goes before ``<robot>``, ``extra`` inside it."""
    parts = ['<link name="base"/>']
    for i in range(n):
        parent = "base" if i == 0 else f"l{i - 1}"
        parts.append(
            f'<link name="l{i}"><collision><origin xyz="0 0 0.1"/>'
            '<geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>'
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.2"/><axis xyz="{axis if i == 0 else "0 1 0"}"/>'
            f'<limit {limit} velocity="1.5" effort="1"/></joint>'
        )
    parts.append(
        f'<link name="hand"/><joint name="tool" type="fixed"><parent link="l{n - 1}"/><child link="hand"/>'
        '<origin xyz="0 0 0.2"/></joint>'
    )
    return f'<?xml version="1.0"?>\n{head}<robot name="arm">\n' + "\n".join(parts) + f"\n{extra}</robot>\n"


def _mesh_link(filename: str) -> str:
    """A link with a mesh collision, fixed to l2."""
    return (
        f'<link name="m"><collision><geometry><mesh filename="{filename}"/></geometry></collision></link>'
        '<joint name="jm" type="fixed"><parent link="l2"/><child link="m"/></joint>'
    )


def _scene(urdf_name: str = "arm.urdf", tip: str | None = "hand", **top) -> dict:
    """A position task for the 3-joint arm (hand at q0 = [0.273, 0, 0.673] m), keyword overrides."""
    robot = {"urdf": urdf_name} | ({"tip": tip} if tip else {})
    data = {
        "name": "hostile",
        "robot": robot,
        "q0_deg": [0.0, 30.0, 30.0],
        "h": 0.05,
        "path": {"type": "segment", "start": [0.2732, 0.0, 0.6732], "end": [0.25, 0.03, 0.6732], "duration": 1.0},
    }
    data.update(top)
    return data


def _one_stderr_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _refused(folder: Path, capsys, data: dict | None = None) -> str:
    """Run the scene in ``folder`` (written from ``data`` unless it is there): exit 2, one line that
    names the scene file, no output folder; the line."""
    scene = folder / "scene.toml"
    if data is not None or not scene.exists():
        scene.write_text(tomli_w.dumps(data if data is not None else _scene()))
    before = sorted(p.name for p in folder.iterdir())
    out = folder / "out"
    assert main(["run", str(scene), "--resolver", "pinv", "--out", str(out)]) == 2
    line = _one_stderr_line(capsys.readouterr().err)
    assert str(scene) in line
    assert not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == before
    return line


def test_the_made_up_arm_runs(tmp_path):
    (tmp_path / "arm.urdf").write_text(_arm_text())
    (tmp_path / "scene.toml").write_text(tomli_w.dumps(_scene()))
    assert main(["run", str(tmp_path / "scene.toml"), "--resolver", "pinv", "--out", str(tmp_path / "out")]) == 0


def test_a_urdf_outside_the_scenario_folder_is_read(tmp_path):
    """Reading is allowed anywhere (shared robot folders); writing is not the question here."""
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.urdf").write_text(_arm_text())
    scenes = tmp_path / "scenes" / "deep"
    scenes.mkdir(parents=True)
    (scenes / "scene.toml").write_text(tomli_w.dumps(_scene("../../robots/arm.urdf")))
    (scenes / "link.urdf").symlink_to(tmp_path / "robots" / "arm.urdf")
    (scenes / "link.toml").write_text(tomli_w.dumps(_scene("link.urdf")))
    for name in ("scene.toml", "link.toml"):
        assert main(["run", str(scenes / name), "--resolver", "pinv", "--out", str(tmp_path / name)]) == 0


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda d: None, "no such file"),
        (lambda d: (d / "arm.urdf").mkdir(), "not a regular file"),
        (lambda d: os.mkfifo(d / "arm.urdf"), "not a regular file"),
        (lambda d: (d / "arm.urdf").symlink_to("/dev/zero"), "not a regular file"),
        (lambda d: (d / "arm.urdf").symlink_to("/etc/passwd"), "not well-formed XML"),
        (lambda d: (d / "arm.urdf").write_bytes(b"\xff\xfe\x00\x01<robot>\x00\x80"), "not well-formed XML"),
        (lambda d: (d / "arm.urdf").write_bytes(_arm_text().replace("arm", "arm\xe9").encode("latin-1")), "encoding"),
        (lambda d: (d / "arm.urdf").write_text(""), "the file is empty"),
        (lambda d: (d / "arm.urdf").write_text(_arm_text()[:-30]), "not well-formed XML"),  # yourdfpy would recover it
        (lambda d: (d / "arm.urdf").write_text("<?xml version='1.0'?><sdf/>"), "expected a <robot> root element"),
    ],
    ids=["missing", "directory", "fifo", "dev-zero", "passwd", "binary", "latin-1", "empty", "truncated", "not-robot"],
)
def test_urdf_files_that_cannot_be_read(tmp_path, capsys, make, expected):
    make(tmp_path)
    line = _refused(tmp_path, capsys)
    assert "robot.urdf" in line and expected in line


def test_a_huge_urdf_file_is_not_read(tmp_path, capsys):
    with open(tmp_path / "arm.urdf", "wb") as f:
        f.truncate(urdf.MAX_URDF_BYTES + 1)  # sparse: no disk used
    assert "more than the 10485760 allowed" in _refused(tmp_path, capsys)


def test_entities_are_neither_expanded_nor_fetched(tmp_path, capsys):
    laughs = '<!ENTITY a "aaaaaaaaaa">' + "".join(
        f'<!ENTITY {chr(98 + i)} "{f"&{chr(97 + i)};" * 10}">' for i in range(9)
    )
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET")
    heads = {
        "laughs": f"<!DOCTYPE robot [{laughs}]>\n",
        "xxe": f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n',
        "network": '<!DOCTYPE robot SYSTEM "http://127.0.0.1:9/robot.dtd">\n',
    }
    for name, head in heads.items():
        text = _arm_text(head=head).replace('name="arm"', 'name="&j;"' if name == "laughs" else 'name="&x;"')
        (tmp_path / "arm.urdf").write_text(text)
        t = time.perf_counter()
        line = _refused(tmp_path, capsys)
        assert time.perf_counter() - t < 5
        assert "<!DOCTYPE> (with entity declarations) is not allowed" in line and "SECRET" not in line, name
    utf16 = _arm_text(head=f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n').replace(
        'name="arm"', 'name="&x;"'
    )
    (tmp_path / "arm.urdf").write_bytes(utf16.replace('"1.0"', '"1.0" encoding="UTF-16"').encode("utf-16"))
    line = _refused(tmp_path, capsys)  # the byte check misses it: the parsed tree's DOCTYPE does not
    assert "not allowed" in line or "not well-formed" in line
    assert "SECRET" not in line


def test_too_many_joints_or_links(tmp_path, capsys):
    (tmp_path / "arm.urdf").write_text(_arm_text(chain.MAX_JOINTS + 1))
    line = _refused(tmp_path, capsys, _scene(tip=None))
    assert f"65 moving joints between 'base' and 'hand', more than the {chain.MAX_JOINTS} allowed" in line
    (tmp_path / "arm.urdf").write_text(_arm_text(3000))
    t = time.perf_counter()
    line = _refused(tmp_path, capsys)
    assert time.perf_counter() - t < 5
    assert "3002 <link> elements, more than the 1000 allowed" in line


@pytest.mark.parametrize(
    "arm, expected",
    [
        (_arm_text(limit='lower="-inf" upper="2"'), "expected position limits lower < upper"),
        (_arm_text(limit='lower="nan" upper="2"'), "got lower=nan"),
        (_arm_text(limit='lower="2" upper="-2"'), "got lower=2.0, upper=-2.0"),
        (_arm_text(limit='lower="-1" upper="1e999"'), "upper=inf"),
        (_arm_text(axis="0 0 0"), "expected a non-zero axis"),
        (_arm_text(axis="nan 0 1"), "expected a non-zero axis"),
        (_arm_text().replace('velocity="1.5"', 'velocity="inf"', 1), "expected a velocity limit in (0, 10000]"),
        (_arm_text().replace('velocity="1.5"', 'velocity="1e9"', 1), "expected a velocity limit in (0, 10000]"),
        (_arm_text(limit='lower="-1e6" upper="1e6"'), "expected position limits within +-100 rad"),
        (_arm_text(axis="1e300 0 1"), "expected a non-zero axis of finite numbers within 1e6"),
        (
            _arm_text().replace('<origin xyz="0 0 0.2"/>', '<origin xyz="0 0 1e200"/>', 1),
            "origin: expected finite numbers",
        ),
        (
            _arm_text().replace('<origin xyz="0 0 0.2"/>', '<origin xyz="0 0 0.2" rpy="nan 0 0"/>', 1),
            "origin: expected",
        ),
        (_arm_text(axis="0 1"), "expected a non-zero axis"),
    ],
    ids=[
        "inf",
        "nan",
        "lower>upper",
        "1e999",
        "axis-zero",
        "axis-nan",
        "velocity-inf",
        "velocity-huge",
        "limit-huge",
        "axis-huge",
        "origin-huge",
        "origin-nan",
        "axis-two-numbers",
    ],
)
def test_bad_joints(tmp_path, capsys, arm, expected):
    (tmp_path / "arm.urdf").write_text(arm)
    line = _refused(tmp_path, capsys)
    assert "joint 'j0'" in line and expected in line


def test_tips(tmp_path, capsys):
    (tmp_path / "arm.urdf").write_text(_arm_text())
    line = _refused(tmp_path, capsys, _scene(tip="l22"))
    assert "tip: unknown link 'l22'; links: base, l0, l1, l2, hand; did you mean 'l2'?" in line
    line = _refused(tmp_path, capsys, _scene(tip="base"))
    assert "no revolute, continuous or prismatic joint between 'base' and 'base'" in line
    line = _refused(tmp_path, capsys, _scene(tip="x\ny"))
    assert "unknown link 'x\\ny'" in line


def _big(d: Path) -> None:
    with open(d / "m.stl", "wb") as f:
        f.truncate(urdf.MAX_MESH_BYTES + 1)


def _zip(d: Path) -> None:
    with zipfile.ZipFile(d / "m.zip", "w") as z:
        z.writestr("a.stl", "solid a\nendsolid a\n")


@pytest.mark.parametrize(
    "name, make, expected",
    [
        ("/dev/zero", None, "not found or not a regular file"),
        ("m.stl", lambda d: os.mkfifo(d / "m.stl"), "not found or not a regular file"),
        ("m.stl", _big, "more than the 52428800 allowed for a mesh file"),
        ("m.zip", _zip, "unsupported mesh file type; allowed: .stl"),
        ("package://x/../../../../etc/passwd", None, "a package:// name may not contain '..'"),
        ("../../../../../../etc/passwd", None, "unsupported mesh file type"),
    ],
    ids=["dev-zero", "fifo", "huge", "zip", "package-escape", "relative-escape"],
)
def test_collision_meshes_that_are_not_read(tmp_path, capsys, name, make, expected):
    if make is not None:
        make(tmp_path)
    (tmp_path / "arm.urdf").write_text(_arm_text(extra=_mesh_link(name)))
    t = time.perf_counter()
    line = _refused(tmp_path, capsys)
    assert time.perf_counter() - t < 5
    assert "arm.urdf: " in line and "mesh" in line and expected in line


def test_a_huge_visual_mesh_is_dropped(tmp_path):
    _big(tmp_path)
    visual = '<link name="v"><visual><geometry><mesh filename="m.stl"/></geometry></visual></link>'
    joint = '<joint name="jv" type="fixed"><parent link="l2"/><child link="v"/></joint>'
    (tmp_path / "arm.urdf").write_text(_arm_text(extra=visual + joint))
    with pytest.warns(UserWarning, match="not drawn: v: m.stl"):
        robot = load_urdf(tmp_path / "arm.urdf", tip="hand")
    assert robot.visuals == ()


def test_load_urdf_refuses_in_python_too(tmp_path):
    (tmp_path / "arm.urdf").write_text(_arm_text(head='<!DOCTYPE robot [<!ENTITY x "y">]>\n'))
    with pytest.raises(ConfigError, match="DOCTYPE"):
        load_urdf(tmp_path / "arm.urdf")


def _panda(**path) -> dict:
    data = {
        "name": "panda_pose",
        "robot": "panda",
        "task": "pose",
        "q0_deg": [0, -45, 0, -135, 0, 90, 45],
        "h": 0.03,
        "path": {
            "type": "segment",
            "start": [0.45, -0.15, 0.45],
            "end": [0.45, 0.15, 0.45],
            "duration": 1.0,
            "orientation_rpy_deg": [180, 0, 0],
        },
    }
    data["path"].update(path)
    return data


TWO = [[180, 0, 0], [170, 0, 0]]


@pytest.mark.parametrize(
    "path, field, expected",
    [
        ({"orientation_rpy_deg": [180, float("nan"), 0]}, "path.orientation_rpy_deg", "expected finite numbers"),
        ({"orientation_rpy_deg": [float("inf"), 0, 0]}, "path.orientation_rpy_deg", "expected finite numbers"),
        ({"orientation_rpy_deg": [1e300, 0, 0]}, "path.orientation_rpy_deg", "[-3600, 3600] deg"),
        ({"orientation_rpy_deg": "down"}, "path.orientation_rpy_deg", "expected [roll, pitch, yaw] [deg] or a list"),
        ({"orientation_rpy_deg": ["a", "b", "c"]}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": []}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": [[180, 0, 0], 5]}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": [[[180, 0, 0]]]}, "path.orientation_rpy_deg[0]", "expected a list of numbers"),
        ({"orientation_rpy_deg": [180, 0]}, "path.orientation_rpy_deg", "expected 3 numbers, got 2"),
        ({"orientation_rpy_deg": [True, 0, 0]}, "path.orientation_rpy_deg", "expected a list of numbers"),
        ({"orientation_rpy_deg": [[180, 0, 0]] * 1001}, "path.orientation_rpy_deg", "at most 1000 rotations"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [1, 0]}, "path.orientation_s", "increasing values from 0 to 1"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, 1.5]}, "path.orientation_s", "increasing values from 0"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [-0.5, 1]}, "path.orientation_s", "increasing values from 0"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, 0.5, 1]}, "path.orientation_s", "expected 2 numbers"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, float("nan")]}, "path.orientation_s", "finite numbers"),
        ({"orientation_rpy_deg": TWO, "orientation_s": "0 1"}, "path.orientation_s", "expected a list of numbers"),
        ({"orientation_s": [0.5]}, "path.orientation_s", "needs at least 2 rotations"),
    ],
)
def test_bad_orientations(tmp_path, capsys, path, field, expected):
    line = _refused(tmp_path, capsys, _panda(**path))
    assert f"{field}: " in line and expected in line


def test_tasks(tmp_path, capsys):
    position = _panda()
    position["task"] = "position"
    line = _refused(tmp_path, capsys, position)
    assert 'path.orientation_rpy_deg: applies only to task = "pose"' in line
    position["path"]["orientation_s"] = [0, 1]
    del position["path"]["orientation_rpy_deg"]
    assert 'path.orientation_s: applies only to task = "pose"' in _refused(tmp_path, capsys, position)
    line = _refused(tmp_path, capsys, _panda() | {"task": "Pose"})
    assert "task: unknown value 'Pose'; allowed: position, pose; did you mean 'pose'?" in line
    assert "task: expected a string, got 3" in _refused(tmp_path, capsys, _panda() | {"task": 3})


def test_a_pose_path_out_of_reach(tmp_path, capsys):
    line = _refused(tmp_path, capsys, _panda(start=[2.0, 0.0, 0.45]))
    assert "path: the path start [2.0, 0.0, 0.45] m is out of reach from q0_deg" in line
    assert "rad from the orientation" in line


@pytest.mark.parametrize(
    "mesh, expected",
    [
        ("<mesh/>", "a <mesh> without a filename"),
        ('<mesh filename="m.obj" scale="nan 1 1"/>', "mesh scale: expected 1 or 3 numbers in (0, 1000]"),
        ('<mesh filename="m.obj" scale="1 1"/>', "mesh scale: expected 1 or 3 numbers"),
        ('<mesh filename="m.obj" scale="1e300 1 1"/>', "mesh scale: expected 1 or 3 numbers"),
    ],
    ids=["no-filename", "scale-nan", "scale-two", "scale-huge"],
)
def test_collision_mesh_elements_that_are_malformed(tmp_path, capsys, mesh, expected):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\n")
    link = (
        f'<link name="m"><collision><geometry>{mesh}</geometry></collision></link>'
        '<joint name="jm" type="fixed"><parent link="l2"/><child link="m"/></joint>'
    )
    (tmp_path / "arm.urdf").write_text(_arm_text(extra=link))
    line = _refused(tmp_path, capsys)
    assert "link 'm'" in line and expected in line
