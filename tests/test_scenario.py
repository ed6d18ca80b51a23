"""Scenario files: shipped scenes, start procedure, and clear errors for bad input."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.scenario import load_scenario, shipped_scenarios

GOOD = """
name = "t"
q0_deg = [0, 30, 0, 60, 0, 45, 0]
h = 0.03
[path]
type = "segment"
start = [0.55, -0.30, 0.35]
end = [0.55, 0.30, 0.35]
duration = 2.0
[[bodies]]
name = "pole"
shape = "cylinder"
radius = 0.05
height = 1.0
position = [0.30, 0.35, 0.5]
"""


def test_shipped_scenarios_load():
    assert set(shipped_scenarios()) >= {"straight", "curve", "cluttered"}
    for name in ("straight", "curve", "cluttered"):
        sc = load_scenario(name)
        assert sc.name == name and sc.h == 0.03 and sc.duration == 10.0
        np.testing.assert_allclose(sc.robot.hand_position(sc.q0), sc.trajectory.position(0.0), atol=1e-6)
        assert sc.robot.within_limits(sc.q0)
        np.testing.assert_allclose(np.rad2deg(sc.q0_given), [0, 30, 0, 60, 0, 45, 0])


def test_load_by_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(GOOD)
    sc = load_scenario(str(f))
    assert sc.name == "t" and sc.steps == 67 and sc.plant.name == "ideal"


def _write(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return str(f)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace("h = 0.03", "h = 0.0"), r"bad.toml: h: expected a number > 0, got 0.0"),
        (lambda s: s.replace("h = 0.03", "h = -1"), r"h: expected a number > 0"),
        (lambda s: s.replace("h = 0.03", "h = nan"), r"h: expected a finite number"),
        (lambda s: s.replace("h = 0.03", 'h = "fast"'), r"h: expected a number, got 'fast'"),
        (lambda s: s.replace("h = 0.03", "hh = 0.03"), r"unknown key\(s\) \['hh'\]; allowed keys: name, "),
        (
            lambda s: s.replace("[0, 30, 0, 60, 0, 45, 0]", "[0, 100, 0, 60, 0, 45, 0]"),
            r"q0_deg: joint 2 = 100.00 deg is outside its limits \[-94.0, 94.0\] deg",
        ),
        (lambda s: s.replace("[0, 30, 0, 60, 0, 45, 0]", "[0, 30, 0]"), r"q0_deg: expected 7 numbers, got 3"),
        (
            lambda s: s.replace("end = [0.55, 0.30, 0.35]", "end = [2.0, 0.30, 0.35]"),
            r"path: the point .* is out of reach",
        ),
        (
            lambda s: s.replace('type = "segment"', 'type = "spiral"'),
            r"path.type: unknown value 'spiral'; allowed: segment, arc, waypoints",
        ),
        (
            lambda s: s.replace("radius = 0.05", "radius = -0.05"),
            r"bodies\[0\].radius: expected a number > 0",
        ),
        (
            lambda s: s.replace("position = [0.30, 0.35, 0.5]", "position = [0.0, 0.0, 0.2]"),
            r"body 'pole' overlaps the robot's fixed link 'base'",
        ),
        (
            lambda s: s.replace('shape = "cylinder"', 'shape = "cone"'),
            r"bodies\[0\].shape: unknown value 'cone'; allowed: sphere, box, cylinder, capsule",
        ),
        (
            lambda s: s.replace("height = 1.0", "height = 1.0\nsize = [1, 1, 1]"),
            r"unknown key\(s\) \['size'\] in bodies\[0\]; "
            r"allowed keys: name, role, shape, position, rpy_deg, radius, height",
        ),
        (
            lambda s: s + '\n[plant]\ntype = "magic"\n',
            r"plant.type: unknown value 'magic'; allowed: ideal, servo_lag",
        ),
        (lambda s: s + '\n[amsip]\nexempt_target_links = ["elbow"]\n', r"unknown link name\(s\) \['elbow'\]"),
        (lambda s: s.replace("q0_deg", 'robot = "ur5"\nq0_deg'), r"robot: unknown preset 'ur5'"),
        (
            lambda s: s + '\n[[bodies]]\nname = "pole"\nshape = "sphere"\nradius = 0.1\nposition = [1, 1, 1]\n',
            r"duplicate names \['pole'\]",
        ),
        (
            lambda s: s.replace('name = "t"', 'name = "t"\nduration = 0.01'),
            r"duration: expected at least one control period",
        ),
        (lambda s: s + "\n[path\n", r"malformed TOML"),
    ],
)
def test_bad_scenarios(tmp_path, edit, match):
    with pytest.raises(redopt.ConfigError, match=match):
        load_scenario(_write(tmp_path, edit(GOOD)))


def test_unknown_scenario_name_lists_shipped():
    with pytest.raises(redopt.UnknownNameError, match="shipped scenarios: cluttered, curve, straight"):
        load_scenario("spiral")
    with pytest.raises(redopt.ConfigError, match="no such file"):
        load_scenario("missing.toml")


def test_start_as_is_keeps_q0(tmp_path):
    sc = load_scenario(_write(tmp_path, GOOD.replace("h = 0.03", 'h = 0.03\nstart = "as_is"')))
    np.testing.assert_allclose(sc.q0, sc.q0_given)
