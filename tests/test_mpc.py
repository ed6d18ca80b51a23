"""The CasADi receding-horizon resolver: agreement with the pseudo-inverse, constraints,
repeatability, warm start, fallback, tracking."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import free_scene

import redopt
from redopt import compiled, registry
from redopt.manipulability import damped_pinv
from redopt.scenario import load_scenario
from redopt.simulate import observe, simulate


def _first(sc, q=None, t=2.0, **params):
    """The first command at (t, q); IPOPT unless ``params`` name another solver."""
    r = registry.make("mpc", **{"solver": "ipopt", **params})
    r.reset(sc, np.random.default_rng(0))
    q = sc.q0 if q is None else q
    obs = observe(sc, t, q, q)
    return r, obs, r.step(obs)


def test_first_control_matches_the_pinv_tracking_step():
    sc = free_scene(1.0)
    q = redopt.ik.solve_position(sc.robot, sc.trajectory.position(2.0), sc.q0, iterations=200, tol=1e-10).q
    J = sc.robot.hand_jacobian(q)
    target_step = (sc.trajectory.position(2.0 + sc.h) - sc.robot.hand_position(q)) / sc.h
    pinv_step = damped_pinv(J) @ target_step  # |pinv_step| is about 0.08 rad/s here
    # the null-space part of the optimum is set by an effort weight of 1e-6: it needs a tight tolerance
    # (and no Hessian damping: it changes the solver's path, not the optimum, but at this effort weight it
    # would dominate the null space's curvature and stop IPOPT farther from the optimum there)
    plain = {"index_weight": 0.0, "effort_weight": 1e-6, "smooth_weight": 0.0, "early_stop": False}
    plain["hessian_damping"] = 0.0
    plain["solver_options"] = {"ipopt.tol": 1e-10}
    # one step of horizon, no AMSI, effort only: the minimum-norm step onto the next target
    _, _, one = _first(sc, q=q, horizon=1, **plain)
    np.testing.assert_allclose(one.qdot, pinv_step, atol=1e-3)  # measured: 1.2e-4 rad/s
    # ten steps: the same hand motion; the null-space part is spread over the horizon (measured 6e-3 rad/s apart)
    _, _, ten = _first(sc, q=q, **plain)
    assert ten.info["mpc_failed"] == 0 and one.info["mpc_failed"] == 0
    np.testing.assert_allclose(J @ ten.qdot, target_step, atol=1e-3)


def test_repeated_solve_gives_the_same_answer():
    sc = free_scene(1.0)
    a = _first(sc)[2].qdot
    b = _first(sc)[2].qdot
    np.testing.assert_array_equal(a, b)


def test_warm_start_reduces_iterations():
    sc = free_scene(1.0)
    r, obs, cold = _first(sc)
    q_next = obs.q + sc.h * cold.qdot
    warm = r.step(observe(sc, obs.t + sc.h, q_next, obs.q))
    assert warm.info["mpc_iterations"] < cold.info["mpc_iterations"]


def test_constraints_hold_on_the_solution():
    sc = dataclasses.replace(load_scenario("cluttered"), duration=0.6)
    run = simulate(sc, registry.make("mpc"))
    assert run.status == "ok"
    assert np.all(np.abs(run["qdot"]) <= sc.robot.velocity_limit + 1e-9)
    assert np.all(sc.robot.within_limits(run["q"]))
    assert run["distance"].min() > 0


@pytest.mark.parametrize("solver", ["ipopt", "rti"])
def test_failed_solve_falls_back_and_is_counted(monkeypatch, solver):
    sc = free_scene(1.0)
    r = registry.make("mpc", solver=solver)
    r.reset(sc, np.random.default_rng(0))

    def broken(*args, **kwargs):
        raise RuntimeError("injected NLP failure")

    monkeypatch.setattr(r, "_nlp", broken)
    obs = observe(sc, 0.0, sc.q0, sc.q0)
    cmd = r.step(obs)
    assert cmd.info["mpc_failed"] == 1 and cmd.info["mpc_failures_total"] == 1 and np.all(np.isfinite(cmd.qdot))


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod", "rti"])
def test_tracks_the_straight_path(solver):
    sc = dataclasses.replace(load_scenario("straight"), duration=1.5)
    run = simulate(sc, registry.make("mpc", solver=solver))
    m = redopt.metrics(run)
    assert m["status"] == "ok" and m["tracking_rms_m"] < 5e-4 and m["collision_steps"] == 0
    assert run.info["mpc_failed"].sum() == 0


def test_a_late_solve_uses_the_shifted_plan():
    sc = free_scene(1.0)
    r, obs, first = _first(sc)
    late = registry.make("mpc", solver="ipopt", time_limit=1e-9)
    late.reset(sc, np.random.default_rng(0))
    late.warm_start(*r.plan)  # a previous plan to fall back on
    q_next = obs.q + sc.h * first.qdot
    cmd = late.step(observe(sc, obs.t + sc.h, q_next, obs.q))
    assert cmd.info["mpc_failed"] == 1
    np.testing.assert_allclose(cmd.qdot, np.clip(r.plan[1][:, 1], -sc.robot.velocity_limit, sc.robot.velocity_limit))
    with pytest.raises(redopt.ShapeError, match="warm_start: expected X"):
        late.warm_start(r.plan[0][:, 1:], r.plan[1])


@pytest.mark.parametrize(
    "kwargs, kind, match",
    [
        ({"horizon": 0}, redopt.ValueRangeError, "horizon"),
        (
            {"solver": "fatrop"},
            redopt.UnknownNameError,
            "solver: unknown value 'fatrop'; allowed: 'ipopt', 'sqpmethod'",
        ),
        ({"time_limit": 0}, redopt.ValueRangeError, r"time_limit: expected a finite number in \(0, 3600\] s"),
        ({"objective": "volume"}, redopt.UnknownNameError, "objective"),
        ({"hessian": "bfgs"}, redopt.UnknownNameError, "hessian"),
        (
            {"safety_distance": 0.2},
            redopt.ValueRangeError,
            r"safety_distance: expected less than influence_distance \(0.1 m\), got 0.2 m",
        ),
    ],
)
def test_bad_settings(kwargs, kind, match):
    with pytest.raises(kind, match=match):
        registry.make("mpc", **kwargs)


@pytest.mark.parametrize("scn", ["straight", "curve", "cluttered"])
@pytest.mark.parametrize("solver", ["ipopt", "rti"])
def test_tracks_without_collisions(scn, solver, pinv_runs):
    # measured: ipopt RMS 1.2 / 0.7 / 2.6 um, AMSIP +2.1 / +1.3 / +6.4 % over pinv; rti 5.6 / 6.0 /
    # 5.0 um, AMSIP +0.6 / +0.3 / -2.3 % (one damped SQP step a period pulls less: docs/resolvers.md)
    sc = load_scenario(scn)
    run = simulate(sc, registry.make("mpc", solver=solver))
    m, base = redopt.metrics(run), redopt.metrics(pinv_runs[scn])
    assert m["status"] == "ok" and m["tracking_rms_m"] < 5e-4 and m["collision_steps"] == 0
    assert run.info["mpc_failed"].sum() == 0
    if solver == "ipopt":
        assert m["amsip_mean"] >= base["amsip_mean"]


@pytest.mark.parametrize("params", [{"objective": "amsi"}, {"objective": "omega"}, {"hessian": "exact"}])
def test_other_objectives_and_hessians_solve_in_time(params):
    sc = dataclasses.replace(load_scenario("cluttered"), duration=0.6)
    run = simulate(sc, registry.make("mpc", **params))
    assert run.status == "ok" and run.info["mpc_failed"].sum() == 0
    assert redopt.metrics(run)["tracking_rms_m"] < 5e-4


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (or REDOPT_COMPILE=0)")
def test_compiled_nlp_gives_the_same_control():
    sc = free_scene(1.0)
    vm = _first(sc, horizon=2)[2]
    c = _first(sc, horizon=2, compile=True)[2]
    assert vm.info["mpc_failed"] == 0 and c.info["mpc_failed"] == 0
    np.testing.assert_allclose(c.qdot, vm.qdot, atol=1e-9)


def test_hessian_damping_changes_the_path_not_the_solution():
    # on cluttered with clearance rows active (t = 4.5 s), solved to a tight tolerance from the same
    # warm start: the damped Gauss-Newton Hessian reaches the undamped one's optimum
    sc = dataclasses.replace(load_scenario("cluttered"), duration=4.5)
    run = simulate(sc, registry.make("mpc", solver="ipopt", horizon=5))
    q, q_prev, t = run["q"][-1], run["q"][-2], float(run["t"][-1])
    # hard rows: the slacks' bound terms of soft ones move IPOPT's tight optimum by about 6e-8 rad/s
    tight = {"horizon": 5, "early_stop": False, "solver_options": {"ipopt.tol": 1e-10}, "soft_clearance": False}
    tight["solver"] = "ipopt"
    plans, steps = [], []
    for damping in (0.0, 0.03):
        r = registry.make("mpc", hessian_damping=damping, **tight)
        r.reset(sc, np.random.default_rng(0))
        X = np.tile(q[:, None], (1, 6))
        r.warm_start(X, np.zeros((sc.robot.dof, 5)))
        cmd = r.step(observe(sc, t, q, q_prev))
        assert cmd.info["mpc_failed"] == 0
        plans.append(r.plan[0])
        steps.append(cmd.qdot)
    assert np.abs(steps[0]).max() > 1e-2  # a real motion, not a trivial optimum
    np.testing.assert_allclose(steps[1], steps[0], atol=1e-8)  # measured 1e-11 (early-stopped: 1.3e-4 apart)
    np.testing.assert_allclose(plans[1], plans[0], atol=1e-8)


def test_soft_clearance_is_feasible_where_hard_rows_are_not():
    """A safety distance of 0.3 m on cluttered: no configuration one period away keeps every link
    that far from every body, so hard rows make the NLP infeasible; soft ones solve it, the slack
    saying by how much, and the plan moves the links away (the distance grows over the period)."""
    sc = dataclasses.replace(load_scenario("cluttered"), allow_start_in_collision=True)  # starts within 0.3 m
    q, t = sc.q0, 0.0
    far = {"safety_distance": 0.3, "influence_distance": 0.5, "guard": False, "max_iter": 300}
    cmds = {}
    for soft in (False, True):
        r = registry.make("mpc", solver="ipopt", soft_clearance=soft, **far)
        r.reset(sc, np.random.default_rng(0))
        cmds[soft] = r.step(observe(sc, t, q, q))
    hard, soft = cmds[False], cmds[True]
    assert hard.info["mpc_failed"] == 1
    d0 = sc.world.distances(q).distance.min()
    assert soft.info["mpc_failed"] == 0 and soft.info["clearance_slack"] > 0.1  # measured 0.2 m
    assert sc.world.distances(q + sc.h * soft.qdot).distance.min() > d0


def test_soft_rows_hold_exactly_where_they_can():
    """Where the hard rows are feasible the exact penalty gives their solution: no slack used."""
    sc = dataclasses.replace(load_scenario("cluttered"), duration=0.3)
    # IPOPT to a tight tolerance: the same optimum, not the same path
    tight = {"solver": "ipopt", "early_stop": False, "solver_options": {"ipopt.tol": 1e-10}}
    hard = simulate(sc, registry.make("mpc", soft_clearance=False, **tight))
    soft = simulate(sc, registry.make("mpc", soft_clearance=True, **tight))
    np.testing.assert_allclose(soft["q"], hard["q"], atol=1e-5)  # measured 1.5e-6 rad (a flat null space)
    assert soft.info["clearance_slack"].max() < 1e-6


def test_a_failed_solve_stops_short_of_a_body_instead_of_driving_on(monkeypatch, pinv_runs):
    """The fallback (the shifted plan's next control) would drive the forearm into the ball: the
    period guard scales it back so that no state of the period falls below d_s."""
    run = pinv_runs["cluttered"]
    k = int(np.flatnonzero(run["distance"].min(axis=1) < 0.006)[0])  # pinv about to pass d_s
    sc, q, t = load_scenario("cluttered"), run["q"][k], float(run["t"][k])
    toward = 4.0 * run["qdot"][k] / np.abs(run["qdot"][k]).max()  # pinv's direction, fast
    outcomes = {}
    for guard in (False, True):
        r = registry.make("mpc", solver="ipopt", guard=guard)
        r.reset(sc, np.random.default_rng(0))
        X = np.tile(q[:, None], (1, r.horizon + 1))
        r.warm_start(X, np.tile(toward[:, None], (1, r.horizon)))

        def broken(*args, **kwargs):
            raise RuntimeError("injected NLP failure")

        monkeypatch.setattr(r, "_nlp", broken)
        cmd = r.step(observe(sc, t, q, q))
        assert cmd.info["mpc_failed"] == 1
        states = q + sc.h * np.array([0.5, 1.0])[:, None] * cmd.qdot
        outcomes[guard] = sc.world.distances_batch(states, method="analytic").min(), cmd.info["mpc_guard_scale"]
    assert outcomes[False][0] < 0.005 - 1e-3  # the scene does what it is for
    assert outcomes[True][0] >= min(0.005, sc.world.distances(q).distance.min()) - 1e-4
    assert outcomes[True][1] < 1.0


def test_rti_converges_to_the_nlp_solution():
    """Real-time iteration run to convergence solves the NLP that IPOPT solves (the same first control)."""
    sc = free_scene(1.0)
    _, _, ipopt = _first(sc, solver_options={"ipopt.tol": 1e-10}, early_stop=False, hessian_damping=0.03)
    _, _, rti = _first(
        sc, solver="rti", rti_iterations=60, soft_clearance=False, early_stop=False, hessian_damping=0.03
    )
    assert rti.info["mpc_failed"] == 0 and ipopt.info["mpc_failed"] == 0
    np.testing.assert_allclose(rti.qdot, ipopt.qdot, atol=1e-4)


def test_slack_steps_counts_the_periods_a_resolver_softened():
    from redopt.resolver import Command, Resolver

    class Softening(Resolver):
        name = "softening"

        def step(self, obs):
            slack = 0.01 if int(round(obs.t / obs.h)) % 3 == 0 else 0.0
            return Command(qdot=np.zeros(obs.robot.dof), info={"clearance_slack": slack})

    run = simulate(free_scene(0.3), Softening())
    assert redopt.metrics(run)["slack_steps"] == len(range(0, run.steps, 3))
    assert redopt.metrics(simulate(free_scene(0.3), registry.make("pinv")))["slack_steps"] == 0
