"""The 3-D viewer (redopt.viewer, docs/viewer.md): a short run served on a free loopback port and
loaded in real headless Chromium, which connects and draws the scene with the arm in it (a
screenshot with the arm shown differs from one with it hidden, where the arm is, in the links'
colours); the viewer then stops with its port free and its threads gone. A URDF robot with visual
meshes (tests/data/mesh_arm) is drawn by them, at its link frames, in their colours, with its
capsules a layer of their own. Besides: the recording files, where runs are found (a case-id
prefix), overlays on different scenes refused, and the command's one line when viser is missing.
Skipped without viser; the browser tests without Chromium."""

from __future__ import annotations

import io
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.cli import main
from redopt.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MESH_SCENE = ROOT / "tests" / "data" / "mesh_arm" / "scene.toml"


@pytest.fixture(scope="module")
def run() -> redopt.Run:
    return redopt.simulate(redopt.load_scenario("cluttered"), redopt.registry.make("pinv"), max_periods=30)


@pytest.fixture(scope="module")
def mesh_run() -> redopt.Run:
    return redopt.simulate(redopt.load_scenario(MESH_SCENE), redopt.registry.make("pinv"), max_periods=5)


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def _port_is_free(port: int) -> bool:
    with socket.socket() as s:  # SO_REUSEADDR: closed connections in TIME_WAIT do not count, a listener does
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
        except OSError:
            return False
    return True


def test_the_viewer_draws_the_run_in_headless_chromium_and_stops_cleanly(run, tmp_path):
    pytest.importorskip("viser")
    from redopt.viewer.browser import Browser, find_chromium

    if find_chromium() is None:
        pytest.skip("no chromium on PATH")
    threads = set(threading.enumerate())
    viewer = redopt.show(run, port=0)
    port = int(viewer.url.rsplit(":", 1)[1])
    assert viewer.url == f"http://127.0.0.1:{port}" and not _port_is_free(port)
    try:
        with Browser(size=(1024, 768)) as browser:
            browser.open(viewer.url)
            assert viewer.wait_for_client(20.0), "the page did not connect to the viewer"
            # on a loaded machine a frame can look settled before its materials are: up to 3 tries
            for _ in range(3):
                viewer.set_layer("arms", True)
                shown = _pixels(browser.settled_screenshot(tmp_path / "shown.png", most=8.0))
                viewer.set_layer("arms", False)
                hidden = _pixels(browser.settled_screenshot(tmp_path / "hidden.png", most=8.0))
                arm = np.abs(shown - hidden).sum(axis=-1) > 60  # where hiding the arm changed the image
                r, g, b = (shown[..., i][arm] for i in range(3))
                green = (g > r + 40) & (g > b + 20)  # scene.CLEAR, shaded
                amber = (r > g + 15) & (g > b + 60)  # scene.NEAR
                if arm.sum() > 2000 and green.sum() > 200 and amber.sum() > 200:
                    break
    finally:
        viewer.stop()
    assert viewer.connections >= 1
    assert shown.shape == (768, 1024, 3) and shown.std() > 20, "a blank page"
    rows, cols = np.nonzero(arm)
    assert arm.sum() > 2000, f"the arm covers only {arm.sum()} pixels"
    assert cols.mean() < 620, "the arm is not in the 3-D view (left of the GUI panel)"
    assert green.sum() > 200 and amber.sum() > 200, (green.sum(), amber.sum())
    for _ in range(50):  # the server's threads wind down within stop(); its pool's a moment later
        if set(threading.enumerate()) <= threads:
            break
        time.sleep(0.1)
    assert set(threading.enumerate()) <= threads, [t.name for t in set(threading.enumerate()) - threads]
    assert _port_is_free(port)


def test_time_layers_and_recordings(run, tmp_path):
    pytest.importorskip("viser")
    with redopt.show(run, port=0) as viewer:
        viewer.set_time(0.5)
        k = viewer.scenes[0].index(0.5)
        assert viewer.time == 0.5 and run["t"][k] <= 0.5 < run["t"][k] + run.h
        viewer.set_time(99.0)
        assert viewer.time == pytest.approx(run["t"][-1])
        viewer.play()
        time.sleep(0.3)
        assert viewer.playing and viewer.time < 0.5  # from the start again: it was at the end
        viewer.pause()
        page = viewer.record(tmp_path / "run.html")
        raw = viewer.record(tmp_path / "run.viser")
        with pytest.raises(ConfigError, match=r"\.html or \.viser"):
            viewer.record(tmp_path / "run.gif")
        with pytest.raises(ConfigError, match="unknown layer"):
            viewer.set_layer("arm", False)
        # a robot without visual meshes: its capsules are the arms, no capsules layer
        assert viewer.nodes("arms") == [f"/run0/arm/{name}" for name in run.link_names]
        assert viewer.nodes("capsules") == [] and not viewer.layer_visible("capsules")
    text = page.read_text()
    assert text.startswith("<!doctype html>") and "window.__VISER_EMBED_DATA__=" in text
    assert raw.stat().st_size > 1000


