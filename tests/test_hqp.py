"""hqp: the QP's rows as strict priorities. Equal to the pseudo-inverse with the null-space AMSIP
gradient (the gradient resolver, another code path) where nothing is active; clear of the bodies
where pinv is not; its settings those of the problem it solves (no weights, no backend)."""

from __future__ import annotations

import numpy as np
from conftest import free_scene

import redopt
from redopt import registry
from redopt.scenario import load_scenario
from redopt.simulate import observe, simulate


def test_with_nothing_active_it_commands_the_gradient_projection(rng):
    """hqp's q_dot at t = J^+ v + (I - J^+ J) 200 grad AMSIP, the gradient resolver's (Liegeois),
    whose gradient comes from another kernel: they agree to the kernels' round-off."""
    sc = free_scene()
    hqp, gradient = registry.make("hqp"), registry.make("gradient")
    for r in (hqp, gradient):
        r.reset(sc, np.random.default_rng(0))
    for _ in range(4):
        q = sc.q0 + rng.normal(0, 0.05, sc.robot.dof)
        obs = observe(sc, 2.0, q, q)
        problem = hqp.problem(obs)
        inside = (problem.lb[: problem.n] < -1e-6) & (problem.ub[: problem.n] > 1e-6)
        assert not problem.active.any() and inside.all()  # no body, no joint near its limit
        mine, theirs = hqp.step(obs).evaluate(obs.t, q), gradient.step(obs).evaluate(obs.t, q)
        np.testing.assert_allclose(mine, theirs, rtol=1e-7, atol=1e-9)


def test_its_settings_are_the_problems_not_the_weighted_qps():
    names = set(registry.get("hqp").parameters())
    assert {"influence_distance", "safety_distance", "objective", "gain", "guard"} <= names
    assert not names & {"backend", "velocity_weight", "slack_weight"}
    assert {"backend", "velocity_weight", "slack_weight"} <= set(registry.get("qp").parameters())


def test_on_cluttered_it_tracks_and_keeps_clear_where_pinv_collides(pinv_runs):
    sc = load_scenario("cluttered")
    m = redopt.metrics(simulate(sc, registry.make("hqp")))
    base = redopt.metrics(pinv_runs["cluttered"])
    assert base["collision_steps"] > 0
    assert m["status"] == "ok" and m["collision_steps"] == 0 and m["tracking_rms_m"] < 1e-4
    assert m["min_clearance_m"] > 0.004  # the dampers' 5 mm, within the RK4 stages' slack
