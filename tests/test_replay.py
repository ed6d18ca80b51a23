"""Replays (redopt.replay) and the robot files a run records: a run made on a URDF robot names its
URDF and meshes with their hashes; after a mesh is edited, rebuilding the run's scene warns with
the file's name and both hashes, and a suite's case refuses to run on files other than those it
was planned with (a failed row saying so)."""

from __future__ import annotations

import hashlib
import shutil
import warnings
from pathlib import Path

import pytest

from redopt import registry
from redopt.bench.suite_file import load_suite
from redopt.bench.worker import run_case
from redopt.replay import changed_files, rebuild_scenario
from redopt.run import Run
from redopt.scenario import load_scenario
from redopt.simulate import simulate

MESH_ARM = Path(__file__).parent / "data" / "mesh_arm"


@pytest.fixture
def arm(tmp_path: Path) -> Path:
    """A copy of the mesh arm's folder (its scene, URDF and meshes), free to edit."""
    shutil.copytree(MESH_ARM, tmp_path / "mesh_arm")
    return tmp_path / "mesh_arm"


def _edit(mesh: Path) -> None:
    mesh.write_text(mesh.read_text() + "\n# edited\n")


def test_a_run_records_its_robot_files_and_a_rebuild_names_the_one_that_changed(arm, tmp_path):
    scenario = load_scenario(str(arm / "scene.toml"))
    run = simulate(scenario, registry.make("pinv"), max_periods=3)
    mesh = (arm / "meshes" / "prism.obj").resolve()
    assert run.files == scenario.robot.files and str(mesh) in run.files
    run.save(tmp_path / "run")
    loaded = Run.load(tmp_path / "run")
    assert loaded.files == run.files
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rebuild_scenario(loaded)  # nothing changed: no warning
    old = run.files[str(mesh)]
    _edit(mesh)
    new = hashlib.sha256(mesh.read_bytes()).hexdigest()[:16]
    with pytest.warns(
        UserWarning, match=rf"robot files changed since it was made: prism\.obj \(sha256 {old} then, {new} now\)"
    ):
        rebuild_scenario(loaded)


def test_changed_files_match_by_path_else_by_place_and_name_a_missing_one():
    then = {"/a/arm.urdf": "1", "/a/m.obj": "2"}
    assert changed_files(then, {"/a/arm.urdf": "1", "/a/m.obj": "2"}) == []
    assert changed_files(then, {"/b/arm.urdf": "1", "/b/m.obj": "2"}) == []  # the folder moved
    assert changed_files(then, {"/b/arm.urdf": "1", "/b/m.obj": "3"}) == ["m.obj (sha256 2 then, 3 now)"]
    assert changed_files(then, {"/b/arm.urdf": "1"}) == ["m.obj (sha256 2 then, missing now)"]


def test_a_case_planned_on_other_robot_files_is_a_failed_row_that_says_so(arm, tmp_path):
    suite_file = tmp_path / "suite.toml"
    suite_file.write_text(f'scenarios = ["{arm / "scene.toml"}"]\n[[resolvers]]\nname = "pinv"\n')
    (case,) = load_suite(suite_file).cases()
    _edit(arm / "meshes" / "prism_blue.obj")
    row, run = run_case(case)
    assert run is None and row["status"] == "failed"
    assert "not those the suite was planned with" in row["reason"] and "prism_blue.obj" in row["reason"]
