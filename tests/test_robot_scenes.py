"""The shipped Panda and iiwa scenes: they load with their robot and task, the baselines track them
to 10 um and 1 mrad, and pinv (which ignores obstacles) hits something in each (the reason they are
scenes for obstacle avoidance). Solvability itself is measured by benchmarks/scene_clearance.py."""

from __future__ import annotations

import pytest

import redopt
from redopt import registry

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
