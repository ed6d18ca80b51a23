"""Pose tasks in the geometry kernel, the QP and the MPC: the kernel's hand rotation and task
Jacobian, the QP's m-row hand task, the MPC's orientation residual, and tracking on the Panda and
the PA10 (numbers measured: see the asserts' comments)."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import redopt
import redopt.scenario as scenario_module
import solvers.mpc
import solvers.qp.resolver
from redopt import registry
from redopt.geometry import Body, Box, GeometryKernel, World
from redopt.manipulability import damped_pinv
from redopt.orientation import orientation_error, rotation_angle
from redopt.presets import load_robot, panda
from redopt.resolved_rate import ResolvedRateLaw
from redopt.scenario import scenario_from_dict
from redopt.simulate import observe, simulate
from redopt.task import task_velocity
from solvers.mpc import orientation_residual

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
    check = scenario_module._check_reachable

    def position_reach(robot, trajectory, q0, source):
        return check(robot.with_task("position"), trajectory, q0, source)

    try:
        _pose_scenario("panda", PANDA_Q0, (0.0, 0.2, 0.0), 3.0)
    except IndexError:
        monkeypatch.setattr(scenario_module, "_check_reachable", position_reach)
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


# -- the geometry kernel ------------------------------------------------------------------------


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


# -- the QP -------------------------------------------------------------------------------------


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
        x, status = qp._backend.solve(p)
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
    b = qp._problem.b.copy()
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


# -- the MPC ------------------------------------------------------------------------------------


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
