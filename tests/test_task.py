"""6-D pose tasks in the paper's resolvers (docs/method.md section 2): the pose Jacobian, the
orientation targets and error, the pose IK, the law, the GA's repair onto previewed poses, the
orientation metrics, and position tasks left bit for bit as they were.

Pose tasks in the geometry kernel, the QP and the MPC: the kernel's hand rotation and task
Jacobian, the QP's m-row hand task, the MPC's orientation residual, and tracking on the Panda and
the PA10 (numbers measured: see the asserts' comments)."""

from __future__ import annotations

import dataclasses
import tomllib

import casadi as ca
import numpy as np
import pytest

import redopt
import redopt.scenario as scenario_module
import solvers.mpc
import solvers.qp.resolver
from redopt import registry
from redopt.chain import rpy_matrix
from redopt.errors import ConfigError
from redopt.geometry import Body, Box, GeometryKernel, World, hand_kernel
from redopt.ik import solve_position, solve_task
from redopt.manipulability import damped_pinv
from redopt.orientation import OrientationPath, orientation_error, rotation_angle
from redopt.presets import load_robot, panda
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Resolver
from redopt.scenario import scenario_file, scenario_from_dict
from redopt.simulate import observe, simulate
from redopt.task import task_velocity
from redopt.trajectory import Segment, Trajectory
from solvers.mpc import orientation_residual
from solvers.pinv import Gradient
from solvers.qp import make_backend

# one pytest-xdist worker runs this module: the module's `panda_runs` are simulated once
pytestmark = pytest.mark.xdist_group("test_task")

POS_RMS = 10e-6  # [m]

ANGLE_RMS = 1e-3  # [rad]


def _panda_dict(**over) -> dict:
    d = {
        "name": "panda_pose",
        "robot": "panda",
        "task": "pose",
        "q0_deg": [0, -45, 0, -135, 0, 90, 45],
        "h": 0.03,
        "kp": 10.0,
        "path": {
            "type": "segment",
            "start": [0.45, -0.15, 0.45],
            "end": [0.45, 0.15, 0.45],
            "duration": 3.0,
            "orientation_rpy_deg": [180, 0, 0],
        },
    }
    d.update(over)
    return d


def _pa10_dict() -> dict:
    with open(scenario_file("straight"), "rb") as f:
        d = tomllib.load(f)
    d["task"] = "pose"
    d["path"]["orientation_rpy_deg"] = [180, 0, 0]  # the flange pointing down at the box
    return d


@pytest.fixture(scope="module")
def panda_pose() -> redopt.Scenario:
    return scenario_from_dict(_panda_dict())


@pytest.fixture(scope="module")
def pa10_pose() -> redopt.Scenario:
    return scenario_from_dict(_pa10_dict(), "<straight as a pose task>")


@pytest.fixture(scope="module")
def panda_runs(panda_pose) -> dict[str, redopt.Run]:
    return {name: redopt.simulate(panda_pose, registry.make(name), seed=0) for name in ("multipreview", "predictive")}


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation of rotation vector w."""
    theta = np.linalg.norm(w)
    K = _skew(w / theta)
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def _fd_pose_jacobian(robot: redopt.Robot, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central differences of hand_pose: linear rows from the position, angular rows from the
    rotation log, log(R(q + h e_j) R(q - h e_j)^T) / 2h (world frame)."""
    cols = []
    for j in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[j] = step
        Tp, Tm = robot.hand_pose(q + dq), robot.hand_pose(q - dq)
        cols.append(np.r_[Tp[:3, 3] - Tm[:3, 3], orientation_error(Tp[:3, :3], Tm[:3, :3])] / (2 * step))
    return np.array(cols).T


@pytest.mark.parametrize("name", ["pa10", "panda", "planar"])
def test_pose_jacobian_is_the_derivative_of_the_hand_pose(name, rng):
    robot = redopt.planar(4, [0.4, 0.3, 0.2, 0.1]) if name == "planar" else getattr(redopt.presets, name)()
    pose = robot.with_task("pose")
    assert pose.task_rows == ((0, 1, 5) if name == "planar" else (0, 1, 2, 3, 4, 5))
    for q in robot.random_configurations(rng, 4):
        J6 = robot.hand_jacobian(q, rows="pose")
        fd = _fd_pose_jacobian(robot, q)
        np.testing.assert_allclose(J6, fd, atol=1e-8)
        np.testing.assert_allclose(pose.task_jacobian(q), fd[list(pose.task_rows)], atol=1e-8)
        np.testing.assert_array_equal(robot.hand_jacobian(q), J6[:3])
        # the compiled hand kernel of a pose task: position, the 6-row Jacobian and the rotation
        hand, J, R = hand_kernel(pose)(q)
        T = robot.hand_pose(q)
        np.testing.assert_allclose(hand, T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(J, J6, atol=1e-12)
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)


