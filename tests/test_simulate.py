"""Simulation loop: RK4 accuracy, plants, limits, failure handling, run save/load.

Numerical edge cases: singular configurations, a target at the workspace boundary, an obstacle
touching a link at t = 0. Every built-in resolver must keep its output finite (the damped
pseudo-inverse of docs/method.md is what keeps it so)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

import redopt
from redopt import registry
from redopt.plant import Ideal, ServoLag, make_plant
from redopt.resolver import Command, Resolver
from redopt.run import Run
from redopt.scenario import scenario_from_dict
from redopt.simulate import rk4_step, simulate


def test_rk4_matches_exact_linear_solution():
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    x0 = np.array([1.0, 0.0])
    h, x = 0.03, x0
    for _ in range(100):
        x = rk4_step(lambda t, y: A @ y, 0.0, x, h)
    np.testing.assert_allclose(x, expm(A * 3.0) @ x0, atol=2e-6)  # global error O(h^4)


def test_rk4_is_fourth_order():
    f = lambda t, y: np.array([np.cos(t) * y[0]])  # noqa: E731
    exact = np.exp(np.sin(1.0))
    errs = []
    for n in (10, 20):
        y = np.array([1.0])
        for k in range(n):
            y = rk4_step(f, k / n, y, 1 / n)
        errs.append(abs(y[0] - exact))
    assert 14 < errs[0] / errs[1] < 18  # 2^4 = 16


class Constant(Resolver):
    """Holds a constant joint velocity."""

    name = "constant"

    def __init__(self, speed: float = 0.1, joint: int = 0) -> None:
        self.speed = speed
        self.joint = joint

    def step(self, obs):
        u = np.zeros(obs.robot.dof)
        u[self.joint] = self.speed
        return Command(qdot=u, info={"u": u})


def test_ideal_plant_integrates_constant_velocity(straight):
    run = simulate(straight, Constant(0.1), seed=0)
    assert run.status == "ok" and run.steps == straight.steps == 333
    np.testing.assert_allclose(run["q"][-1, 0] - run["q"][0, 0], 0.1 * 0.03 * 332, atol=1e-12)
    assert run.info["u"].shape == (333, 7)


def test_servo_lag_first_order_step_response(straight):
    sc = dataclasses.replace(straight, duration=0.6)
    run = simulate(sc, Constant(0.2), plant=ServoLag(tau=0.05))
    t = run["t"]
    expected = 0.2 * (t - 0.05 * (1 - np.exp(-t / 0.05)))  # q(t) of v' = (u - v)/tau from rest
    np.testing.assert_allclose(run["q"][:, 0] - run["q"][0, 0], expected, atol=2e-5)  # RK4, h / tau = 0.6


def test_servo_lag_second_order_lags_more(straight):
    sc = dataclasses.replace(straight, duration=0.3)
    q1 = simulate(sc, Constant(0.2), plant=ServoLag(0.05, 1)).q_final
    q2 = simulate(sc, Constant(0.2), plant=ServoLag(0.05, 2)).q_final
    assert q2[0] < q1[0]


def test_velocity_and_position_limits_are_enforced(straight):
    run = simulate(dataclasses.replace(straight, duration=0.3), Constant(10.0))
    assert np.all(np.abs(run["qdot"]) <= straight.robot.velocity_limit + 1e-12)
    assert redopt.metrics(run)["limit_hits"] == run.steps
    far = simulate(dataclasses.replace(straight, duration=6.0), Constant(3.0, joint=1))
    assert far["q"][:, 1].max() <= straight.robot.upper[1] + 1e-12
    assert redopt.metrics(far)["limit_hits"] > 0


class Faulty(Resolver):
    """Fails at a chosen step in a chosen way."""

    name = "faulty"

    def __init__(self, mode: str = "raise", at: int = 5) -> None:
        self.mode = mode
        self.at = at
        self.calls = 0

    def step(self, obs):
        self.calls += 1
        if self.calls <= self.at:
            return Command(qdot=np.zeros(obs.robot.dof))
        if self.mode == "raise":
            raise RuntimeError("boom")
        if self.mode == "nan":
            return Command(qdot=np.full(obs.robot.dof, np.nan))
        if self.mode == "shape":
            return Command(qdot=np.zeros(3))
        if self.mode == "law_nan":
            return Command(law=lambda t, q: np.full(7, np.inf) if t > obs.t else np.zeros(7))
        return "not a command"


@pytest.mark.parametrize(
    "mode, reason",
    [
        ("raise", "RuntimeError: boom"),
        ("nan", "not finite"),
        ("shape", r"expected a joint velocity of shape \(7,\), got shape \(3,\)"),
        ("law_nan", "not finite"),
        ("type", "step returned str, expected a Command"),
    ],
)
def test_failing_resolver_ends_run_and_keeps_log(straight, mode, reason):
    run = simulate(straight, Faulty(mode, at=5))
    assert run.status == "failed"
    assert "t = 0.150 s" in run.reason
    import re

    assert re.search(reason, run.reason)
    assert run.steps == 5 and run["q"].shape == (5, 7)
    m = redopt.metrics(run)
    assert m["status"] == "failed" and m["steps"] == 5 and np.isfinite(m["tracking_rms_m"])


def test_time_limit(straight):
    run = simulate(straight, Constant(0.0), time_limit=1e-9)
    assert run.status == "failed" and "time limit" in run.reason and run.steps == 1


def test_observation_is_read_only_and_no_peeking(straight):
    seen = {}

    class Peek(Resolver):
        name = "peek"

        def step(self, obs):
            seen["writable"] = obs.q.flags.writeable
            try:
                obs.target_at(obs.t + 100.0)
            except redopt.RedoptError as e:
                seen["error"] = str(e)
            return Command(qdot=np.zeros(7))

    simulate(dataclasses.replace(straight, duration=0.03, window=1.0), Peek())
    assert seen["writable"] is False and "beyond the visibility window" in seen["error"]


def test_run_save_load_roundtrip(straight, tmp_path):
    run = simulate(dataclasses.replace(straight, duration=0.3), Constant(0.1))
    run.save(tmp_path / "r")
    back = Run.load(tmp_path / "r")
    assert back.meta() == run.meta()
    assert back.scenario_source == straight.source and redopt.load_scenario(back.scenario_source).name == "straight"
    for k, v in run.arrays.items():
        np.testing.assert_array_equal(back.arrays[k], v)
    np.testing.assert_array_equal(back.q_final, run.q_final)
    assert redopt.metrics(back) == redopt.metrics(run)
    with pytest.raises(redopt.ConfigError, match="not a run directory"):
        Run.load(tmp_path / "missing")


def test_make_plant_errors():
    assert isinstance(make_plant("ideal"), Ideal)
    with pytest.raises(redopt.UnknownNameError, match="valid plants: ideal, servo_lag"):
        make_plant("rigid")
    with pytest.raises(redopt.UnknownNameError, match="unknown parameter"):
        make_plant("servo_lag", zeta=1)
    with pytest.raises(redopt.ValueRangeError, match="plant.tau"):
        ServoLag(tau=-1)
    with pytest.raises(redopt.ValueRangeError, match="plant.order: expected 1 or 2"):
        ServoLag(order=3)


def test_held_sampling_evaluates_every_command_once_and_holds_it():
    """Under the sampling rule "held" a law is evaluated at (t, q(t)) only: the QP's law then gives
    the run of the QP's own held q_dot, bit for bit; under "continuous" it does not."""
    from redopt import registry

    sc = dataclasses.replace(redopt.load_scenario("cluttered"), duration=1.5)
    held = simulate(sc, registry.make("qp"), sampling="held")
    hold = simulate(sc, registry.make("qp", hold=True))
    law = simulate(sc, registry.make("qp"))
    np.testing.assert_array_equal(held["q"], hold["q"])
    assert held.sampling == "held" and law.sampling == "continuous"
    assert not np.array_equal(law["q"], hold["q"])
    from_file = dataclasses.replace(sc, sampling="held")
    np.testing.assert_array_equal(simulate(from_file, registry.make("qp"))["q"], hold["q"])
    with pytest.raises(redopt.UnknownNameError, match="sampling: unknown value 'zoh'; allowed: continuous, held"):
        simulate(sc, registry.make("qp"), sampling="zoh")


