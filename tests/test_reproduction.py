"""The reproduction tables and figures, on a small paper-like suite of 2 s runs."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import redopt
from redopt.bench import run_suite
from redopt.paper import comparison_table, jump_table, load_paper, prediction_table, write_reproduction

SCENARIOS = Path(__file__).resolve().parents[1] / "redopt" / "scenarios"


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    for name in ("straight", "curve"):
        data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
        data["duration"] = 2.0
        (d / f"{name}.toml").write_text(tomli_w.dumps(data))
    suite = {
        "name": "mini_paper",
        "scenarios": ["straight.toml", "curve.toml"],
        "seeds": 2,
        "resolvers": [
            {"name": n, "params": {"count": 3}, "grid": {"interval": [0.3, 0.15]}}
            for n in ("multipreview", "predictive")
        ],
    }
    (d / "suite.toml").write_text(tomli_w.dumps(suite))
    run_suite(d / "suite.toml", d / "out", executor="process", workers=2, progress=False)
    return d / "out"


def test_tables(paper_dir):
    res = load_paper(paper_dir)
    assert len(res.table) == 16 and (res.table["status"] == "ok").all()
    pred = prediction_table(res, "straight")
    assert sorted(set(pred["t~ [s]"])) == [0.15, 0.3] and set(pred["i"]) == {1, 2, 3}
    assert np.all(pred["RMS q^ error [rad]"] > 0) and np.all(np.isfinite(pred["lead [s]"]))
    comp = comparison_table(res, "straight", "amsip_mean")
    assert list(comp["seeds"]) == [2, 2]
    assert jump_table(res).empty  # 2 s runs never reach t = 9 s


def test_write_reproduction(paper_dir, tmp_path):
    path = write_reproduction(paper_dir, tmp_path / "rep")
    text = path.read_text()
    assert "### straight: amsip_mean, Multi-Preview against predictive" in text
    for f in ("angles_straight_q1.png", "amsip_straight.png", "omega_curve.png", "amsi_curve.png"):
        assert (tmp_path / "rep" / f).stat().st_size > 1000


def test_each_run_is_analysed_with_its_own_robot(paper_dir):
    res = load_paper(paper_dir)
    run = res.run(str(res.table["case_id"].iloc[0]))
    assert run.scenario_source.endswith(f"{run.scenario}.toml")
    robot = res.robot(run)
    assert robot is res.robot(run)  # loaded once
    assert robot.dof == redopt.load_scenario(run.scenario_source).robot.dof
    lost = dataclasses.replace(run, scenario_source="/nowhere/gone.toml", scenario="gone")
    with pytest.raises(redopt.ConfigError, match=r"of the gone/.* runs \('/nowhere/gone.toml'\) does not load"):
        res.robot(lost)
