"""Multi-Preview and first-order predictive control: the law, the stability bound, tracking, input checks.

The paper's readings: previews out of view (preview_end), a tool on the flange (tool_length),
Eq. (8)'s printed mask, and the gain equivalence of predictive and Multi-Preview control."""

from __future__ import annotations

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest

import redopt
from redopt import registry, symbolic
from redopt.errors import ConfigError, UnknownNameError
from redopt.ik import solve_position
from redopt.manipulability import nullspace_projector
from redopt.preview import preview_weights
from redopt.scenario import load_scenario, scenario_from_dict
from redopt.simulate import observe, simulate
from solvers.multipreview import MultiPreview
from solvers.predictive import Predictive, StabilityWarning, kv_bound

# one pytest-xdist worker runs this module: the module's `paper_runs` are simulated once
pytestmark = pytest.mark.xdist_group("test_paper_controllers")


class Fixed:
    """Replaces the GA: the same shapes every period."""

    def __init__(self, shapes):
        self.shapes_ = np.atleast_2d(shapes)

    def __call__(self, obs):
        return self.shapes_, {"q_tilde": self.shapes_}


@pytest.mark.parametrize("joints, mask", [("all", np.ones(7)), ("printed", np.r_[np.ones(4), np.zeros(3)])])
def test_predictive_equals_multipreview_plus_damping(straight, joints, mask):
    q_tilde = straight.q0 + 0.1
    q = straight.q0 + np.array([0.01, -0.02, 0.0, 0.01, 0.02, 0.0, 0.01])
    q_prev = q - np.array([0.003, 0.001, -0.002, 0.0, 0.001, 0.002, -0.001])
    obs = observe(straight, 1.0, q, q_prev)
    laws = {}
    for cls in (MultiPreview, Predictive):
        r = cls(interval=0.6, count=1, kv=0.5, joints=joints)
        r.reset(straight, np.random.default_rng(0))
        r.shapes = Fixed(q_tilde)
        laws[cls] = r.step(obs).law
    diff = laws[Predictive](1.0, q) - laws[MultiPreview](1.0, q)
    J = straight.robot.hand_jacobian(q)
    damping = -0.5 * 0.6 * (q - q_prev) / straight.h  # -Kv tau qdot_bd with tau = t~ k_1 = 0.6
    np.testing.assert_allclose(diff, nullspace_projector(J) @ (mask * damping), atol=1e-12)


def _planar_scene():
    return scenario_from_dict(
        {
            "name": "planar_hold",
            "robot": {"preset": "planar", "n": 3, "lengths": [0.5, 0.4, 0.3]},
            "q0_deg": [20, 40, 30],
            "h": 0.03,
            "duration": 12.0,
            "path": {"type": "segment", "start": [0.55, 0.6, 0.0], "end": [0.55, 0.6, 0.0], "duration": 1.0},
        },
        "planar_hold",
    )


