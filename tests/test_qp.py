"""QP resolver: agreement with the pseudo-inverse, every backend, collision rows, limits, fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import free_scene

import redopt
from redopt import registry
from redopt.manipulability import damped_pinv
from redopt.resolved_rate import ResolvedRateLaw
from redopt.scenario import load_scenario
from redopt.simulate import observe, simulate
from solvers.qp import DAQPBackend, installed_backends


def _step(resolver, sc, t=3.0, q=None):
    resolver.reset(sc, np.random.default_rng(0))
    q = sc.q0 if q is None else q
    obs = observe(sc, t, q, q)
    cmd = resolver.step(obs)
    return obs, cmd, cmd.evaluate(t, np.asarray(q))


def test_qp_equals_pinv_without_obstacles_or_active_limits():
    sc = free_scene()
    obs, cmd, qdot = _step(registry.make("qp", objective="none"), sc)
    J = sc.robot.hand_jacobian(obs.q)
    rdot = obs.target_velocity + sc.kp * (obs.target - sc.robot.hand_position(obs.q))
    # the slack makes the QP the pseudo-inverse damped by w_q / w_s = 1e-6 (exactly) ...
    np.testing.assert_allclose(qdot, J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), rdot), atol=1e-7)
    # ... which is the damped pseudo-inverse step to 2e-5 relative
    np.testing.assert_allclose(qdot, damped_pinv(J) @ rdot, rtol=2e-5, atol=1e-7)
    assert cmd.info["qp_fallback"] == 0 and cmd.info["qp_active_collisions"] == 0


@pytest.mark.parametrize("backend", installed_backends())
def test_every_backend_gives_the_same_step(backend):
    sc = load_scenario("cluttered")
    q = load_scenario("cluttered").q0
    ref = _step(registry.make("qp", backend="daqp", hold=True), sc, t=6.0, q=q)[2]
    _, cmd, qdot = _step(registry.make("qp", backend=backend, hold=True), sc, t=6.0, q=q)
    assert cmd.info["qp_fallback"] == 0, f"{backend} failed (status {cmd.info['qp_status']})"
    np.testing.assert_allclose(qdot, ref, atol=2e-4)


def test_unknown_backend_lists_installed_and_install_line():
    with pytest.raises(
        redopt.UnknownNameError,
        match=r"backend: unknown value 'nope'; allowed: .*'daqp'.*Install more with: pip install",
    ):
        registry.make("qp", backend="nope")


def test_active_collision_constraint_holds_after_the_step():
    sc = load_scenario("cluttered")
    run = simulate(dataclasses.replace(sc, duration=8.0), registry.make("qp", hold=True))
    d = run["distance"]
    assert run.info["qp_active_collisions"].max() > 0
    # wherever a pair was within the influence distance, it stays clear after the step
    assert d.min() > 0
    assert redopt.metrics(run)["collision_steps"] == 0


def test_start_beyond_a_joint_limit_is_feasible():
    sc = free_scene()
    q = sc.q0.copy()
    q[3] = sc.robot.upper[3] + 0.05  # 0.05 rad past the elbow's limit
    _, cmd, qdot = _step(registry.make("qp", objective="none", hold=True), sc, q=q)
    assert cmd.info["qp_fallback"] == 0
    assert qdot[3] < 0  # the damper drives the joint back


def test_solver_failure_falls_back_and_is_counted(monkeypatch):
    sc = free_scene()
    r = registry.make("qp", objective="none", hold=True)
    r.reset(sc, np.random.default_rng(0))
    monkeypatch.setattr(r._backend, "_solve", lambda problem: (_ for _ in ()).throw(RuntimeError("solver crashed")))
    obs = observe(sc, 3.0, sc.q0, sc.q0)
    cmd = r.step(obs)
    assert cmd.info["qp_fallback"] == 1 and cmd.info["qp_status"] == 3 and np.all(np.isfinite(cmd.qdot))
    J = sc.robot.hand_jacobian(obs.q)
    rdot = obs.target_velocity + sc.kp * (obs.target - sc.robot.hand_position(obs.q))
    np.testing.assert_allclose(cmd.qdot, damped_pinv(J) @ rdot, atol=1e-9)


@pytest.mark.parametrize("scn", ["straight", "curve", "cluttered"])
def test_tracks_without_collisions_and_raises_amsip(scn, pinv_runs):
    # measured: RMS 1.5e-7 / 1.6e-7 / 2.5e-6 m; AMSIP +1.1 % / +1.1 % / +1.8 % over pinv
    sc = load_scenario(scn)
    m = redopt.metrics(simulate(sc, registry.make("qp")))
    base = redopt.metrics(pinv_runs[scn])
    assert m["status"] == "ok" and m["tracking_rms_m"] < 1e-4 and m["collision_steps"] == 0
    assert m["amsip_mean"] >= base["amsip_mean"]
    if scn == "cluttered":  # pinv's forearm passes through the ball
        assert base["collision_steps"] > 0 and m["min_clearance_m"] > base["min_clearance_m"]


def test_the_law_at_t_is_the_qp_step():
    sc = load_scenario("cluttered")
    r = registry.make("qp")
    r.reset(sc, np.random.default_rng(0))
    obs = observe(sc, 5.0, sc.q0, sc.q0)
    cmd = r.step(obs)
    full = ResolvedRateLaw(obs, sc.kp, lambda t, q: cmd.law.at_start, task_offset=cmd.law.task_offset)
    np.testing.assert_allclose(cmd.evaluate(obs.t, obs.q), full(obs.t, obs.q), atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"objective": "volume"}, "objective"),
        ({"safety_distance": 0.2, "influence_distance": 0.1}, "safety_distance: expected less than"),
        ({"joint_margin": 0.5}, "joint_margin: expected less than"),
        ({"slack_weight": 0}, "slack_weight"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(redopt.RedoptError, match=match):
        registry.make("qp", **kwargs)


def test_solver_failures_inside_a_run_fall_back_without_failing_the_case(monkeypatch):
    calls = {"n": 0}
    real = DAQPBackend._solve

    def flaky(self, problem):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            raise RuntimeError("injected solver failure")
        return real(self, problem)

    monkeypatch.setattr(DAQPBackend, "_solve", flaky)
    sc = dataclasses.replace(load_scenario("straight"), duration=1.5)
    run = simulate(sc, registry.make("qp"))
    m = redopt.metrics(run)
    assert m["status"] == "ok" and m["steps"] == 50
    assert run.info["qp_fallback"].sum() == 16  # every third of 50 solves
    assert run.info["qp_fallbacks_total"][-1] == 16
    assert m["tracking_rms_m"] < 1e-4