def test_the_hand_kernel_of_a_position_task_is_unchanged(pa10):
    """Two outputs, hand (3,) and its Jacobian (3, dof), as before pose tasks existed."""
    out = hand_kernel(pa10)(np.deg2rad([0, 30, 0, 60, 0, 45, 0]))
    assert len(out) == 2 and out[0].shape == (3,) and out[1].shape == (3, 7)


@pytest.mark.parametrize("name", ["pa10", "panda"])
def test_amsi_and_omega_of_a_pose_task(name, rng):
    """Rank-1 avoidance matrices (a 1-D null space), the wrist dropped; the CasADi twin (the
    gradient resolver's) equals numpy with the numpy damping passed in."""
    import casadi as ca

    from redopt import symbolic
    from redopt.manipulability import avoidance_matrices, damping

    robot = getattr(redopt.presets, name)().with_task("pose")
    assert "wrist" not in robot.point_names and set(robot.ranks.tolist()) == {1}
    qs, lam = ca.SX.sym("q", robot.dof), ca.SX.sym("lambda2")
    f = ca.Function("f", [qs, lam], [symbolic.amsi(robot, qs, damping2=lam), symbolic.omega(robot, qs)])
    for q in robot.random_configurations(rng, 6):
        J = robot.task_jacobian(q)
        assert J.shape == (6, 7)
        if not damping(J @ J.T):  # the exact projector: rank 1, AMSI the sum of the segments' lengths
            s = np.linalg.svd(avoidance_matrices(robot, q), compute_uv=False)  # (P, 3)
            assert s[:, 1].max() < 1e-9
            np.testing.assert_allclose(redopt.amsi(robot, q), s[:, 0].sum(), rtol=1e-10)
        a, o = f(q, float(damping(J @ J.T)))
        assert float(a) == pytest.approx(float(redopt.amsi(robot, q)), rel=1e-12)
        assert float(o) == pytest.approx(float(np.sqrt(np.linalg.det(J @ J.T))), rel=1e-12)


def test_orientation_error_is_the_rotation_vector_of_the_relative_rotation(rng):
    for _ in range(20):
        R = _exp(rng.normal(size=3))
        axis = rng.normal(size=3)
        w = axis / np.linalg.norm(axis) * rng.uniform(0.01, 3.0)
        R_target = _exp(w) @ R  # turned by w in the world frame
        np.testing.assert_allclose(orientation_error(R_target, R), w, atol=1e-12)
        np.testing.assert_allclose(orientation_error(R, R_target), -w, atol=1e-12)
        cos = (np.trace(R_target @ R.T) - 1) / 2  # the angle's closed form
        assert rotation_angle(R_target, R) == pytest.approx(np.arccos(cos), abs=1e-7)
    # about z by a: (0, 0, a)
    a = 0.7
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(orientation_error(Rz, np.eye(3)), [0, 0, a], atol=1e-15)
    batch = orientation_error(np.broadcast_to(Rz, (4, 2, 3, 3)), np.eye(3))
    assert batch.shape == (4, 2, 3)


def test_one_pair_and_a_batch_give_the_same_orientation_error(rng):
    """One pair takes a scalar path (Shepperd's quaternion), a batch scipy's: the same rotation
    vectors, near 0 and near pi too."""
    angles = np.r_[rng.uniform(0, 1e-4, 50), rng.uniform(0, np.pi, 200), np.pi - rng.uniform(1e-9, 1e-3, 50)]
    axes = rng.normal(size=(len(angles), 3))
    w = axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]
    R = np.stack([_exp(rng.normal(size=3)) for _ in angles])
    R_target = np.stack([_exp(x) if np.linalg.norm(x) > 0 else np.eye(3) for x in w]) @ R
    batch = orientation_error(R_target, R)
    single = np.array([orientation_error(a, b) for a, b in zip(R_target, R, strict=True)])
    np.testing.assert_allclose(single, batch, atol=1e-12)
    np.testing.assert_allclose(single, w, atol=1e-9)
    np.testing.assert_array_equal(orientation_error(np.eye(3), np.eye(3)), np.zeros(3))


def test_slerped_orientation_path():
    keys = [[180, 0, 0], [150, 10, 20], [90, -30, 45]]
    s_keys = [0.0, 0.3, 1.0]
    path = OrientationPath.from_rpy_deg(keys, s_keys)
    for s, k in zip(s_keys, keys, strict=True):  # the keys, endpoints included
        np.testing.assert_allclose(path.rotation(s), rpy_matrix(np.deg2rad(k)), atol=1e-12)
    assert path.rotation(np.array([0.1, 0.5])).shape == (2, 3, 3)
    np.testing.assert_allclose(path.rotation(-1.0), path.rotation(0.0))  # clipped to [0, 1]
    d = 1e-6
    for lo, hi in zip(s_keys[:-1], s_keys[1:], strict=True):
        inside = np.linspace(lo, hi, 7)[1:-1]
        rates = path.rate(inside)
        np.testing.assert_array_equal(rates, np.broadcast_to(rates[0], rates.shape))  # constant per piece
        for s, w in zip(inside, rates, strict=True):
            fd = orientation_error(path.rotation(s + d), path.rotation(s - d)) / (2 * d)
            np.testing.assert_allclose(fd, w, atol=1e-7)
        # constant speed: the angle from the piece's first key grows linearly in s
        angles = rotation_angle(path.rotation(inside), path.rotation(lo))
        np.testing.assert_allclose(angles, np.linalg.norm(rates[0]) * (inside - lo), atol=1e-12)
    const = OrientationPath.from_rpy_deg([[180, 0, 0]])
    np.testing.assert_array_equal(const.rotation(0.4), rpy_matrix(np.deg2rad([180, 0, 0])))
    np.testing.assert_array_equal(const.rate(np.array([0.2, 0.9])), np.zeros((2, 3)))