def _oscillation_growth(kv):
    sc = _planar_scene()
    # another configuration with the hand on the same target, 0.15 rad away along the self-motion
    from redopt.ik import solve_position

    q_tilde = solve_position(
        sc.robot, sc.trajectory.position(0.0), sc.q0 + [0.15, -0.1, 0.0], iterations=200, tol=1e-12
    ).q
    r = Predictive(interval=0.3, count=1, kv=kv, joints="all")  # the bound is that of the unmasked loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        r.reset(sc, np.random.default_rng(0))
    r.reset = lambda scenario, rng: None  # keep the fixed planner through simulate's reset
    r.scenario, r.robot = sc, sc.robot
    r.shapes = Fixed(q_tilde)
    run = simulate(sc, r)
    assert run.status == "ok"
    dev = np.linalg.norm(run["q"] - q_tilde, axis=1)
    return dev[0], dev[-len(dev) // 4 :].max(), redopt.metrics(run)["limit_hits"]


def test_kv_stability_bound_holds_in_simulation():
    bound = kv_bound(0.3, np.array([1.0]), 0.03)
    assert bound == pytest.approx(1 / (0.3 + 0.015))
    start, end, hits = _oscillation_growth(0.9 * bound)
    assert end < 1e-3 * start and hits == 0  # just below: the null-space error decays
    start, end, hits = _oscillation_growth(1.1 * bound)
    # just above: the oscillation grows until the joint speed limits clip it, and never decays
    assert end > 0.3 * start and hits > 100


def test_kv_bound_values_of_method_md():
    k = np.full(3, 1 / 3)
    got = [kv_bound(t, k, 0.03) for t in (0.15, 0.3, 0.6, 1.2)]
    np.testing.assert_allclose(got, [3.17, 1.62, 0.82, 0.41], rtol=0.01)  # 1.626: docs/method.md section 5 says 1.63


def test_kv_beyond_bound_warns(straight):
    r = Predictive(interval=1.2, kv=0.5)
    with pytest.warns(StabilityWarning, match=r"beyond the stability bound 0.41[0-9] 1/s"):
        r.reset(straight, np.random.default_rng(0))


@pytest.mark.parametrize(
    "kwargs, kind, match",
    [
        ({"interval": 0.0}, redopt.ValueRangeError, r"interval: expected a finite number in \(0, 10\] s, got 0.0"),
        ({"interval": -1.0}, redopt.ValueRangeError, r"interval: expected"),
        ({"count": 0}, redopt.ValueRangeError, r"count: expected a whole number in \[1, 100\], got 0"),
        ({"weights": (0.5, 0.5)}, redopt.ShapeError, r"weights: expected 3 weights"),
        (
            {"weights": "equal"},
            redopt.UnknownNameError,
            r"weights: unknown value 'equal'; allowed: 'normalised', 'unit', 'printed'",
        ),
        ({"population": 4, "elite": 5}, redopt.ValueRangeError, r"elite: expected 0 <= elite < population \(4\)"),
        ({"kv": -1.0}, redopt.ValueRangeError, r"kv: expected a finite number in \[0, 1000\] 1/s, got -1.0"),
    ],
)
@pytest.mark.parametrize("name", ["multipreview", "predictive"])
def test_bad_settings(name, kwargs, kind, match):
    with pytest.raises(kind, match=match):
        registry.make(name, **kwargs)


def test_weights_and_mask(straight):
    assert np.allclose(MultiPreview().k, 1 / 3) and np.allclose(MultiPreview(weights="unit").k, 1)
    r = MultiPreview(joints=2)
    r.reset(straight, np.random.default_rng(0))
    np.testing.assert_array_equal(r.mask, [1, 1, 0, 0, 0, 0, 0])
    r = MultiPreview()  # Eq. (8) as printed: j = n - m = 7 - 3
    r.reset(straight, np.random.default_rng(0))
    np.testing.assert_array_equal(r.mask, [1, 1, 1, 1, 0, 0, 0])
    for everything in ("all", None):
        r = MultiPreview(joints=everything)
        r.reset(straight, np.random.default_rng(0))
        np.testing.assert_array_equal(r.mask, np.ones(7))


@pytest.fixture(scope="module")
def paper_runs():
    out = {}
    for scn in ("straight", "curve"):
        sc = dataclasses.replace(load_scenario(scn), duration=6.0)
        for name in ("multipreview", "predictive"):
            out[scn, name] = simulate(sc, registry.make(name, interval=0.6), seed=3)
    return out


@pytest.mark.parametrize("scn", ["straight", "curve"])
@pytest.mark.parametrize("name", ["multipreview", "predictive"])
def test_hand_stays_on_path(paper_runs, scn, name):
    run = paper_runs[scn, name]
    m = redopt.metrics(run)
    assert m["status"] == "ok" and m["tracking_rms_m"] < 1e-4
    assert run.info["q_tilde"].shape == (run.steps, 3, 7)
    assert run.info["ga_switched"].dtype == bool
    if name == "predictive":
        q_hat = run.info["q_hat"]
        c = 0.6 * np.arange(1, 4)[None, :, None] / 0.03
        expected = run["q"][1:, None] + c * (run["q"][1:] - run["q"][:-1])[:, None]
        np.testing.assert_allclose(q_hat[1:], expected, atol=1e-9)


def test_paper_controllers_raise_amsip_over_pinv(paper_runs, pinv_runs):
    steps = paper_runs["straight", "multipreview"].steps  # the paper runs' 6 s: the first 200 periods
    base = float(np.mean(pinv_runs["straight"]["amsi"][:steps]))
    for name in ("multipreview", "predictive"):
        assert redopt.metrics(paper_runs["straight", name])["amsi_mean"] > base


def test_printed_weights_are_eq_7_as_printed(straight):
    """``weights = "printed"``: l = Kv M (sum_i q~_i - q), Eq. 7 exactly; "unit" (k_i = 1) is
    Kv M sum_i (q~_i - q). With the same GA draws the two commands differ by N Kv M (p - 1) q, N the
    null-space projector at q; predictive control refuses "printed" (its Eq. 9 prints weights)."""
    from redopt.manipulability import nullspace_projector
    from redopt.simulate import observe

    q = straight.q0
    obs = observe(straight, 0.0, q, q)
    u = {}
    for weights in ("printed", "unit"):
        r = MultiPreview(weights=weights, joints="all")
        r.reset(straight, np.random.default_rng(7))
        u[weights] = r.step(obs).evaluate(0.0, q)
    N = nullspace_projector(straight.robot.task_jacobian(q))
    np.testing.assert_allclose(u["printed"] - u["unit"], N @ (0.3 * (3 - 1) * q), atol=1e-12)
    with pytest.raises(redopt.UnknownNameError, match='weights: "printed" is Eq. 7'):
        registry.make("predictive", weights="printed")


K = np.full(3, 1 / 3)


# -- preview_end ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "rule, seen, expected",
    [
        ("hold", [True, False, False], [1 / 3, 1 / 3, 1 / 3]),
        ("drop", [True, False, False], [1 / 3, 0, 0]),
        ("renormalise", [True, False, False], [1, 0, 0]),
        ("renormalise", [True, True, False], [0.5, 0.5, 0]),
        ("renormalise", [False, False, False], [0, 0, 0]),
        ("drop", [True, True, True], [1 / 3, 1 / 3, 1 / 3]),
    ],
)
def test_preview_weights(rule, seen, expected):
    np.testing.assert_allclose(preview_weights(K, np.array(seen), rule), expected, atol=1e-15)


