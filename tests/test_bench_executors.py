"""A Dask cluster as a user's is: a scheduler and workers started as separate processes, in another
working directory, with their own compile cache. The suite's cases must carry everything the
workers need (no paths of the client's file system), and give the serial executor's metrics.

How compute time is taken: a warm-up compiles everything before the first timed case, no two
timed cases share a core, and every row says how its time was measured."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import ClassVar, NamedTuple

import pandas as pd
import pytest

from redopt import compiled
from redopt.bench import compare, run_suite, write_report
from redopt.bench.case import Job
from redopt.bench.columns import TIMING_COLUMNS
from redopt.bench.executors import EXECUTORS, Executor, check_executor, default_workers, usable_cores
from redopt.bench.worker import run_case
from redopt.errors import ValueRangeError

ROOT = Path(__file__).resolve().parents[1]

SMOKE = ROOT / "benchmarks" / "smoke.toml"

TIMING = list(TIMING_COLUMNS)

pytest.importorskip("dask.distributed", reason="needs the 'distributed' extra")

# one pytest-xdist worker runs this module: its tests share one cluster
pytestmark = pytest.mark.xdist_group("test_bench_executors")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask() -> list[str]:
    exe = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    return [exe] if exe else [sys.executable, "-m", "distributed.cli.dask_scheduler"]


class Cluster(NamedTuple):
    address: str  # tcp://127.0.0.1:PORT of the scheduler
    where: Path  # the working directory of the scheduler and the workers


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two one-thread workers, each its own process, started in a directory of
    their own (not the client's) with their own REDOPT_CACHE; started once for this module's
    tests, which only submit suites to it."""
    root = tmp_path_factory.mktemp("cluster")
    where = root / "elsewhere"
    where.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["REDOPT_CACHE"] = str(root / "worker-cache")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(root / "cluster.log", "w")  # noqa: SIM115 - closed below
    procs = [
        subprocess.Popen(
            [*_dask(), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            cwd=where,
            env=env,
            stdout=log,
            stderr=log,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        else:
            pytest.fail("the Dask scheduler did not start: " + (root / "cluster.log").read_text()[-2000:])
        procs.append(
            subprocess.Popen(
                [*_dask(), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                cwd=where,
                env=env,
                stdout=log,
                stderr=log,
            )
        )
        from dask.distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield Cluster(address, where)
    finally:
        # the workers first, while their scheduler still answers (they close in a moment then,
        # rather than retrying a scheduler that is gone), then the scheduler
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_smoke_suite_on_a_separately_started_cluster(cluster, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the client is somewhere else again
    serial = run_suite(SMOKE, tmp_path / "serial", executor="serial", progress=False)
    remote = run_suite(SMOKE, tmp_path / "remote", executor="dask", scheduler=cluster.address, progress=False)
    assert (remote["status"] == "ok").all(), remote["reason"].tolist()
    assert set(remote["timing"]) == {"dask"} and (remote["workers"] == 2).all()

    def metrics(df: pd.DataFrame) -> pd.DataFrame:
        return df.drop(columns=TIMING).sort_values("case_id").reset_index(drop=True)

    pd.testing.assert_frame_equal(metrics(remote), metrics(serial), check_exact=True)
    assert not list(cluster.where.glob("*.toml"))  # the workers were given text, not files


def test_a_worker_without_the_plugin_gives_a_failed_row_that_says_so(cluster, tmp_path, faulty_plugin):
    suite = tmp_path / "f.toml"
    suite.write_text(
        f'name = "f"\nscenarios = ["{ROOT / "benchmarks" / "smoke_scene.toml"}"]\nseeds = [0]\n'
        '[[resolvers]]\nname = "faulty"\n[[resolvers]]\nname = "pinv"\n'
    )
    df = run_suite(suite, tmp_path / "out", executor="dask", scheduler=cluster.address, progress=False)
    by = dict(zip(df["label"], df.to_dict("records"), strict=True))
    assert by["pinv"]["status"] == "ok"
    assert by["faulty"]["status"] == "failed" and "cannot load resolver 'faulty'" in by["faulty"]["reason"]


SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")

PLANAR = """name = "planar"
robot = { preset = "planar", n = 3, lengths = [0.5, 0.4, 0.3] }
q0_deg = [20, 40, 30]
h = 0.03

[path]
type = "segment"
start = [0.55, 0.6, 0.0]
end = [0.45, 0.6, 0.0]
duration = 1.5

[[bodies]]
name = "ball"
shape = "sphere"
radius = 0.05
position = [0.1, 0.7, 0.0]
"""

"""The smoke scene's harness load (50 periods, an obstacle that the perturbation moves) on a planar
arm, whose kernels compile in a second or two (the PA10's in tens of seconds on a cold cache)."""


@pytest.fixture
def cold_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("REDOPT_CACHE", str(cache))  # inherited by the spawned workers
    monkeypatch.delenv("REDOPT_COMPILE", raising=False)
    return cache


def test_no_timed_case_overlaps_a_compile_or_another_case_on_its_core(cold_cache, tmp_path):
    if compiled.compiler() is None:
        pytest.skip("needs a C compiler (the compiled kernels), and REDOPT_COMPILE not 0")
    (tmp_path / "planar.toml").write_text(PLANAR)
    suite = tmp_path / "t.toml"
    suite.write_text(
        'name = "t"\nscenarios = ["planar.toml"]\nseeds = 2\n[perturb]\nbodies_m = 0.01\n'
        '[[resolvers]]\nname = "qp"\n[[resolvers]]\nname = "pinv"\n'
    )
    df = run_suite(suite, tmp_path / "out", progress=False)
    assert (df["status"] == "ok").all(), df["reason"].tolist()
    assert len(df) == 4  # two perturbed instances (different worlds: two kernels) x two resolvers
    libraries = list(cold_cache.rglob("*.so"))
    assert len(libraries) >= 2, "the warm-up compiled nothing"
    # every compile finished before the first timed step, and none happened inside a timed case
    assert max(p.stat().st_mtime for p in libraries) < df["started_at"].min()
    assert (df["compile_s"] == 0).all()
    # timed cases: never two at once on one core, and never more at once than the workers
    n = default_workers()
    assert (df["workers"] == n).all() and set(df["timing"]) == {"isolated"}
    spans = sorted(zip(df["started_at"], df["ended_at"], df["core"], strict=True))
    for i, (_, a1, core_a) in enumerate(spans):
        overlapping = [(b0, b1, c) for b0, b1, c in spans[i + 1 :] if b0 < a1]
        assert len(overlapping) < n
        assert all(c != core_a for _, _, c in overlapping)
    assert set(df["core"]) <= set(usable_cores())
    assert (df["cpu_count"] == os.cpu_count()).all()
    assert df["load_start"].notna().all() and df["cpu_share"].between(0, 2).all()


def test_rows_and_provenance_record_how_time_was_taken(tmp_path):
    import json

    suite = tmp_path / "s.toml"
    suite.write_text(f'name = "s"\nscenarios = ["{SCENE}"]\nseeds = [0]\n[[resolvers]]\nname = "pinv"\n')
    df = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    row = df.iloc[0]
    assert row["timing"] == "isolated" and row["workers"] == 1 and row["core"] in usable_cores()
    run_suite(suite, tmp_path / "out", executor="inline", progress=False, resume=True)
    segments = json.loads((tmp_path / "out" / "provenance.json").read_text())
    assert [s["executor"] for s in segments] == ["serial", "inline"]  # appended, not overwritten
    for s in segments:
        assert {"timing", "workers", "cpu_count", "load_start", "load_end", "git_commit", "date"} <= set(s)


# -- a new executor: one class and one entry of EXECUTORS -----------------------------------------
class _Backwards(Executor):
    """An executor written here: the cases in this process, the last one first."""

    name = "backwards"
    timings: ClassVar[dict[str, str]] = {"backwards": "in the calling process, the last case first"}
    one_at_a_time = True
    in_process = True

    def run(self, warm, cases, on_result, on_warm):
        for c in reversed(list(cases)):
            job = Job(c, self.timing, 1)
            on_result(job, *run_case(job))


def test_a_new_executor_is_one_class_and_one_table_entry(tmp_path, monkeypatch):
    monkeypatch.setitem(EXECUTORS, "backwards", _Backwards)
    check_executor("backwards", 1, None)
    with pytest.raises(ValueRangeError, match="runs one case at a time"):
        check_executor("backwards", 2, None)
    out = tmp_path / "out"
    table = run_suite(SMOKE, out, executor="backwards", only="smoke/pinv/*", progress=False)
    assert len(table) == 2 and (table["timing"] == "backwards").all() and (table["status"] == "ok").all()
    assert list(table["seed"]) == [1, 0]  # run last first, saved as they finished
    assert json.loads((out / "provenance.json").read_text())[-1]["executor"] == "backwards"
    assert "backwards: in the calling process, the last case first" in write_report(out).read_text()
    inline = run_suite(SMOKE, tmp_path / "inline", executor="inline", only="smoke/pinv/*", progress=False)
    assert not compare(inline, table)["differs"].any()  # the same numbers as any other executor