def test_trajectory_angular_velocity_is_the_derivative_of_its_rotation():
    orient = OrientationPath.from_rpy_deg([[180, 0, 0], [150, 10, 20], [120, 0, 40]], [0, 0.4, 1])
    traj = Trajectory(Segment((0.4, 0, 0.4), (0.4, 0.2, 0.4)), 3.0, orientation=orient)
    d = 1e-6
    for t in (0.3, 0.9, 1.7, 2.6):
        fd = orientation_error(traj.rotation(t + d), traj.rotation(t - d)) / (2 * d)
        np.testing.assert_allclose(traj.angular_velocity(t), fd, atol=1e-7)
    np.testing.assert_array_equal(traj.angular_velocity(np.array([-1.0, 3.0, 5.0])), np.zeros((3, 3)))


def test_pose_ik_converges_in_a_batch(rng):
    robot = redopt.panda().with_task("pose")
    q_goal = robot.random_configurations(rng, 16) * 0.7  # away from the limits
    T = robot.hand_pose(q_goal)
    q_init = np.clip(q_goal + rng.normal(0, 0.15, q_goal.shape), robot.lower, robot.upper)
    res = solve_task(robot, T[:, :3, 3], q_init, T[:, :3, :3], iterations=100, tol=1e-9)
    assert res.converged.all() and res.q.shape == q_init.shape
    got = robot.hand_pose(res.q)
    assert np.linalg.norm(got[:, :3, 3] - T[:, :3, 3], axis=-1).max() < 1e-9
    assert rotation_angle(T[:, :3, :3], got[:, :3, :3]).max() < 1e-9
    assert res.error.max() < 1e-9 and res.angle_error.max() < 1e-9
    # a looser angle tolerance stops earlier
    loose = solve_task(robot, T[:, :3, 3], q_init, T[:, :3, :3], iterations=100, tol=1e-9, angle_tol=1e-2)
    assert loose.converged.all() and loose.angle_error.max() < 1e-2
    with pytest.raises(ValueError, match="target rotation"):
        solve_task(robot, T[0, :3, 3], q_init[0])


def test_pose_ik_of_a_position_task_is_solve_position(pa10, rng):
    q = pa10.random_configurations(rng, 5)
    target = np.array([0.5, 0.1, 0.4])
    a = solve_task(pa10, target, q, rotation=np.eye(3), iterations=20)
    b = solve_position(pa10, target, q, iterations=20)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.error, b.error) and not a.angle_error.any()


def test_a_pose_scenario_starts_on_the_pose(panda_pose):
    sc = panda_pose
    assert sc.task == "pose" and sc.robot.task_rows == (0, 1, 2, 3, 4, 5)
    assert sc.robot.point_names == ("shoulder", "elbow", "forearm")  # the wrist is dropped (rank 0)
    T = sc.robot.hand_pose(sc.q0)
    np.testing.assert_allclose(T[:3, 3], [0.45, -0.15, 0.45], atol=1e-9)
    assert rotation_angle(rpy_matrix(np.deg2rad([180, 0, 0])), T[:3, :3]) < 1e-9


def test_the_default_orientation_is_the_hand_rotation_at_q0():
    d = _panda_dict()
    del d["path"]["orientation_rpy_deg"]
    sc = scenario_from_dict(d)
    R0 = sc.robot.hand_pose(sc.q0_given)[:3, :3]
    np.testing.assert_allclose(sc.trajectory.rotation(1.0), R0, atol=1e-12)
    assert rotation_angle(R0, sc.robot.hand_pose(sc.q0)[:3, :3]) < 1e-9


def test_an_unreachable_orientation_names_both_errors():
    d = {
        "name": "unreachable",
        "robot": {"preset": "planar", "n": 3},
        "task": "pose",
        "q0_deg": [0, 10, 10],
        "path": {"type": "segment", "start": [0.95, 0, 0], "end": [0.9, 0.1, 0], "duration": 2.0},
    }
    d["path"]["orientation_rpy_deg"] = [0, 0, 90]  # at 0.95 m of the 1 m reach the hand cannot point along y
    with pytest.raises(ConfigError, match=r"path start .* out of reach .* m away and .* rad from the orientation"):
        scenario_from_dict(d)
    with pytest.raises(ConfigError, match=r"t = 0.00 s\) is out of reach .* rad from the orientation"):
        scenario_from_dict({**d, "start": "as_is"})


