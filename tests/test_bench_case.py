"""Numbers a user can trust: case ids that follow the code, seeds that carry information, reports
that never praise a collision."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.bench import load, load_suite, run_suite, write_report
from redopt.perturb import Perturbation
from redopt.scenario import load_instance

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "benchmarks" / "smoke_scene.toml"

PLUGIN = '''
from solvers.pinv import Pinv


class Mine(Pinv):
    """Damped pseudo-inverse.

    Args:
        damping: Damping [m].
    """

    name = "mine"

    def __init__(self, damping: float = {damping}) -> None:
        super().__init__(kp=2.0 if damping > 0.1 else None)
        self.damping = damping
'''


def _plugin(root: Path, damping: float) -> None:
    (root / "mine_plugin.py").write_text(textwrap.dedent(PLUGIN.format(damping=damping)))
    info = root / "mine_plugin-0.1.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mine-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[redopt.resolvers]\nmine = mine_plugin:Mine\n")


def _bench(args: list[str], plugins: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(plugins), os.environ.get("PYTHONPATH")]))}
    return subprocess.run(
        [sys.executable, "-m", "redopt.cli", "bench", *args], capture_output=True, text=True, env=env, timeout=300
    )


def test_an_edited_plugin_is_rerun_on_resume(tmp_path):
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    _plugin(plugins, 0.01)
    suite = tmp_path / "mine.toml"
    suite.write_text(f'name = "mine"\nscenarios = ["{SCENE}"]\nseeds = [0]\n[[resolvers]]\nname = "mine"\n')
    out = tmp_path / "out"
    first = _bench([str(suite), "--out", str(out), "--executor", "serial"], plugins)
    assert first.returncode == 0, first.stderr
    before = load(out)
    same = _bench([str(suite), "--out", str(out), "--resume"], plugins)
    assert same.returncode == 0 and "0 case(s) run" in same.stderr  # nothing changed: nothing rerun
    _plugin(plugins, 0.5)  # the default changes, and with it the tracking gain
    again = _bench([str(suite), "--out", str(out), "--resume"], plugins)
    assert again.returncode == 0, again.stderr
    assert "rerunning 1 case(s) whose mine code (1) changed" in again.stderr
    after = load(out)
    assert len(after) == 1 and after["case_id"].iloc[0] != before["case_id"].iloc[0]
    assert '"damping": 0.5' in after["effective_params"].iloc[0]
    ratio = after["tracking_rms_m"].iloc[0] / before["tracking_rms_m"].iloc[0]
    assert not 0.1 < ratio < 10  # the new code ran (its gain kp = 2 instead of the scene's 10)


def test_case_ids_cover_effective_parameters_and_code():
    suite = load_suite(ROOT / "benchmarks" / "smoke.toml")
    case = suite.cases()[0]
    identity = case.identity()
    assert identity["params"] == {"kp": None} and identity["fingerprint"] == case.fingerprint != "unknown"
    assert identity["redopt"] == redopt.__version__ and identity["perturb"] == {"q0_deg": 2.0, "bodies_m": 0.01}
    changed = [
        type(case)(**{**case.to_dict(), "fingerprint": "0" * 16}),
        type(case)(**{**case.to_dict(), "effective": {"kp": 1.0}}),
        type(case)(**{**case.to_dict(), "version": "9.9"}),
    ]
    assert len({case.case_id, *(c.case_id for c in changed)}) == 4
    assert {c.case_key for c in changed} == {case.case_key}  # the same request, other code: stale rows


def test_perturbed_seeds_differ_and_seed_zero_is_the_scene(tmp_path):
    text = SCENE.read_text()
    p = Perturbation(q0_deg=2.0, bodies_m=0.01)
    plain = redopt.load_scenario(SCENE)
    zero, _ = load_instance(text, str(SCENE), 0, p)
    one, _ = load_instance(text, str(SCENE), 1, p)
    one_again, _ = load_instance(text, str(SCENE), 1, p)
    assert np.array_equal(zero.q0, plain.q0) and zero.world.bodies == plain.world.bodies
    assert not np.array_equal(one.q0_given, plain.q0_given)
    assert np.array_equal(one.q0_given, one_again.q0_given) and one.world.bodies == one_again.world.bodies
    assert one.world.bodies[0].position == plain.world.bodies[0].position  # the target stays
    assert one.world.bodies[1].position != plain.world.bodies[1].position  # the obstacle moves
    assert np.all(np.abs(np.rad2deg(one.q0_given - plain.q0_given)) <= 2.0)
    suite = tmp_path / "p.toml"
    suite.write_text(
        f'name = "p"\nscenarios = ["{SCENE}"]\nseeds = 3\n[perturb]\nq0_deg = 2.0\nbodies_m = 0.01\n'
        '[[resolvers]]\nname = "pinv"\n'
    )
    df = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    assert len(df) == 3 and df["amsip_mean"].nunique() == 3 and df["min_clearance_m"].nunique() == 3
    alone = redopt.metrics(redopt.simulate(plain, redopt.registry.make("pinv")))
    seed0 = df[df["seed"] == 0].iloc[0]
    assert seed0["amsip_mean"] == alone["amsip_mean"] and seed0["tracking_rms_m"] == alone["tracking_rms_m"]


def test_instances_that_would_not_load_are_redrawn(tmp_path):
    # joint 4 starts at its limit (137 deg): about half the draws leave it, and are redrawn
    text = SCENE.read_text().replace("q0_deg = [0, 30, 0, 60, 0, 45, 0]", "q0_deg = [0, 30, 0, 137, 0, 45, 0]")
    p = Perturbation(q0_deg=5.0)
    seen = set()
    for seed in range(1, 7):
        sc, _ = load_instance(text, "x.toml", seed, p)
        again, _ = load_instance(text, "x.toml", seed, p)
        assert np.array_equal(sc.q0_given, again.q0_given)  # the same instance every time
        assert np.all((sc.q0_given >= sc.robot.lower) & (sc.q0_given <= sc.robot.upper))
        seen.add(round(float(np.rad2deg(sc.q0_given[3])), 6))
    assert len(seen) == 6 and max(seen) <= 137.0
    with pytest.raises(redopt.ConfigError, match=r"x.toml: perturb.q0_deg: expected at most 30, got 31.0"):
        load_instance(text + "\n[perturb]\nq0_deg = 31.0\n", "x.toml", 1)


def test_deterministic_resolver_on_an_unperturbed_scene_runs_once(tmp_path):
    suite = tmp_path / "d.toml"
    suite.write_text(
        f'name = "d"\nscenarios = ["{SCENE}"]\nseeds = 3\n[[resolvers]]\nname = "pinv"\n'
        '[[resolvers]]\nname = "multipreview"\n[resolvers.params]\ncount = 1\npopulation = 6\n'
    )
    df = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    pinv, ga = df[df["resolver"] == "pinv"], df[df["resolver"] == "multipreview"]
    assert len(pinv) == 1 and pinv["seeds_represented"].iloc[0] == 3
    assert len(ga) == 3 and (ga["seeds_represented"] == 1).all()
    text = write_report(tmp_path / "out").read_text()
    assert "1/1 (deterministic: 1 run for 3 seeds)" in text


def test_report_never_ranks_a_colliding_resolver(tmp_path):
    suite = tmp_path / "c.toml"
    suite.write_text(
        'name = "c"\nscenarios = ["cluttered"]\nseeds = [0]\n[[resolvers]]\nname = "pinv"\n[[resolvers]]\nname = "qp"\n'
    )
    df = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    pinv = df[df["resolver"] == "pinv"].iloc[0]
    qp = df[df["resolver"] == "qp"].iloc[0]
    assert pinv["collision_steps"] > 0 and qp["collision_steps"] == 0  # the scene's premise
    report = write_report(tmp_path / "out", tmp_path / "report")
    text = report.read_text()
    best = [
        line
        for line in text.splitlines()
        if line.startswith("- best") or line.startswith("- highest") or line.startswith("- fastest")
    ]
    assert best and all("pinv" not in line for line in best)
    assert any("qp" in line for line in best)
    assert "not ranked (a run collided or failed): pinv" in text
    pinv_row = next(line for line in text.splitlines() if line.startswith("| pinv |"))
    assert "COLLIDES" in pinv_row
    assert not (tmp_path / "out" / "report.md").exists()  # written where asked, not into the results
    for fig in ("quality_cost.png", "compute_time.png", "timeseries_cluttered.png"):
        assert (tmp_path / "report" / "figures" / fig).stat().st_size > 1000
