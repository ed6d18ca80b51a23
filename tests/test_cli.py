"""The redopt command line: run, list, demo, and errors without tracebacks.

The command line says what is happening: compiles announced once, --version, --quiet,
--no-progress, --dry-run, did-you-mean, output folders that are refused or forced, readable run
folder names (old ones still load), one file mode, a readable `redopt list`, help on every
argument."""

from __future__ import annotations

import argparse
import json
import os
import re
import textwrap
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import pandas as pd
import pytest

import redopt
from redopt.bench import load, load_run, write_report
from redopt.bench.results import RESULTS_FILE
from redopt.cli import DESCRIPTION, build_parser, main
from redopt.files import file_mode, umask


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


ROOT = Path(__file__).resolve().parents[1]

SMOKE = ROOT / "benchmarks" / "smoke.toml"

SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")

CASE_ID = re.compile(r"^[0-9a-f]{16}$")

TINY = """\
name = "tiny"
q0_deg = [20.0, 40.0, 30.0]
start = "ik"
h = 0.05

[robot]
preset = "planar"
n = 3

[path]
type = "segment"
start = [0.5, 0.3, 0.0]
end = [0.5, 0.4, 0.0]
duration = 0.3

[[bodies]]
name = "ball"
shape = "sphere"
radius = 0.05
position = [0.0, -0.6, 0.0]
"""

KERNEL_NOTE = "compiling the QP's geometry kernel for 'tiny', code "