def test_renormalise_keeps_the_sum_of_unit_weights():
    w = preview_weights(np.ones(3), np.array([True, True, False]), "renormalise")
    np.testing.assert_allclose(w, [1.5, 1.5, 0])


def _scene(**extra):
    data = {
        "name": "short",
        "robot": "pa10",
        "q0_deg": [0, 30, 0, 60, 0, 45, 0],
        "path": {"type": "segment", "start": [0.55, -0.1, 0.35], "end": [0.55, 0.1, 0.35], "duration": 2.0},
        **extra,
    }
    return scenario_from_dict(data, "short")


def test_previews_past_the_end_and_beyond_the_window_are_out_of_view():
    sc = _scene(window=1.0)
    obs = observe(sc, 0.5, sc.q0, sc.q0)
    np.testing.assert_array_equal(obs.preview_in_view(0.4, 3), [True, True, False])  # 1.7 s > t + window
    obs = observe(sc, 1.3, sc.q0, sc.q0)
    np.testing.assert_array_equal(obs.preview_in_view(0.4, 3), [True, False, False])  # 2.1 s > 2 s, the end
    assert obs.preview_end == "hold"  # the default
    np.testing.assert_array_equal(obs.preview_weights(K, 0.4), K)


class _Fixed:
    def __init__(self, shapes):
        self.shapes_ = np.atleast_2d(shapes)

    def __call__(self, obs):
        return self.shapes_, {"q_tilde": self.shapes_}


@pytest.mark.parametrize("rule, weight", [("hold", [1 / 3] * 3), ("drop", [1 / 3, 0, 0]), ("renormalise", [1, 0, 0])])
def test_the_law_weighs_out_of_view_previews_by_the_rule(rule, weight):
    sc = _scene(preview_end=rule)
    shapes = sc.q0 + np.outer([1.0, 2.0, 3.0], np.full(7, 0.01))
    r = MultiPreview(interval=0.4, count=3, kv=0.5, joints="all")
    r.reset(sc, np.random.default_rng(0))
    r.shapes = _Fixed(shapes)
    obs = observe(sc, 1.5, sc.q0, sc.q0)  # previews at 1.9 (in view), 2.3 and 2.7 s (past the 2 s end)
    cmd = r.step(obs)
    np.testing.assert_allclose(cmd.info["preview_weight"], weight, atol=1e-15)
    J = sc.robot.hand_jacobian(sc.q0)
    N = redopt.manipulability.nullspace_projector(J)
    l_expected = 0.5 * np.asarray(weight) @ (shapes - sc.q0)
    tracking = np.linalg.pinv(J) @ (obs.target_velocity + sc.kp * (obs.target - sc.robot.hand_position(sc.q0)))
    np.testing.assert_allclose(cmd.evaluate(1.5, sc.q0), tracking + N @ l_expected, atol=1e-9)