def test_a_scenario_file_names_its_sampling_rule():
    from redopt.scenario import scenario_from_dict

    data = {"name": "s", "q0_deg": [0, 30, 0, 60, 0, 45, 0]}
    data["path"] = {"type": "segment", "start": [0.55, -0.3, 0.35], "end": [0.55, 0.3, 0.35], "duration": 2.0}
    assert scenario_from_dict(data, "s.toml").sampling == "continuous"
    assert scenario_from_dict({**data, "sampling": "held"}, "s.toml").sampling == "held"
    with pytest.raises(redopt.UnknownNameError, match=r"s.toml: sampling: .*'zoh'.*continuous.*held"):
        scenario_from_dict({**data, "sampling": "zoh"}, "s.toml")


def test_a_held_run_replays_under_its_own_rule(tmp_path):
    """``replay`` simulates a run under the sampling rule it recorded, not the file's."""
    from redopt import registry
    from redopt.replay import check_reproduced, replay

    sc = dataclasses.replace(redopt.load_scenario("cluttered"), duration=0.3)
    run = simulate(sc, registry.make("qp"), sampling="held")
    run.scenario_source = "cluttered"
    again = replay(run)
    assert again.sampling == "held"
    check_reproduced(run, again)


BUILTIN = ("pinv", "gradient", "multipreview", "predictive", "qp", "mpc")

