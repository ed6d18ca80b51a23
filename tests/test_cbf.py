"""cbf: the safety filter against independent truth: its barrier rows against finite differences
of the numpy SDF distances, its answer against quadprog on the same QP, the nominal command untouched
where nothing is near, and pinv's collisions on cluttered removed."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from conftest import Needy, fd_jacobian, free_scene

import redopt
from redopt import registry
from redopt.errors import ConfigError, UnknownNameError, ValueRangeError
from redopt.scenario import load_scenario
from redopt.simulate import observe, simulate
from solvers.cbf import parse_nominal


def _near_the_ball(sc: redopt.Scenario, rng) -> np.ndarray:
    """A configuration of cluttered with some pair within the filter's influence distance, apart."""
    for _ in range(2000):
        q = np.clip(sc.q0 + rng.normal(0, 0.4, sc.robot.dof), sc.robot.lower, sc.robot.upper)
        d = sc.world.distances(q).distance
        if 0.01 < d.min() < 0.1:
            return q
    raise AssertionError("no configuration near a body")


def test_where_nothing_is_near_the_nominal_command_passes_unchanged():
    sc = free_scene()
    cbf, pinv = registry.make("cbf", nominal="pinv"), registry.make("pinv")
    for r in (cbf, pinv):
        r.reset(sc, np.random.default_rng(0))
    obs = observe(sc, 1.0, sc.q0, sc.q0)
    mine, theirs = cbf.step(obs), pinv.step(obs)
    for t, q in ((obs.t, obs.q), (obs.t + 0.01, obs.q + 0.01)):  # the law itself, not a held velocity
        np.testing.assert_array_equal(mine.evaluate(t, q), theirs.evaluate(t, q))


def test_the_barrier_rows_are_the_distances_derivatives(rng):
    sc = load_scenario("cluttered")
    cbf = registry.make("cbf", nominal="pinv", alpha=3.0)
    cbf.reset(sc, np.random.default_rng(0))
    q = _near_the_ball(sc, rng)
    G, b, active = cbf.barrier_rows(observe(sc, 1.0, q, q))
    d = sc.world.distances(q).distance
    assert active.any()
    grad = fd_jacobian(lambda x: sc.world.distances(x).distance, q, h=1e-6)
    np.testing.assert_allclose(-G[active], grad[active], atol=1e-5)  # G u <= b: -grad d . u <= alpha h
    np.testing.assert_allclose(b[active], 3.0 * (d[active] - cbf.safety_distance), atol=1e-9)


def test_the_filtered_velocity_is_the_nearest_safe_one(rng):
    """The filter's answer against quadprog (Goldfarb-Idnani, another dual active set) on the same
    QP (min |u - u_nom|^2, G u <= b, speed limits): the same velocity; every active barrier holds."""
    sc = load_scenario("cluttered")
    cbf = registry.make("cbf", nominal="pinv", alpha=2.0, keep_task=False)
    cbf.reset(sc, np.random.default_rng(0))
    pinv = registry.make("pinv")
    pinv.reset(sc, np.random.default_rng(0))
    checked = 0
    for _ in range(20):
        q = _near_the_ball(sc, rng)
        obs = observe(sc, 1.0, q, q)
        u_nom = pinv.step(obs).evaluate(obs.t, q)
        G, b, active = cbf.barrier_rows(obs)
        u = cbf.step(obs).evaluate(obs.t, q)
        v = sc.robot.velocity_limit
        P = np.eye(sc.robot.dof)
        truth = qpsolvers.solve_qp(P, -u_nom, G[active], b[active], lb=-v, ub=v, solver="quadprog")
        if truth is None:
            continue
        assert np.all(G[active] @ u <= b[active] + 1e-8)
        np.testing.assert_allclose(u, truth, atol=1e-8)
        checked += 1
    assert checked >= 10


def test_keep_task_keeps_the_hand_velocity_and_changes_the_null_space_first(pinv_runs):
    """keep_task: the barriers, then J u = J u_nom, then u = u_nom, as priorities. On the states of
    pinv's run on cluttered near the ball: against quadprog with the hand's deviation weighed 1e8
    times the rest (the priorities' limit); the hand velocity kept where the plain filter (every
    direction alike) gives some of it up."""
    sc, run = load_scenario("cluttered"), pinv_runs["cluttered"]
    near = np.flatnonzero(
        (np.asarray(run["distance"]).min(axis=1) > 0.006) & (np.asarray(run["distance"]).min(axis=1) < 0.1)
    )
    filters = [registry.make("cbf", nominal="pinv", alpha=2.0, keep_task=keep) for keep in (True, False)]
    pinv = registry.make("pinv")
    for r in (*filters, pinv):
        r.reset(sc, np.random.default_rng(0))
    given_up = 0
    for k in near[:: max(1, len(near) // 12)]:
        q = np.asarray(run["q"])[k]
        obs = observe(sc, float(np.asarray(run["t"])[k]), q, q)
        u_nom = pinv.step(obs).evaluate(obs.t, q)
        G, b, active = filters[0].barrier_rows(obs)
        u, plain = (f.step(obs).evaluate(obs.t, q) for f in filters)
        J, v = sc.robot.hand_jacobian(q), sc.robot.velocity_limit
        P = np.eye(sc.robot.dof) + 1e8 * J.T @ J
        truth = qpsolvers.solve_qp(P, -P @ u_nom, G[active], b[active], lb=-v, ub=v, solver="quadprog")
        assert np.all(G[active] @ u <= b[active] + 1e-8)
        np.testing.assert_allclose(u, truth, atol=1e-5)
        np.testing.assert_allclose(J @ u, J @ u_nom, atol=1e-9)  # the hand's velocity as pinv commands it
        given_up += bool(np.linalg.norm(J @ (plain - u_nom)) > 1e-4)
    assert given_up  # the plain filter changes the hand's velocity on some of these states


def test_the_filter_removes_pinvs_collisions_on_cluttered(pinv_runs):
    m = redopt.metrics(simulate(load_scenario("cluttered"), registry.make("cbf", nominal="pinv")))
    assert redopt.metrics(pinv_runs["cluttered"])["collision_steps"] > 0
    assert m["status"] == "ok" and m["collision_steps"] == 0 and m["tracking_rms_m"] < 1e-3


@pytest.mark.parametrize(
    "nominal, error, match",
    [
        ("nope", UnknownNameError, "nope"),
        ("cbf", ConfigError, "cannot filter itself"),
        ("gradient(gain=-1)", ValueRangeError, "gain"),
        ("gradient(gian=1)", ConfigError, "gain, kp"),
        ("gradient(gain)", ConfigError, "key=value"),
        ("(", ConfigError, "a label like"),
    ],
)
def test_a_bad_nominal_is_one_line_naming_it(nominal, error, match):
    with pytest.raises(error, match=match):
        registry.make("cbf", nominal=nominal)


def test_a_nominal_label_carries_its_settings():
    assert parse_nominal("gradient(gain=50, kp=10)") == ("gradient", {"gain": 50.0, "kp": 10.0})
    assert parse_nominal(" pinv ") == ("pinv", {})


def test_a_nominal_whose_modules_are_missing_is_refused_with_the_install_line():
    with registry.using(Needy), pytest.raises(ConfigError, match="needs no_such_module_for_redopt.*pip install needy"):
        registry.make("cbf", nominal="needy")
