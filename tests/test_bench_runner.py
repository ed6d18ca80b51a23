"""The benchmark harness: suites, ids, executors, faults, resume, reports, bad suite files.

Hostile runs of the harness: faults of plug-ins, concurrency, killed parents, bad command lines
(one line, exit status 2, nothing written), cross-case contamination."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import WATCHDOG

import redopt
from redopt.bench import load, load_run, load_suite, run_suite, write_report
from redopt.bench.columns import ROW_COLUMNS, TIMING_COLUMNS
from redopt.bench.suite_file import suite_from_dict
from redopt.cli import main

ROOT = Path(__file__).resolve().parents[1]

SMOKE = ROOT / "benchmarks" / "smoke.toml"

SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")

TIMING = list(TIMING_COLUMNS)


def test_expansion_and_ids_are_stable():
    a, b = load_suite(SMOKE), load_suite(SMOKE)
    ca, cb = a.cases(), b.cases()
    assert len(ca) == 6  # pinv + gradient x 2 gains, x 2 seeds
    assert [c.case_id for c in ca] == [c.case_id for c in cb]
    assert len({c.case_id for c in ca}) == 6
    labels = sorted({c.label for c in ca})
    assert labels == ["gradient(gain=200)", "gradient(gain=50)", "pinv"]
    # the id is a hash of the configuration (tests/test_run.py pins the literal id of a fixed case)
    pinv0, pinv1 = (next(c for c in ca if c.label == "pinv" and c.seed == s) for s in (0, 1))
    assert pinv0.case_id != pinv1.case_id  # the seed is part of the identity
    assert re.fullmatch("[0-9a-f]{16}", pinv0.case_id)
    assert a.cases("smoke/pinv/*") == [c for c in ca if c.label == "pinv"]


def _suite(**over):
    base = {"name": "t", "scenarios": [SCENE], "seeds": [0], "resolvers": [{"name": "pinv"}]}
    base.update(over)
    return suite_from_dict(base, "suite.toml")


@pytest.mark.parametrize(
    "over, match",
    [
        (
            {"resolvers": [{"name": "nope"}]},
            r"resolvers\[0\].name: resolver: unknown name 'nope'; available:",
        ),
        (
            {"resolvers": [{"name": "gradient", "params": {"gain": 1.0}, "grid": {"gain": [2.0]}}]},
            r"given both in params and grid",
        ),
        ({"seeds": "three"}, r"seeds: expected a count >= 1 or a non-empty list"),
        ({"seeds": []}, r"seeds: expected a count"),
        ({"scenarios": []}, r"scenarios: expected at least one scenario"),
        ({"time_limit": -1}, r"time_limit: expected a number > 0"),
        ({"time_limit": "long"}, r"time_limit: expected a number"),
        ({"all_resolvers": "yes"}, r"all_resolvers: expected true or false"),
        ({"seeds": {"moon": 3}}, r"seeds: unknown scenario\(s\) \['moon'\]; the suite's scenarios: smoke"),
        ({"seeds": {"smoke": 0}}, r"seeds.smoke: expected a count from 1 to"),
    ],
)
def test_malformed_suites_are_rejected_before_running(over, match):
    with pytest.raises(redopt.ConfigError, match=match):
        _suite(**over)


def test_seeds_per_scenario():
    suite = _suite(scenarios=[SCENE, "straight"], seeds={"smoke": 2, "straight": [5]}, perturb={"q0_deg": 1.0})
    assert suite.seeds == {"smoke": (0, 1), "straight": (5,)}
    assert [(c.scenario, c.seed) for c in suite.cases()] == [("smoke", 0), ("smoke", 1), ("straight", 5)]
    # unperturbed, the deterministic pinv runs once per scene, standing for its seeds
    plain = _suite(scenarios=[SCENE, "straight"], seeds={"smoke": 2, "straight": [5]})
    assert [(c.scenario, c.seed, c.seeds_represented) for c in plain.cases()] == [("smoke", 0, 2), ("straight", 5, 1)]
    with pytest.raises(redopt.ConfigError, match=r"no seeds for scenario\(s\) \['straight'\]"):
        _suite(scenarios=[SCENE, "straight"], seeds={"smoke": 2})


def test_malformed_toml_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("name = [\n")
    with pytest.raises(redopt.ConfigError, match=r"s.toml: malformed TOML"):
        load_suite(f)


# the tests of serial_results run on one pytest-xdist worker, in this order: the suite runs once
SERIAL_RESULTS = pytest.mark.xdist_group("test_bench-serial_results")


@pytest.fixture(scope="module")
def serial_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    df = run_suite(SMOKE, out, executor="serial", progress=False)
    return out, df


@SERIAL_RESULTS
def test_results_table_and_logs(serial_results):
    out, df = serial_results
    assert list(df.columns) == list(ROW_COLUMNS)
    assert len(df) == 6 and (df["status"] == "ok").all()
    assert (df["tracking_rms_m"] < 1e-4).all()
    back = load(out)
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    csv = pd.read_csv(out / "results.csv")
    assert len(csv) == 6 and list(csv.columns) == list(ROW_COLUMNS)
    run = load_run(out, str(df["case_id"][0]))
    assert run.steps == df["steps"][0] == 50
    assert (out / "provenance.json").exists() and (out / "suite.toml").exists()


def _metric_columns(df):
    return df.drop(columns=TIMING).sort_values("case_id").reset_index(drop=True)


@SERIAL_RESULTS
def test_process_executor_gives_identical_metrics(serial_results, tmp_path):
    _, serial = serial_results
    proc = run_suite(SMOKE, tmp_path / "p", executor="process", workers=2, progress=False)
    pd.testing.assert_frame_equal(_metric_columns(proc), _metric_columns(serial), check_exact=True)


@SERIAL_RESULTS
def test_dask_executor_gives_identical_metrics(serial_results, tmp_path):
    pytest.importorskip("dask.distributed", reason="needs the 'distributed' extra")
    _, serial = serial_results
    dsk = run_suite(SMOKE, tmp_path / "d", executor="dask", workers=2, progress=False)
    pd.testing.assert_frame_equal(_metric_columns(dsk), _metric_columns(serial), check_exact=True)


@SERIAL_RESULTS
def test_the_same_suite_twice_gives_identical_metrics(serial_results, tmp_path):
    _, first = serial_results
    again = run_suite(SMOKE, tmp_path / "again", executor="serial", progress=False)
    pd.testing.assert_frame_equal(_metric_columns(again), _metric_columns(first), check_exact=True)


@SERIAL_RESULTS
def test_existing_results_need_resume(serial_results):
    out, _ = serial_results
    with pytest.raises(redopt.ConfigError, match="already holds results; pass --resume"):
        run_suite(SMOKE, out, executor="serial", progress=False)
    again = run_suite(SMOKE, out, executor="serial", resume=True, progress=False)
    assert len(again) == 6  # nothing re-run, nothing duplicated


def _fault_suite(tmp_path, modes, time_limit=20.0):
    text = "\n".join(
        [f'name = "faults"\nscenarios = ["{SCENE}"]\nseeds = [0]\ntime_limit = {time_limit}\n']
        + [f'[[resolvers]]\nname = "faulty"\n[resolvers.params]\nmode = "{m}"\n' for m in modes]
    )
    f = tmp_path / "faults.toml"
    f.write_text(text)
    return f


@WATCHDOG
@pytest.mark.parametrize("executor", ["process", "serial", "inline"])
def test_faults_become_failed_rows(faulty_plugin, tmp_path, executor):
    modes = ["ok", "raise", "nan", "shape", "hang"] + (["die"] if executor != "inline" else [])
    suite = _fault_suite(tmp_path, modes, time_limit=2.0)
    workers = 2 if executor == "process" else None
    df = run_suite(suite, tmp_path / "out", executor=executor, workers=workers, progress=False)
    by_mode = {m: df[df["label"] == f"faulty(mode={m})"].iloc[0] for m in modes}
    assert by_mode["ok"]["status"] == "ok" and by_mode["ok"]["steps"] == 50
    assert "RuntimeError: injected failure" in by_mode["raise"]["reason"]
    assert "not finite" in by_mode["nan"]["reason"]
    assert "shape (7,), got shape (2,)" in by_mode["shape"]["reason"]
    assert "time limit" in by_mode["hang"]["reason"]  # the hang is an hour: the watchdog ended it
    for m in ("raise", "nan", "shape"):
        assert by_mode[m]["status"] == "failed" and by_mode[m]["steps"] == 3  # the log up to the failure
    if executor != "inline":
        assert "worker process died (exit code 3)" in by_mode["die"]["reason"]
    assert len(df) == len(modes)


@WATCHDOG
def test_slow_resolver_hits_cooperative_limit(faulty_plugin, tmp_path):
    text = (
        f'scenarios = ["{SCENE}"]\nseeds = [0]\ntime_limit = 0.2\n'
        '[[resolvers]]\nname = "faulty"\n[resolvers.params]\nmode = "slow"\nsleep = 0.02\n'
    )
    (tmp_path / "slow.toml").write_text(text)
    df = run_suite(tmp_path / "slow.toml", tmp_path / "out", executor="serial", progress=False)
    row = df.iloc[0]
    assert row["status"] == "failed" and "time limit of 0.2 s exceeded" in row["reason"] and 0 < row["steps"] < 50


def test_killed_run_resumes_every_case_exactly_once(faulty_plugin, tmp_path):
    suite = tmp_path / "many.toml"
    suite.write_text(
        f'name = "many"\nscenarios = ["{SCENE}"]\nseeds = 8\n[perturb]\nq0_deg = 1.0\n[[resolvers]]\n'
        'name = "faulty"\n[resolvers.params]\nmode = "slow"\nsleep = 0.01\n'
    )
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "redopt.cli",
        "bench",
        str(suite),
        "--out",
        str(out),
        "--executor",
        "process",
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env=os.environ.copy(),
    )
    deadline = time.monotonic() + 120
    seen = 0
    while time.monotonic() < deadline and seen < 2:
        time.sleep(0.2)
        if (out / "results.jsonl").exists() or (out / "results.parquet").exists():
            seen = len(load(out))  # readable at every moment
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 2 <= seen < 8
    partial = load(out)
    assert 2 <= len(partial) < 8
    df = run_suite(suite, out, executor="serial", resume=True, progress=False)
    assert len(df) == 8 and df["case_id"].is_unique and (df["status"] == "ok").all()
    assert set(df["seed"]) == set(range(8))


def test_seeded_resolver_is_reproducible_and_seed_dependent(faulty_plugin, tmp_path):
    (tmp_path / "n.toml").write_text(f'scenarios = ["{SCENE}"]\nseeds = [0, 1]\n[[resolvers]]\nname = "noisy"\n')
    a = run_suite(tmp_path / "n.toml", tmp_path / "a", executor="serial", progress=False)
    b = run_suite(tmp_path / "n.toml", tmp_path / "b", executor="process", workers=2, progress=False)
    c = run_suite(tmp_path / "n.toml", tmp_path / "c", executor="inline", progress=False)
    pd.testing.assert_frame_equal(_metric_columns(a), _metric_columns(b), check_exact=True)
    pd.testing.assert_frame_equal(_metric_columns(a), _metric_columns(c), check_exact=True)
    assert a["tracking_rms_m"].nunique() == 2


@SERIAL_RESULTS
def test_report(serial_results):
    out, _ = serial_results
    path = write_report(out)
    text = path.read_text()
    assert "## smoke" in text and "| pinv | ideal | 2/2 |" in text and "x fastest" in text
    assert "Paired by seed" in text and "## Columns" in text
    for fig in ("timeseries_smoke.png", "compute_time.png", "quality_cost.png"):
        assert (out / "figures" / fig).stat().st_size > 1000
    assert write_report(out).read_text() == text  # same results, same report


def test_cli_bench_and_report(tmp_path, capsys):
    from redopt.cli import main

    assert (
        main(
            [
                "bench",
                str(SMOKE),
                "--out",
                str(tmp_path / "c"),
                "--executor",
                "serial",
                "--only",
                "smoke/pinv/*",
            ]
        )
        == 0
    )
    assert "2 cases (0 failed); report:" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "c")]) == 0
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no results.parquet here" in capsys.readouterr().err
    assert np.isfinite(load(tmp_path / "c")["amsip_mean"]).all()


# -- resolver classes given to a suite (suite_from_dict / load_suite resolvers=[...]) ------------
class _Slow(redopt.Resolver):
    """pinv with a hand gain of its own: a resolver class that nothing registers."""

    name = "local_slow"
    stochastic = False

    kp: float = redopt.setting("Hand gain", default=2.0, unit="1/s", low=0.0, high=100.0)

    def step(self, obs):
        from redopt.resolved_rate import ResolvedRateLaw

        return redopt.Command(law=ResolvedRateLaw(obs, self.hand_gain))


def _local(**over):
    data = {"name": "local", "scenarios": [SCENE], "resolvers": [{"name": "local_slow", "grid": {"kp": [1.0, 4.0]}}]}
    data.update(over)
    return data


def test_a_suite_names_a_class_it_was_given_and_registers_nothing(tmp_path):
    suite = suite_from_dict(_local(), "local.toml", resolvers=[_Slow])
    assert suite.classes == (_Slow,)
    assert [c.label for c in suite.cases()] == ["local_slow(kp=1)", "local_slow(kp=4)"]
    assert "local_slow" not in redopt.registry.available()
    table = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    assert list(table["status"]) == ["ok", "ok"]
    assert table["tracking_rms_m"].iloc[0] != table["tracking_rms_m"].iloc[1]  # its setting took effect
    assert "local_slow" not in redopt.registry.available()
    # the same suite from a file
    path = tmp_path / "local.toml"
    path.write_text(f'name = "local"\nscenarios = ["{SCENE}"]\n[[resolvers]]\nname = "local_slow"\n')
    assert [c.label for c in load_suite(path, resolvers=[_Slow]).cases()] == ["local_slow"]


def test_a_suite_checks_a_given_class_as_it_checks_a_registered_one():
    with pytest.raises(redopt.errors.ConfigRangeError, match=r"local.toml: resolvers\[0\].grid.kp: .*got -1"):
        suite_from_dict(
            _local(resolvers=[{"name": "local_slow", "grid": {"kp": [-1.0]}}]), "local.toml", resolvers=[_Slow]
        )
    with pytest.raises(redopt.UnknownNameError, match=r"resolver: unknown name 'local_slow'; available:"):
        suite_from_dict(_local(), "local.toml")  # not given: unknown, as before


@pytest.mark.parametrize(
    "given, match",
    [
        ([_Slow()], r"resolvers\[0\]: got an instance of _Slow; give the class \(_Slow\)"),
        ([dict], r"resolvers\[0\]: expected a Resolver subclass, got <class 'dict'>"),
        ({"local_slow": _Slow}, r"resolvers: expected a list of Resolver classes"),
    ],
)
def test_a_suite_refuses_what_is_not_a_resolver_class(given, match):
    with pytest.raises(redopt.ConfigError, match=match):
        suite_from_dict(_local(), "local.toml", resolvers=given)


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_a_given_class_needs_the_inline_executor(tmp_path, executor):
    suite = suite_from_dict(_local(), "local.toml", resolvers=[_Slow])
    with pytest.raises(redopt.ConfigError, match=rf"local_slow: known to this process only .* the {executor} executor"):
        run_suite(suite, tmp_path / "out", executor=executor, progress=False)
    assert not (tmp_path / "out").exists()  # refused before anything was written


def _faulty_suite_file(
    tmp_path: Path, modes: list[str], name: str = "hostile", time_limit: float = 20.0, extra: str = ""
) -> Path:
    text = f'name = "{name}"\nscenarios = ["{SCENE}"]\nseeds = [0]\ntime_limit = {time_limit}\n{extra}\n' + "".join(
        f'[[resolvers]]\nname = "faulty"\n[resolvers.params]\nmode = "{m}"\n' for m in modes
    )
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return f


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("executor", ["serial", "inline"])
def test_exit_and_fake_interrupts_from_a_plugin_are_failed_rows(faulty_plugin, tmp_path, executor):
    from redopt import interrupt

    suite = _faulty_suite_file(tmp_path, ["exit", "interrupt", "ok"])
    with interrupt.installed():  # as under the CLI: no Ctrl-C arrived
        df = run_suite(suite, tmp_path / "out", executor=executor, progress=False)
    by = {label: row for label, row in zip(df["label"], df.to_dict("records"), strict=True)}
    assert "SystemExit" in by["faulty(mode=exit)"]["reason"] and by["faulty(mode=exit)"]["steps"] == 3
    assert "KeyboardInterrupt" in by["faulty(mode=interrupt)"]["reason"]
    assert by["faulty(mode=ok)"]["status"] == "ok"  # the cases after them ran


@WATCHDOG
def test_native_hang_is_killed_by_the_serial_watchdog(faulty_plugin, tmp_path):
    # 3 s: room for the healthy case beside another test process on a 2-core machine
    suite = _faulty_suite_file(tmp_path, ["native", "ok"], time_limit=3.0)
    df = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    row = df[df["label"] == "faulty(mode=native)"].iloc[0]
    assert row["status"] == "failed" and "time limit of 3 s; its worker was killed" in row["reason"]
    assert (df[df["label"] == "faulty(mode=ok)"]["status"] == "ok").all()


@WATCHDOG
def test_what_a_plugin_forked_dies_with_its_killed_worker(faulty_plugin, tmp_path, monkeypatch):
    pidfile = tmp_path / "child.pid"
    monkeypatch.setenv("REDOPT_FORK_PIDFILE", str(pidfile))
    # the fork comes after 3 pinv steps (milliseconds); 5 s leaves a busy machine far more than that
    df = run_suite(
        _faulty_suite_file(tmp_path, ["fork"], time_limit=5.0), tmp_path / "out", executor="serial", progress=False
    )
    assert "its worker was killed" in df["reason"].iloc[0]
    child = int(pidfile.read_text())
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and Path(f"/proc/{child}").exists() and "Z" not in _state(child):
        time.sleep(0.2)
    assert not Path(f"/proc/{child}").exists() or "Z" in _state(child), "the forked child outlived its worker"


def test_redopt_run_time_limit_holds_in_native_code(faulty_plugin, tmp_path, capsys):
    code, _, err = _cli(
        [
            "run",
            SCENE,
            "--resolver",
            "faulty",
            "--param",
            "mode=native",
            "--time-limit",
            "1",
            "--out",
            str(tmp_path / "r"),
        ],
        capsys,
    )
    assert code == 1 and "time limit" in err and "its worker was killed" in err  # the C sleep is an hour long


def test_a_mutating_plugin_cannot_contaminate_the_next_case(faulty_plugin, tmp_path):
    suite = _faulty_suite_file(tmp_path, ["mutate", "ok"])
    df = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    alone = run_suite(
        _faulty_suite_file(tmp_path, ["ok"], name="alone"), tmp_path / "alone", executor="inline", progress=False
    )
    mutate = df[df["label"] == "faulty(mode=mutate)"].iloc[0]
    assert mutate["status"] == "failed" and "read-only" in mutate["reason"]
    ok = df[df["label"] == "faulty(mode=ok)"].iloc[0]
    assert ok["tracking_rms_m"] == alone["tracking_rms_m"].iloc[0]
    assert ok["amsip_mean"] == alone["amsip_mean"].iloc[0]


def test_ragged_info_is_a_failed_row_and_the_log_stays_readable(faulty_plugin, tmp_path):
    df = run_suite(_faulty_suite_file(tmp_path, ["ragged"]), tmp_path / "out", executor="inline", progress=False)
    row = df.iloc[0]
    assert row["status"] == "failed" and "info 'x': shape (2,)" in row["reason"] and row["steps"] == 3
    run = redopt.bench.load_run(tmp_path / "out", row["case_id"])
    assert run.steps == 3 and run.arrays["info/x"].shape == (3, 1)  # the good steps, as logged


def _wait_for(path: Path, proc: subprocess.Popen, what: str, deadline_s: float = 120.0) -> None:
    """Poll until ``path`` exists (the plug-in writes it when its fault begins), ``proc`` ended
    or the deadline passed; fail in the last two cases."""
    deadline = time.monotonic() + deadline_s
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"{what}: the run ended (exit {proc.returncode}) before the plug-in started")
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: the plug-in did not start within {deadline_s:g} s")
        time.sleep(0.05)


def test_two_runs_on_one_out_the_second_is_refused(faulty_plugin, tmp_path, capsys, monkeypatch):
    suite = (
        _faulty_suite_file(tmp_path, ["slow"], extra="[perturb]\nq0_deg = 1.0\n")
        .read_text()
        .replace("seeds = [0]", "seeds = 4")
    )
    (tmp_path / "slow.toml").write_text(suite)
    out = tmp_path / "out"
    started = tmp_path / "started.pid"
    monkeypatch.setenv("REDOPT_FAULT_FILE", str(started))
    first = subprocess.Popen(
        [sys.executable, "-m", "redopt.cli", "bench", str(tmp_path / "slow.toml"), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_for(started, first, "the first run")  # its worker steps: the lock is held
        code, _, err = _cli(["bench", str(tmp_path / "slow.toml"), "--out", str(out), "--resume"], capsys)
        assert code == 2 and f"in use by another redopt run (PID {first.pid})" in err
    finally:
        assert first.wait(timeout=120) == 0
    assert len(load(out)) == 4 and load(out)["case_id"].is_unique


def test_workers_die_with_a_killed_parent(faulty_plugin, tmp_path, monkeypatch):
    suite = _faulty_suite_file(tmp_path, ["hang"], time_limit=600)
    hanging = tmp_path / "hanging.pid"
    monkeypatch.setenv("REDOPT_FAULT_FILE", str(hanging))
    proc = subprocess.Popen(
        [sys.executable, "-m", "redopt.cli", "bench", str(suite), "--out", str(tmp_path / "out")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _wait_for(hanging, proc, "the bench")  # a worker is inside the hanging step
    text = subprocess.run(["ps", "-o", "pid=", "--ppid", str(proc.pid)], capture_output=True, text=True).stdout
    children = [int(p) for p in text.split()]
    assert int(hanging.read_text()) in children, "the hanging worker is not a child of the bench"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    alive = children
    while time.monotonic() < deadline and alive:
        time.sleep(0.2)
        alive = [p for p in children if Path(f"/proc/{p}").exists() and "Z" not in _state(p)]
    assert not alive, f"workers {alive} outlived their parent"


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return "Z"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "0"], "--workers: expected a whole number >= 1"),
        (["--workers", "1000"], "--workers: at most"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler: only with --executor dask"),
        (["--executor", "dask", "--scheduler", "nonsense"], "--scheduler: expected an address like tcp://HOST:PORT"),
        (["--only", "nothing/*"], "--only 'nothing/*': matched 0 of 6 cases"),
        (["--retry-failed"], "--retry-failed: only with --resume"),
        (["--max-cases", "3"], "expands to 6 cases, more than the limit of 3"),
    ],
)
def test_bad_bench_command_lines_write_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    code, _, err = _cli(["bench", str(SMOKE), "--out", str(out), *argv], capsys)
    assert code == 2 and message in err and err.count("\n") == 1
    assert not out.exists()


def test_unreachable_scheduler_is_one_line(tmp_path, capsys):
    pytest.importorskip("dask.distributed", reason="needs the 'distributed' extra")
    code, _, err = _cli(
        ["bench", str(SMOKE), "--out", str(tmp_path / "o"), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"],
        capsys,
    )
    assert code == 2 and "cannot connect" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before anything was written


@pytest.mark.parametrize("where", ["file", "proc"])
def test_out_that_cannot_be_a_directory(tmp_path, capsys, where):
    out = tmp_path / "f" if where == "file" else Path("/proc/redopt-test/out")
    if where == "file":
        out.write_text("x")
    code, _, err = _cli(["bench", str(SMOKE), "--out", str(out), "--only", "smoke/pinv/0"], capsys)
    assert code == 2 and f"--out {out}" in err and err.count("\n") == 1


def test_seed_range_and_huge_grids_are_load_errors(tmp_path):
    from redopt.bench.suite_file import suite_from_dict

    base = {"name": "t", "scenarios": [SCENE], "resolvers": [{"name": "pinv"}]}
    with pytest.raises(redopt.ConfigError, match=r"seeds must be whole numbers from 0 to 2\^63 - 1"):
        suite_from_dict({**base, "seeds": [2**64]}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"expected a count from 1 to 5000"):
        suite_from_dict({**base, "seeds": 10**10}, "s.toml")
    grid = {
        "name": "gradient",
        "grid": {"gain": [float(i + 1) for i in range(100)], "fd_step": [1e-3 * (i + 1) for i in range(100)]},
    }
    with pytest.raises(redopt.ConfigError, match=r"more than 5000 combinations"):
        suite_from_dict({**base, "seeds": [0], "resolvers": [grid]}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"the value 1.0 appears twice"):
        suite_from_dict({**base, "resolvers": [{"name": "gradient", "grid": {"gain": [1.0, 1.0]}}]}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"resolvers\[1\]: pinv with its defaults repeats resolvers\[0\]"):
        suite_from_dict({**base, "resolvers": [{"name": "pinv"}, {"name": "pinv"}]}, "s.toml")
    for name in ("../up", "/abs", ".hidden", "a/b"):
        with pytest.raises(redopt.ConfigError, match="not a valid name"):
            suite_from_dict({**base, "name": name}, "s.toml")


def test_constructor_refusals_are_load_errors(faulty_plugin):
    from redopt.bench.suite_file import suite_from_dict

    base = {"name": "t", "scenarios": [SCENE]}
    with pytest.raises(redopt.ConfigError, match=r"resolvers\[0\]: faulty with \{'mode': 'init'\}: injected failure"):
        suite_from_dict({**base, "resolvers": [{"name": "faulty", "params": {"mode": "init"}}]}, "s.toml")


def test_plugin_raising_in_init_under_run_is_one_line(faulty_plugin, tmp_path, capsys):
    code, out, err = _cli(
        ["run", SCENE, "--resolver", "faulty", "--param", "mode=init", "--out", str(tmp_path / "r")], capsys
    )
    assert code == 2 and "injected failure in __init__" in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_json_stdout_is_one_object_despite_plugin_prints(faulty_plugin, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "redopt.cli",
            "run",
            SCENE,
            "--resolver",
            "faulty",
            "--param",
            "mode=print",
            "--json",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    scores = json.loads(proc.stdout)  # the whole of stdout is one JSON object
    assert scores["status"] == "ok" and "noise from a plug-in" in proc.stderr and "noise from C" in proc.stderr


@pytest.mark.parametrize("damage", ["truncated", "foreign", "text"])
def test_damaged_results_table_is_one_line(tmp_path, capsys, damage):
    out = tmp_path / "out"
    out.mkdir()
    if damage == "truncated":
        run_suite(SMOKE, tmp_path / "good", executor="inline", only="smoke/pinv/0", progress=False)
        data = (tmp_path / "good" / "results.parquet").read_bytes()
        (out / "results.parquet").write_bytes(data[: len(data) // 2])
    elif damage == "foreign":
        pd.DataFrame({"a": [1, 2]}).to_parquet(out / "results.parquet")
    else:
        (out / "results.parquet").write_text("not parquet at all")
    for argv in (["report", str(out)], ["bench", str(SMOKE), "--out", str(out), "--resume"]):
        code, _, err = _cli(argv, capsys)
        assert code == 2 and "results.parquet" in err and err.count("\n") == 1 and "Traceback" not in err


def test_resume_into_another_suites_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    run_suite(SMOKE, out, executor="inline", only="smoke/pinv/0", progress=False)
    other = tmp_path / "other.toml"
    other.write_text(SMOKE.read_text().replace('name = "smoke"', 'name = "other"').replace("smoke_scene.toml", SCENE))
    code, _, err = _cli(["bench", str(other), "--out", str(out), "--resume"], capsys)
    assert code == 2 and "holds results of suite 'smoke', not of 'other'" in err


def test_a_full_file_system_is_one_line_and_keeps_what_was_written(tmp_path, capsys):
    mnt = tmp_path / "full"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("needs permission to mount a small tmpfs (root)")
    try:
        code, _, err = _cli(["bench", str(SMOKE), "--out", str(mnt / "out"), "--executor", "inline"], capsys)
        last = err.strip().splitlines()[-1]  # after the progress bars
        assert code == 2 and last.startswith("redopt: error:") and "No space left on device" in last
        assert err.count("redopt: error") == 1 and "Traceback" not in err
        kept = load(mnt / "out")  # the cases journalled before the disk filled are readable
        assert 1 <= len(kept) < 6 and (kept["status"] == "ok").all()
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_journal_with_garbage_lines_is_still_read(tmp_path, capsys):
    out = tmp_path / "out"
    run_suite(SMOKE, out, executor="inline", only="smoke/pinv/*", progress=False)
    good = load(out)
    rows = good.to_dict("records")
    (out / "results.parquet").unlink()
    (out / "results.csv").unlink()
    with open(out / "results.jsonl", "wb") as f:  # one row, then what a crash or a stray write leaves
        f.write(json.dumps(rows[0], default=str).encode() + b'\n\xff\xfe\n{"case_id": \n')
    assert len(load(out)) == 1
    code, _, err = _cli(["report", str(out)], capsys)
    assert code == 0, err
    code, _, err = _cli(["bench", str(SMOKE), "--out", str(out), "--resume", "--executor", "inline"], capsys)
    assert code == 0 and len(load(out)) == 6


def test_duplicates_in_disguise_and_solver_refusals_are_load_errors(tmp_path):
    from redopt.bench.suite_file import suite_from_dict

    base = {"name": "t", "scenarios": [SCENE], "seeds": [0], "resolvers": [{"name": "pinv"}]}
    with pytest.raises(redopt.ConfigError, match=r"plants\[1\]: the plant .* is already plants\[0\]"):
        suite_from_dict({**base, "plants": ["ideal", {"type": "ideal"}]}, "s.toml")
    lag = [{"type": "servo_lag", "tau": 0.05}, {"type": "servo_lag", "tau": 0.05, "order": 1}]
    with pytest.raises(redopt.ConfigError, match=r"plants\[1\]"):
        suite_from_dict({**base, "plants": lag}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"seeds: scenario 'smoke' given twice"):
        suite_from_dict({**base, "seeds": {"smoke": [0], SCENE: [1]}}, "s.toml")
    options = {"name": "mpc", "params": {"solver": "ipopt", "solver_options": {"ipopt.bound_frac": 5.0}}}  # <= 0.5
    with pytest.raises(redopt.ConfigError, match=r"ipopt refuses \['ipopt.bound_frac'\]"):
        suite_from_dict({**base, "resolvers": [options]}, "s.toml")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--param", "gain=1", "--param", "gain=2"], "--param: 'gain' given twice"),
        (
            ["--param", "solver=ipopt", "--param", 'solver_options={"ipopt.print_level": 99}', "--resolver", "mpc"],
            "ipopt refuses",
        ),
        (["--seed", "-1"], "--seed: expected a whole number from 0"),
    ],
)
def test_bad_run_command_lines_write_nothing(tmp_path, capsys, argv, message):
    resolver = [] if "--resolver" in argv else ["--resolver", "gradient"]
    code, out, err = _cli(["run", SCENE, *resolver, *argv, "--out", str(tmp_path / "r"), "--json"], capsys)
    assert code == 2 and message in err and err.count("\n") == 1 and out == ""
    assert not (tmp_path / "r").exists()


def test_empty_out_or_only_is_refused(tmp_path, capsys):
    for argv in (["--out", ""], ["--out", str(tmp_path / "o"), "--only", ""]):
        code, _, err = _cli(["bench", str(SMOKE), *argv], capsys)
        assert code == 2 and "expected a non-empty value" in err


def test_a_complex_command_is_a_failed_run():
    import numpy as np

    class Complex(redopt.Resolver):
        name = "complex-test"

        def step(self, obs):
            return redopt.Command(qdot=np.full(obs.robot.dof, 1e-3 + 1e-3j))

    run = redopt.simulate(redopt.load_scenario(SCENE), Complex())
    assert run.status == "failed" and "joint velocity is complex" in run.reason and run.steps == 0


def test_what_a_case_changes_in_its_process_does_not_reach_the_next_case(faulty_plugin, tmp_path):
    """One worker runs every case (serial): a plug-in that sets an environment variable, changes
    directory and umask, or lowers a hard resource limit leaves nothing for the next case (the
    environment, directory and umask are put back; a lowered hard limit retires the worker)."""
    import resource

    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    umask = os.umask(0o022)
    os.umask(umask)
    if hard != resource.RLIM_INFINITY and hard <= 256:
        pytest.skip("the open-files limit is already at or below what the plug-in lowers it to")
    suite = _faulty_suite_file(tmp_path, ["environ", "probe", "rlimit", "probe"])
    # the two probes would be one entry twice: give the second another label
    text = suite.read_text().rsplit('mode = "probe"', 1)
    suite.write_text(text[0] + 'mode = "probe"\nafter = 4' + text[1])
    df = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    assert (df["status"] == "ok").all(), df[["label", "reason"]].to_string()
    for label in ("faulty(mode=probe)", "faulty(after=4, mode=probe)"):
        run = load_run(tmp_path / "out", df.loc[df["label"] == label, "case_id"].iloc[0])
        info = run.info
        assert not info["left"].any() and not info["cwd_changed"].any(), label
        assert (info["nofile_hard"] == hard).all() and (info["umask"] == umask).all(), label


def test_a_bench_with_stderr_on_a_full_device_runs_and_saves_every_case(tmp_path):
    """Progress bars and notes that cannot be written are lost; the run and its results are not."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    out = tmp_path / "out"
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-m", "redopt.cli", "bench", str(SMOKE), "--out", str(out), "--executor", "inline"],
            stdout=subprocess.PIPE,
            stderr=full,
            text=True,
            timeout=600,
        )
    assert proc.returncode == 0, proc.stdout
    assert len(load(out)) == 6 and "6 cases (0 failed)" in proc.stdout