def test_runs_are_found_by_directory_or_case_id_prefix_and_overlays_need_one_scene(run, tmp_path):
    from redopt.viewer import load_runs

    run.save(tmp_path / "one")
    results = tmp_path / "results"
    run.save(results / "runs" / "cluttered-pinv-s0-abc123def")
    run.save(results / "runs" / "cluttered-pinv-s1-abd456")
    assert [r.steps for r in load_runs([str(tmp_path / "one"), str(results), "abc"])] == [30, 30]
    assert load_runs([str(results), "abd456"])[0].steps == 30
    with pytest.raises(ConfigError, match="2 case ids start with 'ab'"):
        load_runs([str(results), "ab"])
    with pytest.raises(ConfigError, match="no case id starts with 'x'"):
        load_runs([str(results), "x"])
    with pytest.raises(ConfigError, match="give a case id after it"):
        load_runs([str(results)])
    with pytest.raises(ConfigError, match="neither a run directory"):
        load_runs([str(tmp_path)])
    other = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("pinv"), max_periods=3)
    pytest.importorskip("viser")
    with pytest.raises(ConfigError, match="not on the same scene"):
        redopt.show([run, other], port=0)


def test_show_without_viser_prints_the_install_command_and_exits_2(run, tmp_path, capsys, monkeypatch):
    run.save(tmp_path / "one")
    monkeypatch.setitem(sys.modules, "viser", None)  # as if not installed
    assert main(["show", str(tmp_path / "one")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install -e ".[viewer]"' in err


def test_the_viewer_and_viser_load_on_first_use():
    code = "import redopt, sys; print('viser' in sys.modules, 'redopt.viewer' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["False", "False"]
    assert "show" in dir(redopt) and redopt.show is redopt.viewer.show


def test_visual_meshes_are_read_once_and_placed_at_their_link_frames(mesh_run, run, tmp_path):
    from scipy.spatial.transform import Rotation

    from redopt.robot import Visual
    from redopt.viewer.scene import CLEAR, MESH_GREY, NEAR, UNPAIRED, RunScene, link_frames, tint, visual_mesh

    s = RunScene.from_run(mesh_run)
    robot = s.scenario.robot
    assert s.visual_links == (0, 1, 2, 3, 4) and s.links is not None
    F = link_frames(robot, robot.fk(mesh_run["q"]))
    np.testing.assert_allclose(s.links.position, F[..., :3, 3], atol=1e-12)
    R = Rotation.from_quat(np.roll(s.links.wxyz, -1, axis=-1).reshape(-1, 4)).as_matrix()
    np.testing.assert_allclose(R.reshape(F[..., :3, :3].shape), F[..., :3, :3], atol=1e-12)
    # link1's prism (z 0 .. 0.3 in its frame) lies along link1's capsule (a cylinder there in the file)
    axis = F[:, 1, :3, :3] @ np.array([[0, 0, 0], [0, 0, 0.3]]).T + F[:, 1, :3, 3:]
    np.testing.assert_allclose(np.swapaxes(axis, 1, 2), robot.link_ends(robot.fk(mesh_run["q"]))[:, 1], atol=1e-12)
    # base and link1 have no pairs, link2 is clear of the ball, link3 and link4 (with the hand) near it
    assert s.visual_link_colors(0) == [UNPAIRED, UNPAIRED, CLEAR, NEAR, NEAR]
    assert tint(MESH_GREY, CLEAR) == MESH_GREY and tint(MESH_GREY, UNPAIRED) == MESH_GREY
    assert tint(MESH_GREY, NEAR) == (218, 176, 106)
    plain, blue = visual_mesh(robot.visuals[1]), visual_mesh(robot.visuals[3])
    assert plain is not None and plain.glb is None and len(plain.mesh.faces) == 24  # no colour of its own
    assert blue is not None and blue.glb is not None and blue.glb[:4] == b"glTF"  # its material's blue
    assert visual_mesh(robot.visuals[1]) is plain  # each file is read once
    (tmp_path / "bad.obj").write_text("not a mesh")
    with pytest.warns(UserWarning, match=r"bad\.obj of link 'x': cannot read it"):
        assert visual_mesh(Visual(1, robot.visuals[1].origin, file=str(tmp_path / "bad.obj"), name="x")) is None
    assert RunScene.from_run(run).links is None  # a preset: no visuals


def test_the_viewer_draws_a_urdf_robots_meshes_with_its_capsules_a_layer(mesh_run, tmp_path):
    pytest.importorskip("viser")
    from redopt.viewer.browser import Browser, find_chromium

    with redopt.show(mesh_run, port=0) as viewer:
        assert viewer.nodes("arms") == [
            f"/run0/visuals/link{k}/visual{i}" for k, i in ((0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (4, 5))
        ]
        assert viewer.nodes("capsules") == [f"/run0/arm/{name}" for name in mesh_run.link_names]
        assert viewer.layer_visible("arms") and not viewer.layer_visible("capsules")
        if find_chromium() is None:
            pytest.skip("no chromium on PATH")
        with Browser(size=(800, 600)) as browser:
            browser.open(viewer.url)
            assert viewer.wait_for_client(20.0), "the page did not connect to the viewer"
            # on a loaded machine a frame can look settled before its meshes or materials are: up to 3 tries
            for _ in range(3):
                viewer.set_layer("arms", True)
                viewer.set_layer("capsules", False)
                meshes = _pixels(browser.settled_screenshot(tmp_path / "meshes.png", most=8.0))
                viewer.set_layer("arms", False)
                bare = _pixels(browser.settled_screenshot(tmp_path / "bare.png", most=8.0))
                viewer.set_layer("capsules", True)
                capsules = _pixels(browser.settled_screenshot(tmp_path / "capsules.png", most=8.0))
                arm = np.abs(meshes - bare).sum(axis=-1) > 60  # where the meshes are
                r, g, b = (meshes[..., i][arm].astype(int) for i in range(3))
                orange = (r > g + 40) & (g > b + 40)  # link1: its URDF material
                blue = (b > r + 60) & (b > g + 40)  # link3: its file's material
                grey = (np.abs(r - g) < 12) & (np.abs(g - b) < 12) & (r > 120)  # link2: no colour given
                if arm.sum() > 2000 and min(orange.sum(), blue.sum(), grey.sum()) > 200:
                    break
    assert arm.sum() > 2000, f"the meshes cover only {arm.sum()} pixels"
    assert orange.sum() > 200 and blue.sum() > 200 and grey.sum() > 200, (orange.sum(), blue.sum(), grey.sum())
    capsule = np.abs(capsules - bare).sum(axis=-1) > 60
    assert capsule.sum() > 2000 and (capsule & arm).sum() > 0.5 * arm.sum()  # the capsules hold the meshes
    r, g, b = (capsules[..., i][capsule].astype(int) for i in range(3))
    assert ((g > r + 20) & (g > b + 10)).sum() > 100  # link2 clear: green (translucent)


def _mesh_arm_with_a_mesh_outside(tmp_path: Path) -> tuple[Path, Path]:
    """The mesh arm copied, link1's visual a mesh by absolute path outside the URDF's folders."""
    import shutil

    arm = tmp_path / "mesh_arm"
    shutil.copytree(MESH_SCENE.parent, arm)
    private = tmp_path / "private" / "secret_part.obj"
    private.parent.mkdir()
    shutil.copy(arm / "meshes" / "prism.obj", private)
    urdf = arm / "urdf" / "mesh_arm.urdf"
    text = urdf.read_text()
    first = 'filename="package://mesh_arm/meshes/prism.obj"'
    assert first in text
    urdf.write_text(text.replace(first, f'filename="{private}"', 1))
    return arm / "scene.toml", private


def test_meshes_outside_the_urdfs_folders_are_neither_drawn_nor_recorded(tmp_path, capsys):
    pytest.importorskip("viser")
    scene, private = _mesh_arm_with_a_mesh_outside(tmp_path)
    scenario = redopt.load_scenario(scene)
    own = {Path(v.file).name: v.own for v in scenario.robot.visuals if v.file}
    assert own == {"secret_part.obj": False, "prism.obj": True, "prism_blue.obj": True}  # ../meshes: in its package
    run = redopt.simulate(scenario, redopt.registry.make("pinv"), max_periods=3)
    run.save(tmp_path / "run")
    with pytest.warns(UserWarning, match="outside the URDF's own folders not drawn"):
        viewer = redopt.show(run, port=0)
    with viewer:
        assert viewer.outside == [str(private)] and str(private) not in viewer.meshes
        assert "/run0/visuals/link1/visual1" not in viewer.nodes("arms")
        page = viewer.record(tmp_path / "run.viser")
    assert b"/run0/visuals/link1/visual1" not in page.read_bytes()
    with redopt.show(run, port=0, any_mesh=True) as viewer:  # asked for: drawn
        assert viewer.outside == [] and str(private) in viewer.meshes
        assert "/run0/visuals/link1/visual1" in viewer.nodes("arms")
    with pytest.warns(UserWarning, match="outside the URDF's own folders"):
        assert main(["show", str(tmp_path / "run"), "--record", str(tmp_path / "cli.html")]) == 0
    out = capsys.readouterr().out
    assert "it carries 2 mesh file(s) from" in out and "prism.obj, prism_blue.obj" in out and "secret" not in out


def test_strings_from_a_run_reach_the_gui_escaped(run, tmp_path):
    pytest.importorskip("viser")
    import dataclasses

    from redopt.viewer.server import escaped

    hostile = '<img src=x onerror="alert(1)">[click](javascript:alert(1)) **b** `c`\n# h'
    assert escaped(hostile) == (
        "&lt;img src=x onerror=&quot;alert\\(1\\)&quot;&gt;\\[click\\]\\(javascript:alert\\(1\\)\\) \\*\\*b\\*\\* "
        "\\`c\\` \\# h"
    )
    bad = dataclasses.replace(run, resolver=hostile, status=hostile)
    with redopt.show(bad, port=0) as viewer:
        texts = [viewer._legend(), viewer._metrics_table(), viewer._status.content]
        viewer.set_time(0.03)
        texts.append(viewer._status.content)
    for text in texts:
        assert "<img" not in text and "](" not in text and "alert(1)" not in text


def test_package_names_do_not_widen_the_urdfs_own_folders(tmp_path):
    scene, private = _mesh_arm_with_a_mesh_outside(tmp_path)
    urdf = scene.parent / "urdf" / "mesh_arm.urdf"
    for name in (f"package:///{str(private).lstrip('/')}", f"package://{'/'.join(private.parts[1:])}"):
        urdf.write_text(urdf.read_text().replace(f'filename="{private}"', f'filename="{name}"', 1))
        robot = redopt.load_scenario(scene).robot
        marks = {Path(v.file).name: v.own for v in robot.visuals if v.file}
        assert marks.get("secret_part.obj") is False, (name, marks)
        urdf.write_text(urdf.read_text().replace(f'filename="{name}"', f'filename="{private}"', 1))


def test_show_reads_no_run_through_a_link_in_a_results_directory(run, tmp_path):
    from redopt.files import UnsafePathError
    from redopt.viewer import load_runs

    results = tmp_path / "results"
    folder = results / "runs" / f"{run.scenario}-{run.resolver}-s0-0123456789abcdef"
    run.save(tmp_path / "elsewhere")
    folder.parent.mkdir(parents=True)
    folder.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(UnsafePathError, match="symbolic link"):
        load_runs([str(results), "0123456789abcdef"])


def test_moving_bodies_are_drawn_where_they_are_at_the_time_shown():
    pytest.importorskip("viser")
    scenario = redopt.load_scenario("crossing")
    run = redopt.simulate(scenario, redopt.registry.make("pinv"), max_periods=60)
    moving = [b.name for b in scenario.world.bodies if b.motion is not None]
    assert moving
    with redopt.show(run, port=0) as viewer:
        seen = []
        for t in (0.0, 1.5):
            viewer.set_time(t)
            k = viewer.scenes[0].index(t)
            poses = scenario.world.poses_at(float(run["t"][k]))
            for name in moving:
                n = [b.name for b in scenario.world.bodies].index(name)
                centre, _ = viewer.body_pose(name)
                np.testing.assert_allclose(centre, poses[n, :, 3], atol=1e-6)
                seen.append(centre)
        assert not np.allclose(seen[0], seen[len(moving)])  # it moved between the two times
