"""The 3-D viewer (redopt.viewer, docs/viewer.md): a short run served on a free loopback port and
loaded in real headless Chromium, which connects and draws the scene with the arm in it (a
screenshot with the arm shown differs from one with it hidden, where the arm is, in the links'
colours); the viewer then stops with its port free and its threads gone. Besides: the recording
files, where runs are found (a case-id prefix), overlays on different scenes refused, and the
command's one line when viser is missing. Skipped without viser; the browser test without Chromium."""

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


@pytest.fixture(scope="module")
def run() -> redopt.Run:
    return redopt.simulate(redopt.load_scenario("cluttered"), redopt.registry.make("pinv"), max_periods=30)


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
            shown = _pixels(browser.settled_screenshot(tmp_path / "shown.png", most=8.0))
            viewer.set_layer("arms", False)
            hidden = _pixels(browser.settled_screenshot(tmp_path / "hidden.png", most=8.0))
    finally:
        viewer.stop()
    assert viewer.connections >= 1
    assert shown.shape == (768, 1024, 3) and shown.std() > 20, "a blank page"
    arm = np.abs(shown - hidden).sum(axis=-1) > 60  # where hiding the arm changed the image
    rows, cols = np.nonzero(arm)
    assert arm.sum() > 2000, f"the arm covers only {arm.sum()} pixels"
    assert cols.mean() < 620, "the arm is not in the 3-D view (left of the GUI panel)"
    r, g, b = (shown[..., i][arm] for i in range(3))
    green = (g > r + 40) & (g > b + 20)  # scene.CLEAR, shaded
    amber = (r > g + 15) & (g > b + 60)  # scene.NEAR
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