def test_bad_preview_end_and_tool_length_are_one_clear_line():
    with pytest.raises(UnknownNameError, match=r"short: preview_end: unknown value 'cut'.*hold.*drop.*renormalise"):
        _scene(preview_end="cut")
    with pytest.raises(ConfigError, match=r"short: tool_length: expected .*got -0.1"):
        _scene(tool_length=-0.1)
    with pytest.raises(ConfigError, match=r"short: tool_length: expected .*1.*got 5"):
        _scene(tool_length=5)
    with pytest.raises(ConfigError, match=r"tool_length: a planar arm's flange z axis leaves its plane"):
        _scene(robot={"preset": "planar", "n": 3}, q0_deg=[20, 40, 30], tool_length=0.1)


# -- tool_length ----------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [redopt.pa10, redopt.panda, redopt.iiwa14])
def test_a_tool_moves_the_hand_along_the_flange_axis(make):
    robot = make()
    tool = robot.with_tool(0.12)
    rng = np.random.default_rng(3)
    for q in robot.random_configurations(rng, 4):
        T, Tt = robot.fk(q), tool.fk(q)
        np.testing.assert_allclose(Tt[-1, :3, 3], T[-1, :3, 3] + 0.12 * T[-1, :3, 2], atol=1e-14)
        np.testing.assert_allclose(Tt[-1, :3, :3], T[-1, :3, :3], atol=1e-14)
        np.testing.assert_allclose(Tt[:-1], T[:-1], atol=1e-14)  # the joints' frames do not move
        # the hand Jacobian of the tool's tip against central differences
        J = tool.hand_jacobian(q)
        eps = 1e-6
        fd = np.stack(
            [(tool.hand_position(q + eps * e) - tool.hand_position(q - eps * e)) / (2 * eps) for e in np.eye(tool.dof)],
            axis=1,
        )
        np.testing.assert_allclose(J, fd, atol=1e-8)


@pytest.mark.parametrize("make", [redopt.pa10, redopt.panda])
def test_the_tool_reaches_the_casadi_twin_and_the_collision_model(make):
    robot = make().with_tool(0.1)
    qs = ca.SX.sym("q", robot.dof)
    f = ca.Function("f", [qs], [symbolic.hand_position(robot, qs)])
    q = robot.random_configurations(np.random.default_rng(1), ())
    np.testing.assert_allclose(np.asarray(f(q)).ravel(), robot.hand_position(q), atol=1e-13)
    ends = robot.link_ends(robot.fk(q))
    tip = robot.hand_position(q)
    hand_links = [i for i, link in enumerate(robot.links) if link.is_hand]
    # some hand capsule ends at the tool's tip (the PA10's wrist segment, the Panda's "tool" capsule)
    assert min(np.linalg.norm(ends[i][1] - tip) for i in hand_links) < 1e-12


def test_a_tool_lifts_the_forearm_off_the_target():
    bare, tool = load_scenario("straight"), _tool_scene(0.15)
    assert tool.tool_length == 0.15 and bare.tool_length == 0.0
    d_bare = bare.world.distances(bare.q0).distance
    d_tool = tool.world.distances(tool.q0).distance
    assert d_tool.min() > d_bare.min()  # the arm stands higher above the box


def _tool_scene(length):
    import tomllib
    from importlib import resources

    data = tomllib.loads((resources.files("redopt") / "scenarios" / "straight.toml").read_text())
    return scenario_from_dict({**data, "tool_length": length}, "straight-tool")


# -- the gain equivalence ---------------------------------------------------------------------------
def test_sampled_loop_roots_give_the_equivalent_gain():
    """e_{k+1} = (1 - h Kv - Kv tau) e_k + Kv tau e_{k-1} (predictive, sampled): its slow root is
    1 - h Kv / (1 + Kv tau) + O(h^2), the Multi-Preview loop's at the gain Kv / (1 + Kv tau)."""
    h = 0.03
    for kv, tau in ((0.3, 2.4), (0.3, 0.3), (1.0, 1.2)):
        roots = np.roots([1.0, -(1 - h * kv - kv * tau), -kv * tau])
        slow = roots[np.argmax(roots.real)].real
        assert abs(slow - (1 - h * kv / (1 + kv * tau))) < 2 * (h * kv) ** 2
        fast = roots[np.argmin(roots.real)].real
        assert fast == pytest.approx(-kv * tau, rel=0.1)


