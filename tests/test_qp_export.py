"""``redopt export-qps``: the QPs of a logged qp run as a qpbenchmark test set. The problems
reproduce the resolver's own solutions, qpbenchmark runs the set with two solvers, and bad input
writes nothing."""

from __future__ import annotations

import ast
import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import qpsolvers

import redopt
from redopt.cli import main

# one pytest-xdist worker runs this module: the module's `exported` run and export are made once
pytestmark = pytest.mark.xdist_group("test_qp_export")

pytest.importorskip("qpbenchmark", reason="needs the 'test' extra")

PERIODS = 10


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A 10-period qp run of cluttered (`redopt run` of a copy 0.3 s long) and its export."""
    d = tmp_path_factory.mktemp("export")
    text = (Path(redopt.__file__).parent / "scenarios" / "cluttered.toml").read_text()
    scenario = d / "short.toml"
    scenario.write_text(text.replace("h = 0.03\n", f"h = 0.03\nduration = {PERIODS * 0.03}\n", 1))
    run_dir, out = d / "run", d / "qps"
    assert main(["run", str(scenario), "--resolver", "qp", "--out", str(run_dir), "--quiet"]) == 0
    assert main(["export-qps", str(run_dir), str(out)]) == 0
    return run_dir, out


def _module(out: Path):
    spec = importlib.util.spec_from_file_location("redopt_ik_under_test", out / "redopt_ik.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_exported_problems_give_the_resolvers_own_solutions(exported):
    run_dir, out = exported
    run = redopt.Run.load(run_dir)
    manifest = json.loads((out / "manifest.json").read_text())
    assert run.steps == PERIODS == len(manifest["problems"])
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["README.md", "manifest.json", "redopt_ik.py"] + [p["file"] for p in manifest["problems"]]
    )
    problems = list(_module(out).RedoptIk())
    n = manifest["variables"]["n"]
    rows = 0
    for k, (problem, entry) in enumerate(zip(problems, manifest["problems"], strict=True)):
        assert problem.name == Path(entry["file"]).stem and entry["period"] == k and entry["resolver_status"] == 0
        solution = qpsolvers.solve_problem(problem, "daqp")
        assert solution.found
        # the logged qdot is the QP's q_dot at t (clipped to the speed limits, which the bounds hold)
        np.testing.assert_allclose(solution.x[:n], run["qdot"][k], rtol=0, atol=1e-9)
        rows += 0 if problem.G is None else problem.G.shape[0]
        assert problem.G is None or problem.G.shape[0] == entry["collision_rows"]
    assert rows > 0  # cluttered: some collision dampers are active from the start
    assert problems[0].P[n, n] == run.params["slack_weight"]  # the resolver's own scaling


def test_the_test_set_module_needs_numpy_and_qpbenchmark_only(exported):
    _, out = exported
    tree = ast.parse((out / "redopt_ik.py").read_text())
    imported = {a.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert imported <= {"__future__", "collections", "json", "pathlib", "typing", "numpy", "qpbenchmark"}


def test_qpbenchmark_solves_the_set_with_daqp_and_osqp(exported, tmp_path):
    _, original = exported
    out = tmp_path / "qps"
    shutil.copytree(original, out)
    results = out / "results.csv"
    qpbenchmark = Path(sys.executable).with_name("qpbenchmark")
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    for solver in ("daqp", "osqp"):
        done = subprocess.run(
            [str(qpbenchmark), str(out / "redopt_ik.py"), "--results-path", str(results), "run"]
            + ["--solver", solver, "--author", "redopt-tests"],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 0, done.stderr[-2000:]
    with results.open() as f:
        rows = list(csv.DictReader(f))
    default = [r for r in rows if r["settings"] == "default"]
    assert sorted({r["solver"] for r in rows}) == ["daqp", "osqp"]
    assert len(default) == 2 * PERIODS and all(r["found"] == "True" for r in default)
    assert max(float(r["primal_residual"]) for r in default) < 1e-6
    assert (out / "redopt_ik.md").is_file()  # qpbenchmark's report


def test_force_replaces_an_earlier_export_and_nothing_else(exported, tmp_path, capsys):
    run_dir, original = exported
    out = tmp_path / "qps"
    shutil.copytree(original, out)
    (out / "__pycache__").mkdir()  # what an import of the module leaves
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in original.iterdir())
    (out / "results.csv").write_text("mine")
    capsys.readouterr()
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert "holds files an export did not write (results.csv)" in capsys.readouterr().err
    assert (out / "results.csv").read_text() == "mine"
    (out / "results.csv").unlink()
    outside = tmp_path / "outside.py"
    outside.write_text("mine")
    (out / "redopt_ik.py").unlink()
    (out / "redopt_ik.py").symlink_to(outside)  # --force must not write through it
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert "holds files an export did not write (redopt_ik.py)" in capsys.readouterr().err
    assert outside.read_text() == "mine"


def _edited_run(run_dir: Path, dest: Path, **params) -> Path:
    shutil.copytree(run_dir, dest)
    meta = json.loads((dest / "run.json").read_text())
    meta["params"].update(params)
    (dest / "run.json").write_text(json.dumps(meta))
    return dest


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "not a run directory"),
        ("results", "a results directory, not a run directory"),
        ("pinv", "a run of resolver 'pinv'; only a run of the QP resolver (qp) has QPs to export"),
        ("not_reproduced", "does not reproduce the logged q: it differs from period 1"),
        ("scenario_moved", "the run's scenario file"),
        ("out_not_empty", "exists and is not empty; pass --force"),
        ("out_is_a_file", "exists and is not a directory"),
        ("out_in_run", "inside the run directory"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(exported, tmp_path, capsys, case, message):
    run_dir, _ = exported
    out = tmp_path / "out"
    if case == "missing":
        run_dir = tmp_path / "nothing"
    elif case == "results":
        run_dir = tmp_path / "results"
        run_dir.mkdir()
        (run_dir / "results.parquet").write_text("")
    elif case == "pinv":
        scenario = redopt.load_scenario(run_dir.parent / "short.toml")
        run = redopt.simulate(scenario, redopt.registry.make("pinv"), max_periods=2)
        run_dir = run.save(tmp_path / "pinv")
    elif case == "not_reproduced":
        run_dir = _edited_run(run_dir, tmp_path / "edited", max_speed=0.5)
    elif case == "scenario_moved":
        run_dir = tmp_path / "moved"
        shutil.copytree(exported[0], run_dir)
        meta = json.loads((run_dir / "run.json").read_text())
        meta["scenario_source"] = str(tmp_path / "gone.toml")
        meta["scenario_text"] = ""  # a run of an earlier redopt, which recorded the file only
        (run_dir / "run.json").write_text(json.dumps(meta))
    elif case == "out_not_empty":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    elif case == "out_is_a_file":
        out.write_text("mine")
    elif case == "out_in_run":
        run_dir = tmp_path / "copy"
        shutil.copytree(exported[0], run_dir)
        out = run_dir / "qps"
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    capsys.readouterr()
    assert main(["export-qps", str(run_dir), str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("redopt: error: ") and message in err, err
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


def test_a_moved_scenario_file_is_given_with_scenario(exported, tmp_path):
    run_dir, _ = exported
    moved = tmp_path / "moved"
    shutil.copytree(run_dir, moved)
    meta = json.loads((moved / "run.json").read_text())
    meta["scenario_source"] = "gone.toml"
    (moved / "run.json").write_text(json.dumps(meta))
    assert (
        main(["export-qps", str(moved), str(tmp_path / "qps"), "--scenario", str(run_dir.parent / "short.toml")]) == 0
    )
    assert len(json.loads((tmp_path / "qps" / "manifest.json").read_text())["problems"]) == PERIODS


def test_a_planted_manifest_names_no_file_force_may_delete(exported, tmp_path, capsys):
    run_dir, original = exported
    out = tmp_path / "qps"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    (out / "manifest.json").write_text(json.dumps({"problems": [{"file": "thesis.tex"}, {"file": "../x_p1.npz"}]}))
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert "holds files an export did not write (manifest.json, thesis.tex)" in capsys.readouterr().err
    assert (out / "thesis.tex").read_text() == "mine"
    (out / "thesis.tex").unlink()
    # a name of an export's shape is not enough: the list must be one an export writes
    (out / "thesis_p2024.npz").write_bytes(b"mine")
    (out / "manifest.json").write_text(json.dumps({"problems": [{"file": "thesis_p2024.npz"}]}))
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert (out / "thesis_p2024.npz").read_bytes() == b"mine"
    (out / "thesis_p2024.npz").unlink()
    (out / "manifest.json").unlink()
    (out / "README.md").write_text("mine")  # no manifest: not an export, its README is the user's
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert (out / "README.md").read_text() == "mine"
    (out / "README.md").unlink()
    os.mkfifo(out / "manifest.json")  # read without blocking, then refused as not an export's
    assert main(["export-qps", str(run_dir), str(out), "--force"]) == 2
    assert "manifest.json" in capsys.readouterr().err
