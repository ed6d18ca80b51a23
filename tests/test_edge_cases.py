"""Numerical edge cases: singular configurations, a target at the workspace boundary, an obstacle
touching a link at t = 0. Every built-in resolver must keep its output finite (the damped
pseudo-inverse of docs/method.md is what keeps it so)."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.scenario import scenario_from_dict
from redopt.simulate import simulate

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
