"""The plug-in package of examples/plugin (docs/resolvers.md, A plug-in package) works as the page
says: its entry point, declared in its pyproject.toml, makes ``dls`` a registered resolver here and
in worker processes, and a one-case suite runs it. No pip: the package is copied to a temporary
folder with the ``.dist-info`` folder an install would write (its entry points read from the
pyproject.toml), and that folder goes on the path."""

from __future__ import annotations

import os
import re
import shutil
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.bench import run_suite, suite_from_dict
from redopt.resolved_rate import ResolvedRateLaw
from redopt.simulate import observe

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "plugin"
PAGE = ROOT / "docs" / "resolvers.md"
SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")


def _files() -> list[Path]:
    return sorted(p for p in EXAMPLE.rglob("*") if p.is_file() and "__pycache__" not in p.parts)


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The example as an install would leave it: its package and a dist-info folder with the
    entry points of its pyproject.toml, on sys.path and on the PYTHONPATH of child processes."""
    site = tmp_path / "site"
    shutil.copytree(EXAMPLE, site, ignore=shutil.ignore_patterns("__pycache__"))
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    groups = project["entry-points"]
    (info / "entry_points.txt").write_text(
        "".join(f"[{g}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) for g, eps in groups.items())
    )
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")])))
    yield site
    for name in [m for m in sys.modules if m == "redopt_dls" or m.startswith("redopt_dls.")]:
        del sys.modules[name]


def test_the_page_shows_the_example_as_it_is():
    """Every file of examples/plugin appears on the page, whole, as a code block."""
    text = PAGE.read_text()
    blocks = re.findall(r"```\w*\n(.*?)```", text, flags=re.S)
    files = _files()
    assert {p.name for p in files} >= {"pyproject.toml", "__init__.py", "dls.py"}
    for path in files:
        rel = path.relative_to(EXAMPLE).as_posix()
        assert f"`examples/plugin/{rel}`" in text, rel
        assert path.read_text() in blocks, f"docs/resolvers.md shows another {rel} than examples/plugin has"


def test_the_entry_point_registers_dls(installed):
    assert "dls" in redopt.registry.available()
    cls = redopt.registry.get("dls")
    assert cls.__module__ == "redopt_dls.dls" and Path(sys.modules[cls.__module__].__file__).is_relative_to(installed)
    assert list(cls.parameters()) == ["damping", "kp"]
    assert cls.stochastic is False and cls.geometry == ""
    with pytest.raises(redopt.ValueRangeError, match=r"damping: expected a finite number in \[0, 1\] m/rad, got -1"):
        redopt.registry.make("dls", damping=-1)


def test_dls_is_damped_least_squares(installed):
    """The step, with the compiled hand kernel, is J^T (J J^T + lambda^2 I)^-1 times the task, as
    numpy's kinematics give it, and the same as ResolvedRateLaw with that constant damping at t."""
    scenario = redopt.load_scenario("straight")
    robot = scenario.robot
    dls = redopt.registry.make("dls", damping=0.1)
    dls.reset(scenario, np.random.default_rng(0))
    for q in robot.random_configurations(np.random.default_rng(3), 4):
        obs = observe(scenario, 0.6, q, q)
        J = robot.hand_jacobian(q)
        task = obs.target_velocity + scenario.kp * (obs.target - robot.hand_position(q))
        expected = J.T @ np.linalg.solve(J @ J.T + 0.01 * np.eye(3), task)
        cmd = dls.step(obs)
        np.testing.assert_allclose(cmd.qdot, expected, rtol=1e-9, atol=1e-12)
        law = ResolvedRateLaw(obs, scenario.kp, damping=0.1)
        np.testing.assert_allclose(cmd.qdot, law(obs.t, obs.q), rtol=1e-9, atol=1e-12)


def test_a_one_case_suite_runs_it_in_a_worker_process(installed, tmp_path):
    suite = suite_from_dict(
        {"name": "plugin", "scenarios": [SCENE], "resolvers": [{"name": "dls", "params": {"damping": 0.02}}]},
        "plugin.toml",
    )
    assert [c.label for c in suite.cases()] == ["dls(damping=0.02)"]
    table = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    row = table.iloc[0]
    assert row["status"] == "ok", row["reason"]
    assert row["steps"] == 50 and row["tracking_rms_m"] < 1e-3
    assert row["fingerprint"] not in ("", "unknown")  # the plug-in's source files, read from disk


def test_the_page_states_what_dls_tracks_to(installed):
    """``redopt run straight --resolver dls --param damping=0.02`` tracks as the page says."""
    stated = re.search(r"prints, among the metrics, `tracking_rms_m ([\d.e-]+)`", " ".join(PAGE.read_text().split()))
    assert stated, "the page no longer states what dls tracks to"
    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("dls", damping=0.02), seed=0)
    assert redopt.metrics(run)["tracking_rms_m"] == pytest.approx(float(stated.group(1)), rel=1e-4)


def test_the_benchmark_of_the_page_runs(capsys, monkeypatch):
    """benchmarks/bench_hand_kernel.py (the page's ratio of step times) runs; one round, nothing timed
    for a claim. It checks itself that the numpy and the kernel step give the same command."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import bench_hand_kernel

    try:
        bench_hand_kernel.main(rounds=1, calls=1)
    finally:
        for name in ("bench_hand_kernel", "redopt_dls", "redopt_dls.dls"):
            sys.modules.pop(name, None)
    out = capsys.readouterr().out
    assert "numpy DLS / pinv = " in out and "hand_kernel DLS / pinv = " in out