def _cli(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return str(path)


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every entry under ``root``: its mode bits and modification time."""
    return {str(p.relative_to(root)): (p.stat().st_mode & 0o777, p.stat().st_mtime_ns) for p in root.rglob("*")}


def test_a_compile_is_announced_once_on_a_cold_cache_and_not_on_a_warm_one(tiny, tmp_path, capsys, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("REDOPT_CACHE", str(cache))
    args = ["run", tiny, "--resolver", "qp", "--param", "objective=none"]
    code, out, err = _cli([*args, "--out", str(tmp_path / "cold")], capsys)
    assert code == 0, err
    assert err.count(KERNEL_NOTE) == 1 and f"cached in {cache / 'casadi'})" in err
    assert re.search(KERNEL_NOTE + r"[0-9a-f]{8} \(once; cached in ", err), err
    notes = [line for line in err.splitlines() if line.startswith("compiling ")]
    assert len(notes) == len(set(notes)) >= 1  # each compiled function once
    assert "compiling" not in out  # stdout stays the metrics
    code, out, err = _cli([*args, "--out", str(tmp_path / "warm")], capsys)
    assert code == 0 and "compiling" not in err  # the cache hits: nothing to say


def test_quiet_drops_the_compile_note_and_prints_one_line(tiny, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("REDOPT_CACHE", str(tmp_path / "cache"))
    code, out, err = _cli(
        ["run", tiny, "--resolver", "qp", "--param", "objective=none", "--out", str(tmp_path / "q"), "--quiet"], capsys
    )
    assert code == 0 and err == ""
    assert out.count("\n") == 1 and out.startswith("tiny / qp seed 0: ok; wrote ")
    assert any((tmp_path / "cache" / "casadi").glob("geometry_kernel_*.so"))  # it did compile


def test_bench_workers_compiling_one_kernel_announce_it_once(tiny, tmp_path, capsys, monkeypatch):
    """Two warm-up workers need the same kernel at the same time: one compiles and says so, the
    other waits for it; the note reaches the client through its worker's pipe."""
    monkeypatch.setenv("REDOPT_CACHE", str(tmp_path / "cache"))
    suite = tmp_path / "two.toml"
    suite.write_text(
        f'name = "two"\nscenarios = ["{tiny}"]\nseeds = [0]\n\n[[resolvers]]\nname = "qp"\n'
        '[resolvers.params]\nobjective = "none"\n[resolvers.grid]\ncollision_gain = [0.1, 0.2]\n'
    )
    code, out, err = _cli(["bench", str(suite), "--out", str(tmp_path / "r"), "--workers", "1"], capsys)
    assert code == 0, err
    assert err.count(KERNEL_NOTE) == 1 and "warm-up (building and compiling)" in err
    assert out.strip().endswith("report.md")


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"redopt {redopt.__version__}"


def test_help_opens_with_a_sentence_and_every_argument_has_help(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    first = text.split("\n\n")[1]  # after the usage line
    assert " ".join(first.split()) == DESCRIPTION and "``" not in text

    def walk(parser: argparse.ArgumentParser, where: str) -> list[str]:
        missing = []
        for action in parser._actions:
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{where} {action.option_strings or action.dest}")
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    missing += walk(sub, f"{where} {name}")
                assert {c.dest for c in action._choices_actions} == set(action.choices)
                missing += [f"{where} {c.dest}" for c in action._choices_actions if not c.help]
        return missing

    assert walk(build_parser(), "redopt") == []


def test_quiet_bench_prints_only_its_summary_and_no_progress_keeps_the_messages(tmp_path, capsys):
    base = ["bench", str(SMOKE), "--only", "smoke/pinv/0", "--executor", "inline"]
    code, out, err = _cli([*base, "--out", str(tmp_path / "q"), "--quiet"], capsys)
    assert code == 0 and err == "" and out.count("\n") == 1 and out.startswith("1 cases (0 failed); report:")
    code, out, err = _cli([*base, "--out", str(tmp_path / "n"), "--no-progress"], capsys)
    assert code == 0 and "1 case(s) run in" in err and "case/s" not in err and "%|" not in err
    code, out, err = _cli([*base, "--out", str(tmp_path / "b")], capsys)
    assert code == 0 and "%|" in err  # the bars, for comparison


def test_dry_run_lists_the_cases_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r"
    code, text, err = _cli(["bench", str(SMOKE), "--out", str(out), "--dry-run"], capsys)
    assert code == 0 and not out.exists(), err
    lines = text.strip().splitlines()
    header, rows, summary = lines[0], lines[1:-1], lines[-1]
    assert header.split() == ["case", "id", "scenario", "resolver", "seed", "plant", "action"]
    cases = redopt.bench.load_suite(SMOKE).cases()
    assert [r.split()[0] for r in rows] == [c.case_id for c in cases]
    assert all(
        r.split()[1:5] == [c.scenario, c.label, str(c.seed), c.plant_label] for r, c in zip(rows, cases, strict=True)
    )
    assert summary.startswith("smoke: would run 6 of 6 case(s)") and "nothing written" in summary
    # with --resume: one done (skipped), one stale (its code "changed"), four new
    pinv = ["--only", "smoke/pinv/*", "--executor", "inline"]
    code, _, err = _cli(["bench", str(SMOKE), "--out", str(out), *pinv], capsys)
    assert code == 0, err
    table = pd.read_parquet(out / RESULTS_FILE)
    stale = table.index[table["seed"] == 1][0]
    table.loc[stale, ["case_id", "fingerprint"]] = ["0" * 16, "older"]
    table.to_parquet(out / RESULTS_FILE, index=False)
    before = _tree(out)
    code, text, err = _cli(["bench", str(SMOKE), "--out", str(out), "--dry-run", "--resume"], capsys)
    assert code == 0 and _tree(out) == before, err
    actions = [r.split("  ")[-1].strip() for r in text.strip().splitlines()[1:-1]]
    assert sorted(actions) == ["run"] * 4 + ["run (stale: pinv code)", "skip (done)"]
    assert text.strip().splitlines()[-1].startswith("smoke: would run 5 of 6 case(s)")
    assert "(4 new, 1 stale, 1 done)" in text
    # without --resume the dry run refuses what the run would refuse, still writing nothing
    code, _, err = _cli(["bench", str(SMOKE), "--out", str(out), "--dry-run"], capsys)
    assert code == 2 and "already holds results" in err and _tree(out) == before


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "clutterd", "--resolver", "pinv"], "; did you mean 'cluttered'?"),
        (["run", "straight", "--resolver", "gradiant"], "; did you mean 'gradient'?"),
        (["run", "straight", "--resolver", "gradient", "--param", "gian=1"], "; did you mean 'gain'?"),
        (
            ["run", "straight", "--resolver", "gradient", "--param", "gian=1", "--param", "kpp=1"],
            "; did you mean 'gain' (for 'gian'), 'kp' (for 'kpp')?",
        ),
    ],
)
def test_did_you_mean(argv, message, tmp_path, capsys):
    code, _, err = _cli([*argv, "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and err.count("\n") == 1 and err.rstrip().endswith(message)
    assert "available:" in err or "shipped scenarios:" in err or "valid parameters:" in err  # the list stays
    assert not (tmp_path / "x").exists()


def test_no_suggestion_for_a_name_like_none_of_them(capsys, tmp_path):
    code, _, err = _cli(["run", "straight", "--resolver", "zzzz", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "did you mean" not in err


def test_run_refuses_an_existing_out_unless_forced(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["run", SCENE, "--resolver", "pinv", "--out", str(out)]
    assert _cli(args, capsys)[0] == 0
    before = _tree(out)
    code, stdout, err = _cli(args, capsys)
    assert code == 2 and err.count("\n") == 1 and "exists and is not empty; pass --force" in err
    assert stdout == "" and _tree(out) == before  # nothing written
    code, _, err = _cli([*args, "--force"], capsys)
    assert code == 0, err
    assert all(_tree(out)[f][1] > before[f][1] for f in ("run.npz", "run.json", "metrics.json", "run.png"))


def test_bench_refuses_a_foreign_nonempty_out_and_force_deletes_only_its_own(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    base = ["bench", str(SMOKE), "--only", "smoke/pinv/0", "--executor", "inline", "--out", str(out)]
    code, _, err = _cli(base, capsys)
    assert code == 2 and "exists and is not empty (notes.txt)" in err and err.count("\n") == 1
    code, _, err = _cli([*base, "--force"], capsys)
    assert code == 2 and "holds files redopt did not write (notes.txt)" in err and err.count("\n") == 1
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # nothing written
    (out / "notes.txt").unlink()
    assert _cli(base, capsys)[0] == 0
    first = load(out)["case_id"].tolist()
    code, _, err = _cli(base, capsys)
    assert code == 2 and "already holds results; pass --resume to continue them, --force" in err
    code, _, err = _cli([*base, "--force"], capsys)
    assert code == 0, err
    deleted = next(line for line in err.splitlines() if line.startswith("--force: deleting"))
    assert "results.parquet" in deleted and "runs/ (1 run folder)" in deleted and "report.md" in deleted
    assert load(out)["case_id"].tolist() == first
    code, _, err = _cli([*base, "--force", "--resume"], capsys)
    assert code == 2 and "--force and --resume: choose one" in err


def test_run_folders_have_readable_names_and_old_ones_still_load(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli(["run", SCENE, "--resolver", "pinv"], capsys)[0] == 0
    (folder,) = (tmp_path / "runs").iterdir()
    name, case_id = folder.name.rsplit("-", 1)
    assert name == "smoke-pinv-s0" and CASE_ID.match(case_id)
    code, _, err = _cli(["run", SCENE, "--resolver", "pinv"], capsys)  # the same case again: its folder
    assert code == 2 and f"{Path('runs') / folder.name} (the default folder: this case ran before)" in err
    out = tmp_path / "results"
    assert _cli(["bench", str(SMOKE), "--only", "smoke/*/0", "--executor", "inline", "--out", str(out)], capsys)[0] == 0
    table = load(out)
    for row in table.to_dict("records"):
        expected = out / "runs" / f"smoke-{row['resolver']}-s0-{row['case_id']}"
        assert expected.is_dir() and load_run(out, row["case_id"]).resolver == row["resolver"]
    old = table["case_id"][0]
    (out / "runs" / f"smoke-{table['resolver'][0]}-s0-{old}").rename(out / "runs" / old)  # as written before
    assert load_run(out, old).resolver == table["resolver"][0]
    write_report(out)  # every reader finds both
    with pytest.raises(redopt.ConfigError, match="no run folder of case '0000000000000000'"):
        load_run(out, "0" * 16)


def test_output_files_get_one_mode(tmp_path, capsys):
    run_out, bench_out = tmp_path / "run", tmp_path / "bench"
    assert _cli(["run", SCENE, "--resolver", "pinv", "--out", str(run_out)], capsys)[0] == 0
    assert _cli(["bench", str(SMOKE), "--only", "smoke/pinv/0", "--out", str(bench_out)], capsys)[0] == 0
    for root in (run_out, bench_out):
        files = {p: p.stat().st_mode & 0o777 for p in root.rglob("*") if p.is_file()}
        dirs = {p: p.stat().st_mode & 0o777 for p in root.rglob("*") if p.is_dir()}
        assert files and set(files.values()) == {file_mode()}, files
        assert set(dirs.values()) <= {0o777 & ~umask()}, dirs
    assert file_mode() == 0o666 & ~umask() and (run_out / "run.npz").stat().st_mode & 0o777 != 0o600


def test_list_wraps_whole_lines_and_shows_readable_types(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")

    @redopt.registry.register
    class LongWinded(redopt.Resolver):
        """A resolver whose summary is one long sentence that runs on past the first line of its
        docstring, and ends here.

        More detail that is not the summary."""

        name = "longwinded"
        weights: tuple[float, ...] = redopt.settings.setting("Weights k_i", default=(0.5, 0.5))
        options: Mapping[str, float] = redopt.settings.setting("A table", default=MappingProxyType({}))

        def step(self, obs):  # pragma: no cover - never run
            raise NotImplementedError

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(len(line) <= 80 for line in out.splitlines()), max(out.splitlines(), key=len)
    flat = " ".join(out.split())
    assert textwrap.dedent(" ".join(LongWinded.__doc__.split("\n\n")[0].split())) in flat
    assert "More detail" not in out
    for shown in (
        "kp : number or none = none",
        "gain : number = 200.0",
        "horizon : whole number = 10",
        "collisions : true/false = true",
        "weights : normalised, unit, printed or list of numbers = normalised",
        "solver_options : table (JSON) = {}",
        "weights : list of numbers = 0.5,0.5",
    ):
        assert shown in flat, shown
    assert "collections.abc" not in out and "Mapping[" not in out and "| None" not in out
    # the description of a setting is whole: its last words are there
    mpc = redopt.registry.get("mpc").parameters()["solver_options"].doc
    assert " ".join(mpc.split()) in flat


def test_list_and_table_parameters_are_written_as_cli_md_says(tmp_path, capsys):
    cli_md = (ROOT / "docs" / "cli.md").read_text()
    assert "--param weights=0.5,0.3,0.2" in cli_md and """--param solver_options='{"ipopt.tol": 1e-8}'""" in cli_md
    code, _, err = _cli(
        ["run", SCENE, "--resolver", "multipreview", "--param", "weights=0.5,0.3,0.2", "--out", str(tmp_path / "w")],
        capsys,
    )
    assert code == 0, err
    assert json.loads((tmp_path / "w" / "run.json").read_text())["params"]["weights"] == [0.5, 0.3, 0.2]
    spec = redopt.registry.get("mpc").parameters()["solver_options"]
    assert redopt.registry.coerce_param("mpc", spec, '{"ipopt.tol": 1e-8}') == {"ipopt.tol": 1e-8}


def test_every_command_and_option_is_in_cli_md():
    text = (ROOT / "docs" / "cli.md").read_text()
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        assert f"redopt {name}" in text, name
        for action in command._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help":
                    assert option in text, f"{name} {option}"
    assert "--version" in text
    assert os.path.exists(ROOT / ".gitignore")


def test_a_suite_file_suggests_the_parameter_it_misspells(tmp_path):
    from redopt.bench.suite_file import load_suite

    suite = tmp_path / "typo.toml"
    lines = ['name = "typo"', 'scenarios = ["straight"]', "seeds = [0]", "[[resolvers]]", 'name = "gradient"']
    suite.write_text("\n".join([*lines, "params = { gian = 5.0 }", ""]))
    expected = r"has no parameter 'gian'; valid parameters: .*; did you mean 'gain'\?$"
    with pytest.raises(redopt.UnknownNameError, match=expected):
        load_suite(suite)
