"""The reproduction tables and figures, on a small paper-like suite of 2 s runs."""

from __future__ import annotations

import dataclasses
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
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


@pytest.fixture(scope="module")
def one_seed_dir(tmp_path_factory):
    """Two 1.5 s cases, one seed, t~ = 1.2 s: every spread has n < 2 and the previews of i = 2, 3
    (2.4 s, 3.6 s) end after the run."""
    d = tmp_path_factory.mktemp("one_seed")
    data = tomllib.loads((SCENARIOS / "straight.toml").read_text())
    data["duration"] = 1.5
    (d / "straight.toml").write_text(tomli_w.dumps(data))
    suite = {
        "name": "one_seed_paper",
        "scenarios": ["straight.toml"],
        "seeds": 1,
        "resolvers": [{"name": n, "params": {"count": 3, "interval": 1.2}} for n in ("multipreview", "predictive")],
    }
    (d / "suite.toml").write_text(tomli_w.dumps(suite))
    run_suite(d / "suite.toml", d / "out", executor="inline", progress=False)
    return d / "out"


def _table_blocks(text: str) -> list[list[str]]:
    blocks: list[list[str]] = [[]]
    for line in text.splitlines():
        if line.startswith("|"):
            blocks[-1].append(line)
        elif blocks[-1]:
            blocks.append([])
    return [b for b in blocks if b]


def test_reproduce_of_one_seed_warns_of_nothing_and_says_n_lt_2(one_seed_dir, tmp_path, capsys):
    """`redopt reproduce` on one seed: no numpy warning (each turned into an error here), no
    "± nan", and every Markdown table has as many cells in each row as in its header."""
    from redopt.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["reproduce", str(one_seed_dir), "--out", str(tmp_path / "rep")]) == 0
    captured = capsys.readouterr()
    assert "Warning" not in captured.err and "nan" not in captured.out
    text = (tmp_path / "rep" / "reproduction.md").read_text()
    assert "nan" not in text and "(n < 2)" in text
    pred = prediction_table(load_paper(one_seed_dir), "straight")
    assert list(pred["i"]) == [1]  # i = 2, 3 look past the end of a 1.5 s run: no row
    for block in _table_blocks(text):
        widths = {len(re.split(r"(?<!\\)\|", row)) for row in block}
        assert len(widths) == 1, block


def test_markdown_tables_escape_the_pipe():
    from redopt.bench.report import markdown_table

    table = markdown_table(pd.DataFrame({"max |dq| near 9 s": ["a|b"], "n": [1.0]}))
    header, _, row = table.splitlines()
    assert header == "| max \\|dq\\| near 9 s | n |" and row == "| a\\|b | 1 |"


def test_paper_figures_keep_legends_off_the_data_and_name_missing_intervals(one_seed_dir):
    from redopt.paper import angle_figure, index_figure
    from redopt.plot import pyplot

    res = load_paper(one_seed_dir)
    for fig in (angle_figure(res, "straight", 0), index_figure(res, "straight", "amsip")):
        assert fig.legends and not any(ax.get_legend() for ax in fig.axes)  # one legend, beside the panels
        empty = [ax for ax in fig.axes if any("no run with t~" in t.get_text() for t in ax.texts)]
        assert len(empty) == 3  # only t~ = 1.2 s has runs
        assert all(ax.get_xlabel() == "t [s]" for ax in fig.axes[2:])
        pyplot().close(fig)
