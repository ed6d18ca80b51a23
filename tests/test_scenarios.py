"""The pinv and gradient baselines on the shipped scenarios (the issue's acceptance checks).

The shipped Panda and iiwa scenes: they load with their robot and task, the baselines track them
to 10 um and 1 mrad, and pinv (which ignores obstacles) hits something in each (the reason they are
scenes for obstacle avoidance). Solvability itself is measured by benchmarks/scene_clearance.py."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.amsip_gradient import amsi_gradient_function, amsip_gradient
from redopt.scenario import load_scenario
from redopt.simulate import simulate

# one pytest-xdist worker runs this module: the module's `runs` (pinv and gradient on two scenes) are simulated once
pytestmark = pytest.mark.xdist_group("test_scenarios")


@pytest.fixture(scope="module")
def runs(pinv_runs):
    out = {}
    for scn in ("straight", "curve"):
        out[scn, "pinv"] = redopt.metrics(pinv_runs[scn])
        out[scn, "gradient"] = redopt.metrics(simulate(load_scenario(scn), registry.make("gradient"), seed=0))
    return out


@pytest.mark.parametrize("scn", ["straight", "curve"])
@pytest.mark.parametrize("name", ["pinv", "gradient"])
def test_tracking_under_a_tenth_of_a_millimetre(runs, scn, name):
    m = runs[scn, name]
    assert m["status"] == "ok" and m["steps"] == 333
    assert m["tracking_rms_m"] < 1e-4
    assert m["collision_steps"] == 0


@pytest.mark.parametrize("scn", ["straight", "curve"])
def test_gradient_raises_mean_amsip(runs, scn):
    assert runs[scn, "gradient"]["amsip_mean"] > runs[scn, "pinv"]["amsip_mean"]
    assert runs[scn, "gradient"]["amsi_mean"] > runs[scn, "pinv"]["amsi_mean"]


def test_obstacle_within_potential_range_under_pinv(pinv_runs):
    for scn in ("straight", "curve"):
        run = pinv_runs[scn]
        pole = [k for k, n in enumerate(run.pair_names) if n.endswith("/pole")]
        assert run["distance"][:, pole].min() < 0.15


@pytest.mark.parametrize("scn", ["straight", "curve", "cluttered"])
def test_analytic_gradient_matches_finite_differences(scn):
    sc = load_scenario(scn)
    amsi_grad = amsi_gradient_function(sc)  # what the gradient resolver builds in reset
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 3:
        q = sc.q0 + rng.normal(0, 0.05, 7)
        if sc.world.distances(q).distance.min() < 0.004:  # the potential is flat (0) in contact
            continue
        checked += 1
        analytic = amsip_gradient(sc, q, amsi_grad=amsi_grad)
        # FCL distances are noisy at ~1e-5 m near contact: a 1e-3 rad step keeps the FD honest
        fd = amsip_gradient(sc, q, fd_step=1e-3)
        np.testing.assert_allclose(analytic, fd, rtol=0.02, atol=0.04 * np.abs(fd).max() + 1e-12)


SCENES = {
    "panda_pick": ("Panda", "position"),
    "panda_wipe": ("Panda", "pose"),
    "panda_shelf": ("Panda", "pose"),
    "iiwa_window": ("LBR iiwa 14 R820", "position"),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_robot_scene_loads_tracks_and_pinv_collides(name):
    scenario = redopt.load_scenario(name)
    robot, task = SCENES[name]
    assert (scenario.robot.name, scenario.task) == (robot, task)
    assert scenario.robot.task_dim == (6 if task == "pose" else 3)
    pinv = redopt.metrics(redopt.simulate(scenario, registry.make("pinv")))
    assert pinv["collision_steps"] > 0 and pinv["min_clearance_m"] < 0
    for resolver in ("pinv", "gradient"):
        m = pinv if resolver == "pinv" else redopt.metrics(redopt.simulate(scenario, registry.make(resolver)))
        assert m["status"] == "ok" and m["limit_hits"] == 0
        assert m["tracking_rms_m"] < 10e-6 and m["orientation_rms_rad"] < 1e-3, (resolver, m)
        assert (m["orientation_max_rad"] > 0) == (task == "pose")
