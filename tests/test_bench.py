"""The benchmark harness: suites, ids, executors, faults, resume, reports, bad suite files."""

from __future__ import annotations

import os
import re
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
    # the id is a hash of the configuration (tests/test_records.py pins the literal id of a fixed case)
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
