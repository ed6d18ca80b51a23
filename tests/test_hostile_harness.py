"""Hostile runs of the harness: faults of plug-ins, concurrency, killed parents, bad command lines
(one line, exit status 2, nothing written), cross-case contamination."""

from __future__ import annotations

import json
import os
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
from redopt.bench import load, load_run, run_suite
from redopt.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")
SMOKE = ROOT / "benchmarks" / "smoke.toml"


def _suite(tmp_path: Path, modes: list[str], name: str = "hostile", time_limit: float = 20.0, extra: str = "") -> Path:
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

    suite = _suite(tmp_path, ["exit", "interrupt", "ok"])
    with interrupt.installed():  # as under the CLI: no Ctrl-C arrived
        df = run_suite(suite, tmp_path / "out", executor=executor, progress=False)
    by = {label: row for label, row in zip(df["label"], df.to_dict("records"), strict=True)}
    assert "SystemExit" in by["faulty(mode=exit)"]["reason"] and by["faulty(mode=exit)"]["steps"] == 3
    assert "KeyboardInterrupt" in by["faulty(mode=interrupt)"]["reason"]
    assert by["faulty(mode=ok)"]["status"] == "ok"  # the cases after them ran


@WATCHDOG
def test_native_hang_is_killed_by_the_serial_watchdog(faulty_plugin, tmp_path):
    # 3 s: room for the healthy case beside another test process on a 2-core machine
    suite = _suite(tmp_path, ["native", "ok"], time_limit=3.0)
    df = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    row = df[df["label"] == "faulty(mode=native)"].iloc[0]
    assert row["status"] == "failed" and "time limit of 3 s; its worker was killed" in row["reason"]
    assert (df[df["label"] == "faulty(mode=ok)"]["status"] == "ok").all()


@WATCHDOG
def test_what_a_plugin_forked_dies_with_its_killed_worker(faulty_plugin, tmp_path, monkeypatch):
    pidfile = tmp_path / "child.pid"
    monkeypatch.setenv("REDOPT_FORK_PIDFILE", str(pidfile))
    # the fork comes after 3 pinv steps (milliseconds); 5 s leaves a busy machine far more than that
    df = run_suite(_suite(tmp_path, ["fork"], time_limit=5.0), tmp_path / "out", executor="serial", progress=False)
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
    suite = _suite(tmp_path, ["mutate", "ok"])
    df = run_suite(suite, tmp_path / "out", executor="inline", progress=False)
    alone = run_suite(_suite(tmp_path, ["ok"], name="alone"), tmp_path / "alone", executor="inline", progress=False)
    mutate = df[df["label"] == "faulty(mode=mutate)"].iloc[0]
    assert mutate["status"] == "failed" and "read-only" in mutate["reason"]
    ok = df[df["label"] == "faulty(mode=ok)"].iloc[0]
    assert ok["tracking_rms_m"] == alone["tracking_rms_m"].iloc[0]
    assert ok["amsip_mean"] == alone["amsip_mean"].iloc[0]


def test_ragged_info_is_a_failed_row_and_the_log_stays_readable(faulty_plugin, tmp_path):
    df = run_suite(_suite(tmp_path, ["ragged"]), tmp_path / "out", executor="inline", progress=False)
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
        _suite(tmp_path, ["slow"], extra="[perturb]\nq0_deg = 1.0\n").read_text().replace("seeds = [0]", "seeds = 4")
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
    suite = _suite(tmp_path, ["hang"], time_limit=600)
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
    suite = _suite(tmp_path, ["environ", "probe", "rlimit", "probe"])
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
    suite = _suite(tmp_path, ["hang"], time_limit=1.0)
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
