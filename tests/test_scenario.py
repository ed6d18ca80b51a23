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


def test_bad_input_names_the_file_and_field(tmp_path):
    # the full table of malformed files is tests/data/bad (test_config.py)
    with pytest.raises(redopt.ConfigError, match=r"bad.toml: h: expected a number > 0, got 0.0"):
        load_scenario(_write(tmp_path, GOOD.replace("h = 0.03", "h = 0.0")))


def test_unknown_scenario_name_lists_shipped():
    with pytest.raises(redopt.UnknownNameError, match="shipped scenarios: cluttered, .*curve, .*straight"):
        load_scenario("spiral")
    with pytest.raises(redopt.ConfigError, match="no such file"):
        load_scenario("missing.toml")


def test_start_as_is_keeps_q0(tmp_path):
    sc = load_scenario(_write(tmp_path, GOOD.replace("h = 0.03", 'h = 0.03\nstart = "as_is"')))
    np.testing.assert_allclose(sc.q0, sc.q0_given)


def test_a_window_shorter_than_a_period_is_refused_at_load():
    from redopt.config import read_toml
    from redopt.errors import ConfigError
    from redopt.scenario import scenario_file, scenario_from_dict

    data = read_toml(scenario_file("straight"))
    for window in (0.001, 0.015, 0.029):
        with pytest.raises(ConfigError, match="window: expected at least one control period"):
            scenario_from_dict({**data, "window": window}, "w.toml")
    assert scenario_from_dict({**data, "window": 0.03}, "w.toml").window == 0.03


def test_a_start_in_collision_is_refused_unless_allowed(tmp_path):
    """A body through a link at the start: one line naming the link, the body and the depth; with
    ``allow_start_in_collision = true`` (a study of recovery) the scene loads and starts inside."""
    clear = load_scenario(_write(tmp_path, GOOD.replace("h = 0.03", 'h = 0.03\nstart = "as_is"')))
    elbow = clear.robot.fk(clear.q0)[4, :3, 3]
    ball = f'[[bodies]]\nname = "ball"\nshape = "sphere"\nradius = 0.05\nposition = {elbow.tolist()}\n'
    text = GOOD.replace("h = 0.03", 'h = 0.03\nstart = "as_is"') + ball
    with pytest.raises(
        redopt.ConfigError,
        match=r"bad.toml: q0_deg: the start has link '\w+' [\d.]+ mm inside body 'ball'.*allow_start_in_collision",
    ) as e:
        load_scenario(_write(tmp_path, text))
    assert "\n" not in str(e.value)
    inside = load_scenario(_write(tmp_path, "allow_start_in_collision = true\n" + text))
    assert inside.world.distances(inside.q0).distance.min() < 0
    with pytest.raises(redopt.ConfigError, match=r"allow_start_in_collision: expected true or false"):
        load_scenario(_write(tmp_path, 'allow_start_in_collision = "yes"\n' + text))


def test_the_scene_hash_covers_the_robot_files_and_is_the_texts_alone_without_them(tmp_path):
    import hashlib
    import shutil
    from pathlib import Path

    arm = tmp_path / "mesh_arm"
    shutil.copytree(Path(__file__).parent / "data" / "mesh_arm", arm)
    scene = arm / "scene.toml"
    before = load_scenario(str(scene)).content_hash
    mesh = arm / "meshes" / "prism.obj"
    mesh.write_text(mesh.read_text() + "\n# edited\n")
    after = load_scenario(str(scene)).content_hash
    assert before != after  # the same text, another mesh
    sc = load_scenario("straight")
    assert sc.robot.files == {} and sc.content_hash == hashlib.sha256(sc.text.encode()).hexdigest()[:16]


def test_a_start_within_a_resolvers_safety_distance_is_a_failed_run_that_names_the_pair(tmp_path):
    import dataclasses

    from redopt.scenario import require_start_clear

    sc = load_scenario("straight")
    d = sc.world.distances(sc.q0).distance
    closest = float(d.min())  # the forearm above the box it works on, 9.3 mm
    require_start_clear(sc, 0.9 * closest, "qp")
    with pytest.raises(redopt.ConfigError, match=r"qp: the start has link 'forearm' [\d.]+ mm from body 'box'"):
        require_start_clear(sc, 1.1 * closest, "qp")
    require_start_clear(dataclasses.replace(sc, allow_start_in_collision=True), 1.1 * closest, "qp")
    run = redopt.simulate(sc, redopt.registry.make("qp", safety_distance=1.1 * closest), max_periods=2)
    assert run.status == "failed" and "within its safety distance" in run.reason
    assert redopt.simulate(sc, redopt.registry.make("pinv"), max_periods=2).status == "ok"  # keeps no distance


def test_a_robot_preset_is_one_entry_of_presets(monkeypatch):
    """A preset added to redopt.presets.PRESETS is a robot a scenario names, and in the list a
    wrong name gets."""
    from redopt import presets
    from redopt.errors import ConfigError
    from redopt.scenario import scenario_from_dict

    monkeypatch.setitem(presets.PRESETS, "two_link", lambda: presets.planar(2, [0.5, 0.4]))
    data = {
        "name": "two",
        "robot": "two_link",
        "q0_deg": [30, 60],
        "path": {"type": "segment", "start": [0.3, 0.6, 0.0], "end": [0.35, 0.6, 0.0], "duration": 1.0},
    }
    sc = scenario_from_dict(data, "two.toml")
    assert sc.robot.dof == 2
    with pytest.raises(ConfigError, match="two_link"):
        scenario_from_dict({**data, "robot": "two_lnk"}, "two.toml")
