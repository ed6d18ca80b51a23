"""Multi-Preview and first-order predictive control: the law, the stability bound, tracking, input checks."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.manipulability import nullspace_projector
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