def test_the_pose_law_is_the_task_velocity_through_the_pseudo_inverse(panda_pose, rng):
    sc, robot = panda_pose, panda_pose.robot
    q = sc.q0 + rng.normal(0, 0.01, robot.dof)
    obs = observe(sc, 1.2, q, q)
    l = rng.normal(size=robot.dof)
    for t in (obs.t, obs.t + sc.h / 2):
        T = robot.hand_pose(q)
        r, v = sc.trajectory.position(t), sc.trajectory.velocity(t)
        R_d, w_d = sc.trajectory.rotation(t), sc.trajectory.angular_velocity(t)
        task = task_velocity(robot, 10.0, T[:3, 3], r, v, T[:3, :3], R_d, w_d)
        J = robot.task_jacobian(q)
        Jp = damped_pinv(J)
        np.testing.assert_allclose(ResolvedRateLaw(obs, 10.0)(t, q), Jp @ task, atol=1e-10)
        pulled = ResolvedRateLaw(obs, 10.0, lambda tt, qq: l)(t, q)
        np.testing.assert_allclose(J @ pulled, J @ (Jp @ task), atol=1e-9)  # l stays in the null space
        offset = rng.normal(size=6)
        np.testing.assert_allclose(
            ResolvedRateLaw(obs, 10.0, task_offset=offset)(t, q), Jp @ (task - offset), atol=1e-10
        )
    start = rng.normal(size=robot.dof)
    assert np.array_equal(ResolvedRateLaw(obs, 10.0, at_start=start)(obs.t, obs.q), start)


@pytest.mark.parametrize("name", ["pinv", "gradient"])
@pytest.mark.parametrize("scene", ["panda_pose", "pa10_pose"])
def test_baselines_track_a_pose(request, scene, name):
    sc = request.getfixturevalue(scene)
    run = redopt.simulate(sc, registry.make(name), seed=0)
    m = redopt.metrics(run)
    assert run.status == "ok", run.reason
    assert m["tracking_rms_m"] < POS_RMS and m["orientation_rms_rad"] < ANGLE_RMS, m
    e = run["orientation_error"]
    assert e.shape == (run.steps,) and np.all(e >= 0)
    assert m["orientation_rms_rad"] == pytest.approx(float(np.sqrt(np.mean(e**2))), rel=1e-12)
    assert m["orientation_max_rad"] == float(e.max())
    # the log is the truth: the recorded error is the angle between the hand and the target
    k = run.steps // 2
    T = sc.robot.hand_pose(run["q"][k])
    assert e[k] == pytest.approx(float(rotation_angle(sc.trajectory.rotation(run["t"][k]), T[:3, :3])), abs=1e-15)


def test_a_turning_target_is_tracked(panda_pose):
    """A slerped target rotation (one piece: a smooth angular velocity): the feed-forward omega_d."""
    d = _panda_dict()
    d["path"]["orientation_rpy_deg"] = [[180, 0, 0], [150, 10, 20]]
    sc = scenario_from_dict(d)
    run = redopt.simulate(sc, registry.make("pinv"), seed=0)
    m = redopt.metrics(run)
    assert m["tracking_rms_m"] < POS_RMS and m["orientation_rms_rad"] < 1e-5, m
    assert rotation_angle(sc.trajectory.rotation(0.0), sc.trajectory.rotation(3.0)) > 0.5  # it does turn


@pytest.mark.parametrize("name", ["multipreview", "predictive"])
def test_the_paper_controllers_track_a_pose(panda_runs, name):
    run = panda_runs[name]
    m = redopt.metrics(run)
    assert run.status == "ok", run.reason
    assert m["tracking_rms_m"] < POS_RMS and m["orientation_rms_rad"] < ANGLE_RMS, m
    assert (run.info["ga_best_fitness"] > 0).all()  # every population found a repaired, scored shape


def test_the_ga_repairs_onto_the_previewed_poses(panda_pose, panda_runs):
    """Each best shape q~_d(t_i*) has its hand on the previewed pose: position and rotation at t + i t~."""
    sc, run = panda_pose, panda_runs["multipreview"]
    resolver = registry.make("multipreview")
    for k in (10, 40, 80):
        t = run["t"][k]
        times = t + resolver.horizons
        T = sc.robot.hand_pose(run.info["q_tilde"][k])
        assert np.linalg.norm(T[:, :3, 3] - sc.trajectory.position(times), axis=-1).max() < 1e-3
        assert rotation_angle(sc.trajectory.rotation(times), T[:, :3, :3]).max() < 1e-3