PA10 = redopt.pa10()

SHOULDER = np.array([0.0, 0.0, 0.317])


def _scene(name, q0_deg, end, bodies=(), **extra):
    """A 0.6 s straight path from where q0 puts the hand to ``end`` [m]."""
    start = PA10.hand_position(np.deg2rad(q0_deg))
    return scenario_from_dict(
        {
            "name": name,
            "q0_deg": list(q0_deg),
            "duration": 0.6,
            "path": {"type": "segment", "start": start.tolist(), "end": list(end), "duration": 0.6},
            "bodies": list(bodies),
            **extra,
        },
        name,
    )


def _stretched():
    # q = 0: the arm points straight up (rank 2); the hand is pulled down and sideways
    return _scene("stretched", [0] * 7, [0.15, 0.05, 1.25])


def _elbow_straight():
    # elbow and wrist joints at zero: the arm is a straight line at 40 deg, the hand moves inwards
    q0 = [10, 40, 0, 0, 0, 0, 0]
    hand = PA10.hand_position(np.deg2rad(q0))
    return _scene("elbow_straight", q0, (hand + 0.05 * (SHOULDER - hand) / np.linalg.norm(SHOULDER - hand)).tolist())


def _boundary():
    # a target 0.995 of the 1.0 m shoulder-to-flange reach away
    direction = np.array([1.0, 0.2, 0.3]) / np.linalg.norm([1.0, 0.2, 0.3])
    return _scene("boundary", [0, 40, 0, 50, 0, 30, 0], (SHOULDER + 0.995 * direction).tolist())


def _touching():
    # a ball touching the upper arm at t = 0 (the elbow is at (0.225, 0, 0.707) at q0)
    q0 = [0, 30, 0, 60, 0, 45, 0]
    hand = PA10.hand_position(np.deg2rad(q0))
    elbow = PA10.point_positions(np.deg2rad(q0))[0]
    ball = {"name": "ball", "shape": "sphere", "radius": 0.05, "position": (elbow + [0.0, 0.11, 0.0]).tolist()}
    # a contact at the start: refused by default, so the scene says it means it
    return _scene("touching", q0, (hand + [0.0, 0.08, 0.0]).tolist(), [ball], allow_start_in_collision=True)


SCENES = {"stretched": _stretched, "elbow_straight": _elbow_straight, "boundary": _boundary, "touching": _touching}


@pytest.fixture(scope="module")
def scenes():
    return {name: make() for name, make in SCENES.items()}


def test_the_edge_cases_are_what_they_claim(scenes):
    s_min = {k: np.linalg.svd(sc.robot.hand_jacobian(sc.q0), compute_uv=False)[-1] for k, sc in scenes.items()}
    assert s_min["stretched"] < 1e-9 and s_min["elbow_straight"] < 1e-9
    b = scenes["boundary"]
    assert np.linalg.norm(b.trajectory.position(1.0) - SHOULDER) == pytest.approx(0.995, abs=1e-6)
    t = scenes["touching"]
    assert t.world.distances(t.q0).distance.min() < 0.002


@pytest.mark.parametrize("scene", list(SCENES))
@pytest.mark.parametrize("name", BUILTIN)
def test_outputs_stay_finite(scenes, scene, name):
    run = simulate(scenes[scene], registry.make(name), seed=0)
    assert run.status == "ok", run.reason
    for key in ("qdot", "q", "amsi", "amsip", "omega"):
        assert np.all(np.isfinite(run[key])), f"{name} on {scene}: non-finite {key}"
    assert np.all(np.abs(run["qdot"]) <= PA10.velocity_limit + 1e-12)