def test_a_results_directory_deleted_mid_sweep_fails_loudly(tmp_path, capsys):
    """The folder removed while the suite runs: exit status 1 and a line that says the results
    are lost, not a success with no rows."""
    out = tmp_path / "out"

    class Vandal(redopt.Resolver):
        name = "vandal"

        def step(self, obs):
            if out.exists():
                shutil.rmtree(out)
            return redopt.Command(qdot=np.zeros(obs.robot.dof))

    from redopt.bench import suite_from_dict
    from redopt.errors import ResultsLostError

    suite = suite_from_dict(
        {"name": "v", "scenarios": [SCENE], "seeds": [0], "resolvers": [{"name": "vandal"}]}, resolvers=[Vandal]
    )
    with pytest.raises(ResultsLostError, match=r"out: the results directory was deleted or replaced"):
        run_suite(suite, out, executor="inline", progress=False)


@pytest.mark.parametrize("executor", ["serial", "inline"])
def test_a_case_that_hangs_in_its_warm_up_is_not_run_again(faulty_plugin, tmp_path, executor):
    """A first step that hangs ends the untimed warm-up at the time limit; the timed run is then
    the case's failed row at once, not a second wait of the same length."""
    suite = _faulty_suite_file(tmp_path, ["hang"], time_limit=1.0)
    suite.write_text(suite.read_text().replace('mode = "hang"', 'mode = "hang"\nafter = 0'))
    df = run_suite(suite, tmp_path / "out", executor=executor, progress=False)
    (reason,) = df["reason"]
    assert df["status"].iloc[0] == "failed" and "time limit of 1 s" in reason and "warm-up (not run again)" in reason


def test_a_plugin_check_scenario_that_crashes_refuses_the_suite_in_one_line():
    class Brittle(redopt.Resolver):
        name = "brittle"

        def check_scenario(self, scenario):
            raise TypeError("boom in check_scenario")

        def step(self, obs):
            return redopt.Command(qdot=np.zeros(obs.robot.dof))

    from redopt.bench import suite_from_dict

    data = {"name": "b", "scenarios": [SCENE], "seeds": [0], "resolvers": [{"name": "brittle"}]}
    with pytest.raises(redopt.ConfigError, match=r"brittle on scenario .*check_scenario raised TypeError: boom"):
        suite_from_dict(data, "b.toml", resolvers=[Brittle])