def test_the_preview_of_rotations_follows_the_visibility_window():
    d = _panda_dict(window=0.5)
    d["path"]["orientation_rpy_deg"] = [[180, 0, 0], [150, 10, 20]]
    sc = scenario_from_dict(d)
    obs = observe(sc, 1.0, sc.q0, sc.q0)
    R, visible = obs.preview_orientation(0.3, 3)
    _, visible_positions = obs.preview(0.3, 3)
    assert visible.tolist() == visible_positions.tolist() == [True, False, False]
    np.testing.assert_array_equal(R, sc.trajectory.rotation(np.array([1.3, 1.5, 1.5])))  # clipped to t + window
    # the GA repairs onto those clipped poses
    resolver = registry.make("multipreview")
    resolver.reset(sc, np.random.default_rng(0))
    q_tilde, _ = resolver.shapes(obs)
    T = sc.robot.hand_pose(q_tilde)
    assert rotation_angle(R, T[:, :3, :3]).max() < 1e-3
    with pytest.raises(redopt.ValueRangeError, match="visibility window"):
        obs.orientation_at(1.6)
    position = observe(redopt.load_scenario("straight"), 1.0, sc.q0, sc.q0)
    with pytest.raises(ValueError, match="no orientation target"):
        position.preview_orientation(0.3, 3)


def _law_before_pose_tasks(obs, kp, l=None):
    """ResolvedRateLaw.__call__ of a position task as written before pose tasks (variable damping)."""
    kernel, rows = hand_kernel(obs.robot), list(obs.robot.task_rows)

    def law(t, q):
        hand, J3 = kernel(q)
        J = J3 if rows == [0, 1, 2] else J3[rows]
        if t == obs.t:
            r, v = obs.target, obs.target_velocity
        else:
            r, v = obs.target_at(t)
        Jp = damped_pinv(J)
        task = (v + kp * (r - hand))[rows]
        qdot = Jp @ task
        if l is not None:
            qdot = qdot + l - Jp @ (J @ l)
        return qdot

    return law


class _PinvBefore(Resolver):
    name = "pinv_before"
    stochastic = False

    def step(self, obs):
        return Command(law=_law_before_pose_tasks(obs, self.scenario.kp))


class _GradientBefore(Gradient):
    name = "gradient_before"

    def step(self, obs):
        from redopt.amsip_gradient import amsip_gradient

        g = amsip_gradient(self.scenario, obs.q, self.fd_step, self._amsi_grad)
        l = self.gain * g
        n = np.linalg.norm(l)
        if n > self.max_speed:
            l *= self.max_speed / n
        return Command(law=_law_before_pose_tasks(obs, self.hand_gain, l), info={"grad_norm": float(np.linalg.norm(g))})


@pytest.mark.parametrize("name, before", [("pinv", _PinvBefore), ("gradient", _GradientBefore)])
def test_a_position_task_runs_bit_for_bit_as_before(pinv_runs, name, before):
    """The PA10 on ``straight``: the law's position path is the arithmetic it had before pose tasks,
    and the orientation error is 0."""
    sc = redopt.load_scenario("straight")
    # the gradient's numpy path: the compiled one (its default) is the same arithmetic to round-off only
    run = pinv_runs["straight"] if name == "pinv" else redopt.simulate(sc, registry.make(name, kernel="numpy"), seed=0)
    ref = redopt.simulate(sc, before(), seed=0)
    for key in ("q", "qdot", "hand", "amsi", "amsip", "omega", "distance"):
        assert np.array_equal(run[key], ref[key]), key
    assert np.array_equal(run["orientation_error"], np.zeros(run.steps))
    m = redopt.metrics(run)
    assert m["orientation_rms_rad"] == 0.0 and m["orientation_max_rad"] == 0.0


def test_the_report_shows_the_orientation_only_for_pose_tasks():
    from pathlib import Path

    from redopt.bench import load
    from redopt.bench.tables import summary_table

    df = load(Path(__file__).parent / "data" / "legacy_results")
    assert "orient RMS [mrad]" not in summary_table(df).columns  # empty (before the columns existed)
    df["orientation_rms_rad"], df["orientation_max_rad"] = 0.0, 0.0
    assert "orient RMS [mrad]" not in summary_table(df).columns  # position tasks
    df["orientation_rms_rad"], df["orientation_max_rad"] = 2e-4, 5e-4
    table = summary_table(df)
    heads = list(table.columns)
    assert heads.index("orient RMS [mrad]") == heads.index("track max [um]") + 1
    assert set(table["orient max [mrad]"]) == {"0.5"} or all(x.startswith("0.5") for x in table["orient max [mrad]"])


PANDA_Q0 = (0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0)  # TCP at about (0.307, 0, 0.487), pointing down

PA10_Q0 = (0.0, 30.0, 0.0, 60.0, 0.0, 45.0, 0.0)  # the straight scenario's