def _planar():
    return dataclasses.replace(_planar_scene(), duration=6.0)  # the planar arm holding its target, 6 s


def _pull(cls, kv, sc, q_tilde, interval, joints="all"):
    r = cls(interval=interval, count=1, kv=kv, joints=joints)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        r.reset(sc, np.random.default_rng(0))
    r.reset = lambda scenario, rng: None  # keep the fixed planner through simulate's reset
    r.shapes = _Fixed(q_tilde)
    return simulate(sc, r)["q"]


def test_predictive_control_is_multipreview_control_at_the_lower_gain():
    """With one preview (k_1 = 1, tau = t~) and a fixed shape to pull toward, predictive control at
    Kv moves the arm as Multi-Preview control at Kv / (1 + Kv tau) does, not as at Kv."""
    sc = _planar()
    q_tilde = solve_position(sc.robot, sc.trajectory.position(0.0), sc.q0 + [0.3, -0.2, 0.0], tol=1e-12).q
    kv, interval = 0.3, 1.2
    error = {
        name: np.linalg.norm(_pull(cls, gain, sc, q_tilde, interval) - q_tilde, axis=1)
        for name, cls, gain in (
            ("predictive", Predictive, kv),
            ("same gain", MultiPreview, kv),
            ("matched gain", MultiPreview, kv / (1 + kv * interval)),
        )
    }
    e0 = error["predictive"][0]
    assert error["predictive"][-1] < 0.3 * e0  # it did pull
    assert np.abs(error["predictive"] - error["matched gain"]).max() < 0.01 * e0  # measured 0.0024
    assert np.abs(error["predictive"] - error["same gain"]).max() > 0.08 * e0  # measured 0.11


def _moving_planar(dy):
    """The planar arm with its hand moved dy [m] along -x over the whole 6 s run (0: held still)."""
    start = [0.55, 0.6, 0.0]
    return scenario_from_dict(
        {
            "name": "planar_move",
            "robot": {"preset": "planar", "n": 3, "lengths": [0.5, 0.4, 0.3]},
            "q0_deg": [20, 40, 30],
            "h": 0.03,
            "duration": 6.0,
            "path": {"type": "segment", "start": start, "end": [start[0] - dy, *start[1:]], "duration": 6.0},
        },
        "planar_move",
    )


def test_under_a_mask_the_gain_equivalence_leaves_a_residual_that_grows_with_the_hand_speed():
    """The equivalence is derived for the unmasked loop: there the backward difference's hand part
    J^+ x_dot lies in J's row space, which the null-space projector removes, so a moving hand changes
    nothing. Under Eq. (8)'s mask the projector no longer removes it (nor is N M a projector), so
    predictive control at Kv departs from Multi-Preview control at the matched gain, the more the
    faster the hand moves."""
    kv, interval = 0.3, 1.2
    residual = {}
    for joints in ("all", 2):
        for dy in (0.0, 0.1, 0.2):
            sc = _moving_planar(dy)
            q_tilde = solve_position(sc.robot, sc.trajectory.position(0.0), sc.q0 + [0.3, -0.2, 0.0], tol=1e-12).q
            pred = _pull(Predictive, kv, sc, q_tilde, interval, joints)
            matched = _pull(MultiPreview, kv / (1 + kv * interval), sc, q_tilde, interval, joints)
            residual[joints, dy] = np.abs(pred - matched).max() / np.linalg.norm(pred[0] - q_tilde)
    # unmasked: within 1 % of the initial error whatever the hand does (measured 0.19 % at each speed)
    assert max(residual["all", dy] for dy in (0.0, 0.1, 0.2)) < 0.01
    # masked (joints 1..2 of 3): a residual already with the hand still (measured 4.4 %), growing with
    # the hand's speed (11.8 % and 17.0 % for 0.1 and 0.2 m over 6 s)
    assert residual[2, 0.0] > 0.02
    assert residual[2, 0.0] < residual[2, 0.1] < residual[2, 0.2] and residual[2, 0.2] > 2 * residual[2, 0.0]
