"""The redopt command line: run, list, demo, and errors without tracebacks."""

from __future__ import annotations

import json

import pytest

from redopt.cli import main


def test_run_json_writes_outputs(tmp_path, capsys):
    rc = main(["run", "straight", "--resolver", "pinv", "--json", "--out", str(tmp_path / "r")])
    assert rc == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["status"] == "ok" and scores["tracking_rms_m"] < 1e-4
    for f in ("run.npz", "run.json", "metrics.json", "run.png"):
        assert (tmp_path / "r" / f).stat().st_size > 0
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == scores


def test_run_human_summary(tmp_path, capsys):
    assert main(["run", "curve", "--resolver", "gradient", "--param", "gain=50", "--out", str(tmp_path / "g")]) == 0
    out = capsys.readouterr().out
    assert "tracking_rms_m" in out and "'gain': 50.0" in out


def test_errors_exit_2_without_traceback(capsys, tmp_path):
    cases = [
        (["run", "nowhere", "--resolver", "pinv"], "unknown name 'nowhere'"),
        (["run", "straight", "--resolver", "qq"], "unknown name 'qq'; available:"),
        (["run", "straigt", "--resolver", "pinv"], "unknown name 'straigt'; shipped scenarios:"),
        (["run", "straight", "--resolver", "gradient", "--param", "gain"], "expected key=value"),
        (["run", "straight", "--resolver", "gradient", "--param", "x=1"], "unknown parameter(s) ['x']"),
    ]
    for argv, message in cases:
        assert main(argv + ["--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_list_and_demo(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "straight" in out and "cluttered" in out and "gain : number = 200.0" in out
    assert main(["demo", "--steps", "3"]) == 0
    assert "8.933e-03" in capsys.readouterr().out


@pytest.mark.parametrize("steps", ["-3", "0", "1", "10000000000"])
def test_demo_steps_out_of_range_is_one_line(steps, capsys):
    assert main(["demo", "--steps", steps]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--steps: expected a whole number from 2 to 10000" in err[0]