class _PoseLaw:
    """A stand-in for ``ResolvedRateLaw`` on pose tasks (same arguments), used only while the
    resolved-rate law cannot evaluate one: J_task^+ (task_velocity - offset) + (I - J^+ J) l."""

    def __init__(self, obs, kp, redundancy=None, task_offset=None, at_start=None, damping=None):
        self.obs, self.kp, self.redundancy, self.task_offset, self.at_start = obs, kp, redundancy, task_offset, at_start

    def __call__(self, t, q):
        obs, robot = self.obs, self.obs.robot
        if self.at_start is not None and t == obs.t and np.array_equal(q, obs.q):
            return self.at_start.copy()
        l = self.redundancy(t, q) if self.redundancy is not None else None
        T, J = robot.hand_pose(q), robot.task_jacobian(q)
        (r, v), (R, w) = obs.target_at(t), obs.orientation_at(t)
        task = task_velocity(robot, self.kp, T[:3, 3], r, v, T[:3, :3], R, w)
        if self.task_offset is not None:
            task = task - self.task_offset
        Jp = damped_pinv(J)
        qdot = Jp @ task
        return qdot if l is None else qdot + l - Jp @ (J @ l)


def _law_takes_pose_tasks(sc) -> bool:
    obs = observe(sc, 0.0, sc.q0, sc.q0)
    try:
        ResolvedRateLaw(obs, 10.0)(0.5 * sc.h, sc.q0)
    except (IndexError, ValueError):
        return False
    return True


def _pose_scenario(robot: str, q0_deg, offset, duration: float, **top) -> redopt.Scenario:
    """A pose task on a segment from the hand at q0 (start "as_is", on the path), the target
    rotation the hand's at q0."""
    p = load_robot(robot).hand_pose(np.deg2rad(q0_deg))[:3, 3]
    data = {
        "name": f"{robot}_pose",
        "robot": robot,
        "task": "pose",
        "q0_deg": list(q0_deg),
        "start": "as_is",
        "h": 0.03,
        "path": {
            "type": "segment",
            "start": p.tolist(),
            "end": (p + np.asarray(offset)).tolist(),
            "duration": duration,
            "scaling": "quintic",
        },
        **top,
    }
    return scenario_from_dict(data)


@pytest.fixture
def pose_ready(monkeypatch):
    """The scenario checks and the resolved-rate law as far as pose tasks need them here: the
    reachability check on the position rows (the path's IK does not take pose tasks yet), and the
    stand-in law where ``ResolvedRateLaw`` cannot evaluate a pose task (both superseded by the
    pose-task IK and law)."""
    check = scenario_module.check_reachable

    def position_reach(robot, trajectory, q0, source):
        return check(robot.with_task("position"), trajectory, q0, source)

    try:
        _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    except IndexError:
        monkeypatch.setattr(scenario_module, "check_reachable", position_reach)
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    if not _law_takes_pose_tasks(sc):
        monkeypatch.setattr(solvers.qp.resolver, "ResolvedRateLaw", _PoseLaw)
        monkeypatch.setattr(solvers.mpc, "ResolvedRateLaw", _PoseLaw)


def _errors(sc, run):
    """Position error [m] and orientation error angle [rad] at each step's start."""
    t, q = run["t"], run["q"]
    T = sc.robot.hand_pose(q)
    pos = np.linalg.norm(T[:, :3, 3] - sc.trajectory.position(t), axis=-1)
    ang = rotation_angle(sc.trajectory.rotation(t), T[:, :3, :3])
    return pos, ang


def _rms(x):
    return float(np.sqrt(np.mean(x**2)))


