"""The period guard (redopt/period_guard.py) of the QP and the MPC, and the compiled pair distances it uses."""

from __future__ import annotations

import re

import numpy as np
import pytest

from redopt import load_robot, registry
from redopt.geometry.clearance_kernel import ClearanceKernel
from redopt.period_guard import SCALES, PeriodGuard
from redopt.scenario import load_scenario, scenario_from_dict
from redopt.simulate import observe, simulate

SAFETY = 0.005  # the QP's default d_s [m]


class Recording:
    """A resolver that passes every call on and keeps each period's observation and command."""

    def __init__(self, inner):
        self.inner, self.name, self.geometry, self.stochastic = inner, inner.name, inner.geometry, False
        self.log = []

    def reset(self, scenario, rng):
        self.inner.reset(scenario, rng)

    def step(self, obs):
        cmd = self.inner.step(obs)
        self.log.append((obs, cmd))
        return cmd


def stage_clearance(scenario, log) -> np.ndarray:
    """Per period, the smallest pair distance at the four states RK4 visits (the simulator's own
    stages, the command re-evaluated as it does), by the numpy SDFs (independent of the kernel)."""
    vmax, out = scenario.robot.velocity_limit, []
    for obs, cmd in log:
        t, q, h = obs.t, np.array(obs.q), obs.h

        def f(tt, qq, cmd=cmd):
            return np.clip(cmd.evaluate(tt, qq), -vmax, vmax)

        k1 = f(t, q)
        k2 = f(t + h / 2, q + h / 2 * k1)
        k3 = f(t + h / 2, q + h / 2 * k2)
        k4 = f(t + h, q + h * k3)
        Q = np.stack([q + h / 2 * k1, q + h / 2 * k2, q + h * k3, q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        out.append(scenario.world.distances_batch(Q, method="analytic").min())
    return np.array(out)


@pytest.fixture(scope="module")
def fast_arm_through_a_ball(tmp_path_factory):
    """An iiwa whose joints may turn at 10 rad/s (as pybullet's file allows), its hand path straight
    through a ball: the task pulls the hand link into the body."""
    folder = tmp_path_factory.mktemp("fast_arm")
    urdf = load_robot("iiwa14").to_urdf(folder / "arm.urdf")
    urdf.write_text(re.sub(r'velocity="[^"]*"', 'velocity="10"', urdf.read_text()))
    data = {
        "name": "through",
        "robot": {"urdf": "arm.urdf"},
        "q0_deg": [0, 30, 0, -80, 0, 60, 0],
        "start": "ik",
        "path": {"type": "segment", "start": [0.6, 0.0, 0.5], "end": [0.4, 0.4, 0.5], "duration": 5.0},
        "bodies": [
            {"name": "ball", "role": "obstacle", "shape": "sphere", "radius": 0.05, "position": [0.5, 0.2, 0.5]}
        ],
    }
    return scenario_from_dict(data, str(folder / "scene.toml"))


def test_the_safety_distance_holds_at_every_rk4_stage_and_the_task_gives_way(fast_arm_through_a_ball):
    sc = fast_arm_through_a_ball
    unguarded, guarded = Recording(registry.make("qp", guard=False)), Recording(registry.make("qp"))
    simulate(sc, unguarded)
    run = simulate(sc, guarded)
    # the scene does what it is for: without the guard the rows' linearisation lets the hand in
    assert stage_clearance(sc, unguarded.log).min() < SAFETY - 0.002
    clearance = stage_clearance(sc, guarded.log)
    assert clearance.min() >= SAFETY - 5e-4, f"a stage at {clearance.min() * 1e3:.2f} mm"
    # ... with the task given up instead: the hand falls behind its path by centimetres
    lag = np.linalg.norm(run.arrays["hand"] - run.arrays["target"], axis=1)
    assert lag.max() > 0.05
    assert run.arrays["info/qp_guard_resolves"].sum() > 0


def test_a_free_period_is_not_touched():
    """Where no pair can reach its floor the guard changes nothing: the command is the QP's own."""
    sc = load_scenario("straight")
    a = simulate(sc, registry.make("qp", guard=False)).arrays
    b = simulate(sc, registry.make("qp")).arrays
    np.testing.assert_array_equal(a["q"], b["q"])
    assert b["info/qp_guard_resolves"].sum() == 0 and np.all(b["info/qp_guard_scale"] == 1.0)


def test_scale_back_is_the_fail_safe_when_resolving_fails(fast_arm_through_a_ball):
    """A q_dot that drives the hand into the ball, with a re-solve that fails: the guard scales it
    back to the largest tried factor whose states keep the floor (at worst 0: the arm stays)."""
    sc = fast_arm_through_a_ball
    guard = PeriodGuard(sc.world, SAFETY)
    q = sc.q0
    obs = observe(sc, 0.0, q, q)
    d0 = sc.world.distances(q).distance
    centre = sc.world.bodies[0].position
    J = sc.robot.hand_jacobian(q)
    towards = np.linalg.pinv(J) @ (centre - sc.robot.hand_position(q))
    qdot = towards / np.linalg.norm(towards) * 8.0  # [rad/s]: far into the ball within the period
    assert not guard.check(obs, None, qdot, d0).safe
    held, resolves, scale = guard.guarded(obs, None, qdot, d0, lambda check: None)
    assert resolves == 1 and scale in SCALES and scale < 1
    assert guard.check(obs, None, held, d0).safe
    bigger = [s for s in SCALES if s > scale]
    assert all(not guard.check(obs, None, s * qdot, d0).safe for s in bigger)


def test_a_pair_far_from_its_floor_skips_the_check():
    sc = load_scenario("cluttered")
    guard = PeriodGuard(sc.world, SAFETY)
    q = sc.q0
    obs = observe(sc, 0.0, q, q)
    d0 = sc.world.distances(q).distance
    assert not guard.may_fall_short(obs, np.zeros(sc.robot.dof), np.maximum(d0, 0.5))
    assert guard.may_fall_short(obs, np.full(sc.robot.dof, 5.0), d0)


@pytest.mark.parametrize("name", ["cluttered", "panda_pick", "crossing"])
def test_clearance_kernel_equals_the_numpy_sdfs(name):
    sc = load_scenario(name)
    Q = sc.robot.random_configurations(np.random.default_rng(3), 3)
    kernel = ClearanceKernel(sc.world, 3)
    np.testing.assert_allclose(kernel(Q), sc.world.distances_batch(Q, method="analytic"), atol=1e-9)
    poses = sc.world.poses_at(2.0)
    poses[:, :, 3] += 0.05
    np.testing.assert_allclose(
        kernel(Q, poses), sc.world.placed(poses).distances_batch(Q, method="analytic"), atol=1e-9
    )


def test_tighten_activates_a_row_the_dampers_left_out():
    """A pair outside d_i has a zero row; a stage short of its floor gives it the distance gradient
    and the bound that the stage's missed distance asks for (the QP's rows, slack columns apart)."""
    from redopt.period_guard import STAGE_FRACTIONS, Check

    K, n, h = 2, 3, 0.03
    d0 = np.array([0.2, 0.05])
    gradient = np.array([[0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # d distance / dq of pair 1
    velocity = np.tile([[0.5, 0.0, 0.0]], (len(STAGE_FRACTIONS), 1))  # toward the body at 0.5 m/s
    distance = np.tile(d0, (len(STAGE_FRACTIONS), 1))
    distance[:, 1] = d0[1] - STAGE_FRACTIONS * h * 0.5 - 0.04  # 4 cm more than the linear prediction
    floor = np.full_like(distance, SAFETY)
    check = Check(distance, floor, distance < floor - 1e-4, velocity)
    rows, bound, active = np.zeros((3 * K, n)), np.full(3 * K, 1e9), np.zeros(3 * K, dtype=bool)
    PeriodGuard.tighten(check, d0, gradient, h, rows, bound, active)
    np.testing.assert_array_equal(rows[1], [1.0, 0.0, 0.0])  # n^T J = -gradient
    assert active[1] and not active[0] and not rows[0].any()
    # the worst stage (the end, c = 1): (d0 - d_s - missed) / h with missed = 0.04 m
    assert bound[1] == pytest.approx(min((d0[1] - SAFETY - 0.04) / (c * h) for c in STAGE_FRACTIONS))