@pytest.mark.parametrize("name", ["panda", "pa10"])
def test_kernel_hand_rotation_and_pose_jacobian_match_numpy(name, rng):
    robot = (panda() if name == "panda" else redopt.pa10()).with_task("pose")
    world = World(robot, (Body("box", Box((0.2, 0.3, 0.1)), position=(0.5, 0.1, 0.2)),), source="test")
    kernel = GeometryKernel(world)
    position = GeometryKernel(World(robot.with_task("position"), world.bodies, source="test"))
    for q in rng.uniform(robot.lower, robot.upper, size=(8, robot.dof)):
        g = kernel(q)
        np.testing.assert_allclose(g.rotation, robot.hand_pose(q)[:3, :3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.task_jacobian, robot.hand_jacobian(q, rows="pose"), rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.hand, robot.hand_position(q), rtol=0, atol=1e-12)
        # the outputs a position task has are the position task's kernel's, bit for bit
        p = position(q)
        for field in ("hand", "jacobian", "distance", "distance_gradient", "end_distance_gradient"):
            np.testing.assert_array_equal(getattr(g, field), getattr(p, field))
    Q = rng.uniform(robot.lower, robot.upper, size=(5, robot.dof))
    batch = GeometryKernel(world, batch=5)(Q)
    np.testing.assert_allclose(batch.rotation, robot.hand_pose(Q)[:, :3, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.task_jacobian, robot.hand_jacobian(Q, rows="pose"), rtol=0, atol=1e-12)


def test_position_task_kernel_has_no_pose_outputs():
    robot = redopt.pa10()
    kernel = GeometryKernel(World(robot, (), source="test"))
    g = kernel(np.zeros(robot.dof))
    assert g.rotation is None and g.task_jacobian is None
    assert kernel._f.function.n_out() == 10  # today's outputs only


def test_kernel_task_jacobian_of_a_planar_pose_task(rng):
    robot = redopt.planar(3, [0.5, 0.4, 0.3]).with_task("pose")  # rows x, y, yaw
    assert robot.task_rows == (0, 1, 5)
    g = GeometryKernel(World(robot, (), source="test"))
    for q in rng.uniform(robot.lower, robot.upper, size=(4, robot.dof)):
        np.testing.assert_allclose(g(q).task_jacobian, robot.task_jacobian(q), rtol=0, atol=1e-12)


def test_qp_pose_task_rows_are_the_pose_jacobian_and_the_task_velocity(pose_ready, rng):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    robot, n = sc.robot, sc.robot.dof
    qp = registry.make("qp")
    qp.reset(sc, np.random.default_rng(0))
    for _ in range(3):
        q = sc.q0 + rng.normal(0, 0.05, n)
        obs = observe(sc, 1.2, q, q)
        p = qp.problem(obs)
        assert p.m == 6 and p.A.shape == (6, n + 6) and p.P.shape == (n + 6, n + 6)
        np.testing.assert_allclose(p.A[:, :n], robot.hand_jacobian(q, rows="pose"), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(p.A[:, n:], np.eye(6))
        T = robot.hand_pose(q)
        want = task_velocity(
            robot,
            sc.kp,
            T[:3, 3],
            obs.target,
            obs.target_velocity,
            T[:3, :3],
            obs.target_rotation,
            obs.target_angular_velocity,
        )
        np.testing.assert_allclose(p.b, want, rtol=0, atol=1e-12)
        assert np.linalg.norm(want[3:]) > 1e-3  # the orientation error term is there
        x, status = make_backend("daqp", p).solve(p)
        assert status == 0
        # the heavy slack weight: the QP meets the 6-D task (no active bound or collision row here)
        np.testing.assert_allclose(p.A @ x, p.b, atol=1e-12)
        assert np.linalg.norm(x[n:]) < 1e-4 * np.linalg.norm(p.b)


def test_qp_law_at_t_is_the_qp_step_on_a_pose_task(pose_ready):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    qp = registry.make("qp")
    qp.reset(sc, np.random.default_rng(0))
    q = sc.q0 + 0.02
    obs = observe(sc, 1.0, q, q)
    cmd = qp.step(obs)
    assert cmd.law is not None and cmd.law.task_offset.shape == (6,)
    np.testing.assert_array_equal(cmd.law(obs.t, obs.q), cmd.law.at_start)
    b = qp.problem(obs).b.copy()  # the problem of the step just taken
    # re-evaluated (as at an RK4 stage), the law gives up the same part of the 6-D task as the QP:
    # J q_dot + slack = the task velocity
    J = sc.robot.task_jacobian(q)
    np.testing.assert_allclose(J @ cmd.law(obs.t + 1e-9, q.copy()) + cmd.law.task_offset, b, atol=1e-6)


@pytest.mark.parametrize(
    "robot, q0, offset, duration",
    [("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0), ("pa10", PA10_Q0, (0.0, 0.3, 0.0), 4.0)],
)
def test_qp_tracks_a_pose_task(pose_ready, robot, q0, offset, duration):
    sc = _pose_scenario(robot, q0, offset, duration)
    run = simulate(sc, registry.make("qp"), seed=0)
    assert run.status == "ok" and run.steps == round(duration / sc.h)
    assert run.info["qp_fallback"].sum() == 0
    pos, ang = _errors(sc, run)
    # measured: Panda RMS 0.34 um, max 0.42 um, 0.088 urad, max 0.12 urad;
    #           PA10 RMS 0.23 um, max 0.38 um, 0.045 urad, max 0.073 urad
    assert _rms(pos) < 10e-6 and _rms(ang) < 1e-3
    assert pos.max() < 20e-6 and ang.max() < 2e-3


def test_qp_hold_on_a_pose_task_tracks_to_the_held_step(pose_ready):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    run = simulate(sc, registry.make("qp", hold=True), seed=0)
    pos, ang = _errors(sc, run)
    assert run.status == "ok"
    assert _rms(pos) < 0.5e-3 and _rms(ang) < 1e-3  # measured: RMS 0.14 mm, 55 urad (a held q_dot)


def test_orientation_residual_is_the_chordal_distance_and_the_rotation_vector():
    R_s, Rd_s = ca.SX.sym("R", 3, 3), ca.SX.sym("Rd", 3, 3)
    full = ca.Function("e", [R_s, Rd_s], [orientation_residual(R_s, Rd_s)])
    yaw = ca.Function("e", [R_s, Rd_s], [orientation_residual(R_s, Rd_s, (2,))])
    some = ca.Function("e", [R_s, Rd_s], [orientation_residual(R_s, Rd_s, (0, 2))])
    from scipy.spatial.transform import Rotation

    rots = Rotation.random(6, random_state=3)
    for i in range(0, 6, 2):
        R, Rd = rots[i].as_matrix(), rots[i + 1].as_matrix()
        theta = rotation_angle(Rd, R)
        assert float(ca.sumsqr(full(R, Rd))) == pytest.approx(2 * (1 - np.cos(theta)), abs=1e-12)
        # some rows: sin(theta) times the world axis of orientation_error(Rd, R), those rows
        e = orientation_error(Rd, R)
        np.testing.assert_allclose(np.asarray(some(R, Rd)).ravel(), (np.sin(theta) * e / theta)[[0, 2]], atol=1e-12)
    # a small yaw: the residual is the yaw error to first order
    Rd = Rotation.from_euler("z", 0.3).as_matrix()
    R = Rotation.from_euler("z", 0.3 - 1e-4).as_matrix()
    assert float(yaw(R, Rd)) == pytest.approx(1e-4, rel=1e-6)


def test_mpc_pose_task_builds_its_own_nlp(pose_ready):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    position = scenario_from_dict(
        {
            "name": "panda_position",
            "robot": "panda",
            "q0_deg": list(PANDA_Q0),
            "start": "as_is",
            "path": {
                "type": "segment",
                "start": sc.trajectory.position(0.0).tolist(),
                "end": sc.trajectory.position(sc.duration).tolist(),
                "duration": 3.0,
            },
        }
    )
    sizes = []
    for s in (sc, position):
        r = registry.make("mpc", horizon=5)
        r.reset(s, np.random.default_rng(0))
        sizes.append(r._solve.size1_in("p"))
    assert sizes[0] == sizes[1] + 9 * 5  # the target rotations of the stages


def test_mpc_pose_targets_respect_the_window(pose_ready, monkeypatch):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0, window=0.1)
    r = registry.make("mpc")  # N dt = 0.3 s > window
    r.reset(sc, np.random.default_rng(0))
    obs = observe(sc, 1.0, sc.q0, sc.q0)
    seen = []
    orientation_at = type(obs).orientation_at

    def spy(self, t):
        seen.append(np.max(t))
        return orientation_at(self, t)

    monkeypatch.setattr(type(obs), "orientation_at", spy)
    cmd = r.step(obs)
    assert cmd.info["mpc_failed"] == 0
    assert seen and max(seen) == pytest.approx(obs.t + obs.window)


@pytest.mark.parametrize(
    "robot, q0, offset, duration",
    [("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0), ("pa10", PA10_Q0, (0.0, 0.3, 0.0), 4.0)],
)
def test_mpc_tracks_a_pose_task(pose_ready, robot, q0, offset, duration):
    sc = _pose_scenario(robot, q0, offset, duration)
    run = simulate(sc, registry.make("mpc"), seed=0)
    assert run.status == "ok" and run.info["mpc_failed"].sum() == 0
    pos, ang = _errors(sc, run)
    # measured: Panda RMS 28 um, max 61 um, 3.9 urad, max 11 urad;
    #           PA10 RMS 30 um, max 44 um, 2.4 urad, max 3.4 urad
    # (the AMSIP term's pull against w_track: without it, below 0.2 um, see the next test)
    assert _rms(pos) < 0.1e-3 and _rms(ang) < 0.1e-3
    assert pos.max() < 0.2e-3 and ang.max() < 0.1e-3


def test_mpc_pure_tracking_of_a_pose_task_is_tight(pose_ready):
    sc = _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    run = simulate(sc, registry.make("mpc", solver="ipopt", index_weight=0.0), seed=0)
    pos, ang = _errors(sc, run)
    assert run.status == "ok" and run.info["mpc_failed"].sum() == 0
    assert _rms(pos) < 1e-6 and _rms(ang) < 1e-6  # measured: RMS 0.096 um, 0.022 urad
    run = simulate(sc, registry.make("mpc", index_weight=0.0), seed=0)  # rti: one SQP step a period
    pos, ang = _errors(sc, run)
    assert run.status == "ok" and run.info["mpc_failed"].sum() == 0
    assert _rms(pos) < 1e-5 and _rms(ang) < 1e-5  # measured: RMS 1.2 um


def test_mpc_orientation_weight_sets_the_orientation_error(pose_ready):
    sc = dataclasses.replace(_pose_scenario("pa10", PA10_Q0, (0.0, 0.3, 0.0), 4.0), duration=1.5)
    errors = []
    for w in (1e2, 1e4):
        run = simulate(sc, registry.make("mpc", orientation_weight=w), seed=0)
        errors.append(_rms(_errors(sc, run)[1]))
    # measured over the first 1.5 s: RMS 138 urad at w = 1e2, 1.4 urad at 1e4 (about 1 / w)
    assert errors[1] < errors[0] / 20
