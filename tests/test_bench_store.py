"""The harness at scale: results are written append-only (a journal line per case, a Parquet part
per thousand rows), compacted into the table at the end and on resume, a batch at a time, into
exactly the table the whole-table writing gave; a run killed between parts resumes losing no
finished case; the report reads each run log once; the plan of a sweep holds a few bytes a case,
not a Case object (the suite expands lazily), and a resume decides from the stored ids, keys and
status. No timings are asserted: benchmarks/bench_harness.py measures them."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import redopt
from redopt import limits
from redopt.bench import load, load_suite, plan_suite, run_suite, suite_from_dict, write_report
from redopt.bench import results as results_module
from redopt.bench import store as store_module
from redopt.bench.case import id64
from redopt.bench.executors import inline
from redopt.bench.results import CSV_FILE, JOURNAL_FILE, PARTS_DIR, RESULTS_FILE, typed
from redopt.bench.runner import select
from redopt.bench.store import ResultsStore, plain_value
from redopt.bench.worker import failed_row
from redopt.run import Run

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "benchmarks" / "smoke.toml"
SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")


def _rows(n: int) -> list[dict]:
    """n rows with every column (failed rows of the smoke suite's first case, ids made distinct),
    with values of every kind: text, counts, floats, NaN."""
    case = load_suite(SMOKE).cases()[0]
    rows = []
    for i in range(n):
        row = failed_row(case, f"reason {i}", 0.001 * i)
        row.update(
            case_id=f"{i:016x}", seed=i, steps=i % 7, tracking_rms_m=1e-3 / (i + 1), status="ok" if i % 3 else "failed"
        )
        rows.append(row)
    return rows


def _journal_lines(d: Path) -> int:
    path = d / JOURNAL_FILE
    return len(path.read_bytes().splitlines()) if path.exists() else 0


def _parts(d: Path) -> list[str]:
    return sorted(p.name for p in (d / PARTS_DIR).glob("part-*.parquet")) if (d / PARTS_DIR).exists() else []


def test_a_finished_case_appends_its_row_and_rewrites_nothing(tmp_path):
    store = ResultsStore(tmp_path, part_rows=4)
    rows = _rows(10)
    for i, row in enumerate(rows, 1):
        store.add(row, None)
        assert not (tmp_path / RESULTS_FILE).exists()  # the table is written at the end only
        assert len(_parts(tmp_path)) == i // 4  # a part of 4 rows at every 4th row ...
        assert _journal_lines(tmp_path) == i % 4  # ... which takes the journal's rows
        assert store.pending == i % 4  # the store counts the journal's rows, holds none (a part is read from it)
        assert list(load(tmp_path)["case_id"]) == [r["case_id"] for r in rows[:i]]  # readable at every moment
    first = (tmp_path / PARTS_DIR / "part-000000.parquet").stat()
    store.add(_rows(11)[10], None)
    again = (tmp_path / PARTS_DIR / "part-000000.parquet").stat()
    assert (again.st_ino, again.st_mtime_ns) == (first.st_ino, first.st_mtime_ns)  # a part is never rewritten
    store.close()
    assert (tmp_path / RESULTS_FILE).exists() and not (tmp_path / PARTS_DIR).exists()
    assert not (tmp_path / JOURNAL_FILE).exists()
    assert len(load(tmp_path)) == 11


@pytest.mark.parametrize("batch", [None, 4])
def test_compaction_gives_the_table_the_whole_table_writing_gave(tmp_path, monkeypatch, batch):
    if batch:  # read and written a few rows at a time: batches across the table, the parts and the journal
        monkeypatch.setattr(results_module, "CHUNK", batch)
        monkeypatch.setattr(results_module, "JOURNAL_CHUNK", batch)
    rows = _rows(23)
    retried = dict(rows[5], status="ok", reason="", tracking_rms_m=0.5)  # a case run again: its newest row counts
    store = ResultsStore(tmp_path / "new", part_rows=5)
    for row in [*rows, retried]:
        store.add(row, None)
    store.close()
    # what the harness wrote before: every row kept in memory, the whole table written from them
    by_id = {r["case_id"]: r for r in rows}
    by_id.pop(retried["case_id"])
    by_id[retried["case_id"]] = retried
    old = tmp_path / "old"
    old.mkdir()
    whole = typed(pd.DataFrame(list(by_id.values())))
    whole.to_parquet(old / RESULTS_FILE, index=False)
    whole.to_csv(old / CSV_FILE, index=False)
    assert (tmp_path / "new" / CSV_FILE).read_bytes() == (old / CSV_FILE).read_bytes()
    new = pd.read_parquet(tmp_path / "new" / RESULTS_FILE)
    pd.testing.assert_frame_equal(new, pd.read_parquet(old / RESULTS_FILE), check_exact=True)
    pd.testing.assert_frame_equal(load(tmp_path / "new"), load(old), check_exact=True)
    assert new.loc[new["case_id"] == retried["case_id"], "tracking_rms_m"].item() == 0.5


def test_a_crash_between_parts_loses_no_row_and_resume_compacts(tmp_path):
    store = ResultsStore(tmp_path, part_rows=4)
    rows = _rows(10)
    for row in rows:
        store.add(row, None)
    del store  # the process dies here (each row was flushed): two parts and a journal of two rows, no table
    with open(tmp_path / JOURNAL_FILE, "ab") as f:
        f.write(b'{"case_id": "cut sho')  # and the line it was writing is cut short
    assert len(_parts(tmp_path)) == 2 and _journal_lines(tmp_path) == 3
    assert list(load(tmp_path)["case_id"]) == [r["case_id"] for r in rows]
    resumed = ResultsStore(tmp_path)  # a resume compacts first
    assert not (tmp_path / PARTS_DIR).exists() and not (tmp_path / JOURNAL_FILE).exists()
    assert list(resumed.frame()["case_id"]) == [r["case_id"] for r in rows]
    assert list(pd.read_csv(tmp_path / CSV_FILE, dtype=str)["case_id"]) == [r["case_id"] for r in rows]


def test_a_row_in_a_part_and_in_the_journal_counts_once(tmp_path):
    # a crash after a part was written and before the journal it replaces was deleted
    store = ResultsStore(tmp_path, part_rows=3)
    rows = _rows(3)
    for row in rows:
        store.add(row, None)
    (tmp_path / JOURNAL_FILE).write_text("".join(json.dumps(r, default=plain_value) + "\n" for r in rows))
    assert _parts(tmp_path) == ["part-000000.parquet"]
    assert list(load(tmp_path)["case_id"]) == [r["case_id"] for r in rows]


_KILLED = """
import os, sys
from redopt.bench import run_suite, store
from redopt.bench.executors import inline
store.PART_ROWS = 2
real, done = inline.run_case, [0]

def dies_at_the_sixth(job):
    done[0] += 1
    if done[0] == 6:
        os._exit(9)  # killed: no finally, no compaction
    return real(job)

inline.run_case = dies_at_the_sixth
run_suite(sys.argv[1], sys.argv[2], executor="inline", progress=False)
"""


def test_a_run_killed_mid_sweep_resumes_with_every_finished_case(tmp_path, capsys):
    out = tmp_path / "out"
    script = tmp_path / "killed.py"
    script.write_text(textwrap.dedent(_KILLED))
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, str(script), str(SMOKE), str(out)], env=env, capture_output=True)
    assert proc.returncode == 9, proc.stderr.decode()[-2000:]
    # five cases finished: two parts of two rows and a journal of one, no table yet
    assert _parts(out) == ["part-000000.parquet", "part-000001.parquet"] and _journal_lines(out) == 1
    assert not (out / RESULTS_FILE).exists()
    partial = load(out)
    assert len(partial) == 5 and partial["case_id"].is_unique
    assert all((out / "runs").glob(f"*-{cid}/run.npz") for cid in partial["case_id"])
    plan = plan_suite(SMOKE, out, resume=True)
    assert plan.count("skip") == 5 and plan.count("run") == 1
    with pytest.raises(redopt.ConfigError, match="already holds results; pass --resume"):
        run_suite(SMOKE, out, executor="inline", progress=False)
    df = run_suite(SMOKE, out, executor="inline", resume=True, progress=False)
    assert len(df) == 6 and df["case_id"].is_unique and (df["status"] == "ok").all()
    assert set(partial["case_id"]) < set(df["case_id"])
    assert not (out / PARTS_DIR).exists() and not (out / JOURNAL_FILE).exists()
    pd.testing.assert_frame_equal(load(out), df, check_exact=True)


def test_force_deletes_the_parts_of_a_killed_run(tmp_path):
    store = ResultsStore(tmp_path / "out", part_rows=2)
    for row in _rows(3):
        store.add(row, None)
    del store  # killed: no compaction
    (tmp_path / "out" / PARTS_DIR / ".part-000001.parquet.abc.tmp").write_bytes(b"cut short")
    df = run_suite(SMOKE, tmp_path / "out", executor="inline", only="smoke/pinv/*", force=True, progress=False)
    assert len(df) == 2 and len(load(tmp_path / "out")) == 2
    assert not (tmp_path / "out" / PARTS_DIR).exists()


def test_a_sweep_in_parts_gives_the_table_and_report_of_one_in_one_part(tmp_path, monkeypatch):
    whole = run_suite(SMOKE, tmp_path / "whole", executor="inline", progress=False)
    monkeypatch.setattr(store_module, "PART_ROWS", 2)
    parts = run_suite(SMOKE, tmp_path / "parts", executor="inline", progress=False)
    columns = [c for c in whole.columns if c not in redopt.bench.TIMING_COLUMNS and not c.startswith("step_")]
    columns = [c for c in columns if c not in ("cpu_share", "deadline_misses", "worker")]
    pd.testing.assert_frame_equal(whole[columns], parts[columns], check_exact=True)
    loaded: list[str] = []
    real = Run.load

    def counted(directory, **kwargs):
        loaded.append(Path(directory).name)
        return real(directory, **kwargs)

    monkeypatch.setattr(Run, "load", counted)
    text = write_report(tmp_path / "parts").read_text()
    assert sorted(loaded) == sorted(set(loaded)) and len(loaded) == 6  # every log read once
    assert "## smoke" in text and "| pinv | ideal | 2/2 |" in text
    for fig in ("timeseries_smoke.png", "compute_time.png", "quality_cost.png"):
        assert (tmp_path / "parts" / "figures" / fig).stat().st_size > 1000


class _FullDisk:
    """A run log whose saving fails like a full disk."""

    def save(self, directory, root=None):
        raise OSError(28, "No space left on device")


def test_a_background_store_saves_in_order_and_raises_its_error_once(tmp_path):
    store = ResultsStore(tmp_path / "ok", part_rows=3, background=True)
    rows = _rows(7)
    for row in rows:
        store.add(row, None)
    assert list(store.frame()["case_id"]) == [r["case_id"] for r in rows]  # waits for the writer
    store.close()
    assert list(pd.read_parquet(tmp_path / "ok" / RESULTS_FILE)["case_id"]) == [r["case_id"] for r in rows]

    store = ResultsStore(tmp_path / "full", background=True)
    with pytest.raises(OSError, match="No space left on device"):
        store.add(rows[0], None)
        store.add(rows[1], _FullDisk())
        for row in rows[2:]:  # the error comes back with one of these, or with close
            store.add(row, None)
        store.close()
    store.close()  # raised once: closing again compacts what was saved before the error, quietly
    assert list(load(tmp_path / "full")["case_id"]) == [rows[0]["case_id"]]
    assert (tmp_path / "full" / RESULTS_FILE).exists() and not (tmp_path / "full" / JOURNAL_FILE).exists()


def _grid_suite(folder: Path):
    """Two scenes (one perturbed, one not) x deterministic resolvers (folded on the unperturbed
    scene), one with a grid of two x two plants x their seeds."""
    scene = folder / "perturbed.toml"
    scene.write_text(Path(SCENE).read_text() + "\n[perturb]\nq0_deg = 1.0\n")
    return suite_from_dict(
        {
            "name": "grid",
            "scenarios": [str(scene), "straight"],
            "seeds": {"smoke": 3, "straight": [5, 7]},
            "plants": ["ideal", {"type": "servo_lag", "tau": 0.05}],
            "resolvers": [{"name": "pinv"}, {"name": "gradient", "grid": {"gain": [50.0, 200.0]}}],
        },
        str(folder / "grid.toml"),
    )


def test_a_suite_expands_lazily_into_its_cases_in_their_order(tmp_path):
    suite = _grid_suite(tmp_path)
    cases = suite.expand()
    listed = suite.cases()
    assert len(cases) == len(listed) and list(cases) == listed  # iterated
    assert [cases[i] for i in range(len(cases))] == listed  # indexed: the same cases, by arithmetic
    assert cases[-1] == listed[-1] and cases[3:7] == listed[3:7]
    with pytest.raises(IndexError):
        cases[len(cases)]
    # the order: scenario, resolver setting, plant, seed (fastest); the deterministic pinv once per
    # plant on the unperturbed scene, standing for its seeds
    order = []
    for scn in suite.scenarios:
        folded = not suite.perturbations[scn].active
        for spec in suite.resolvers:
            seeds = suite.seeds[scn][:1] if folded and not spec.stochastic else suite.seeds[scn]
            for params, plant, seed in itertools.product(spec.combinations(), suite.plants, seeds):
                order.append((scn, spec.name, params, plant["type"], seed))
    assert [(c.scenario, c.resolver, c.params, c.plant["type"], c.seed) for c in cases] == order
    assert {(c.scenario, c.seeds_represented) for c in listed} == {("smoke", 1), ("straight", 2)}
    assert len(listed) == 3 * 3 * 2 + 3 * 2  # smoke: (pinv, two gains) x plants x 3 seeds; straight: one seed
    assert cases.resolvers() == {"pinv", "gradient"} and cases.resolvers([0]) == {listed[0].resolver}
    chosen = select(cases, "smoke/gradient*/2")
    assert [cases[int(i)] for i in chosen.index] == suite.cases("smoke/gradient*/2")
    with pytest.raises(redopt.ConfigError, match=f"matched 0 of {len(listed)} cases"):
        select(cases, "nothing/*")


def test_the_plan_of_a_large_sweep_holds_bytes_a_case_not_its_cases():
    # counting and indexing 200,000 cases makes none but the one asked for; the plan of 2,000 (their
    # positions and 64-bit ids) holds 12 bytes a case, where a list of Case objects took hundreds
    n = 200_000
    data = {"name": "big", "scenarios": [SCENE], "seeds": n, "perturb": {"q0_deg": 1.0}}
    data["resolvers"] = [{"name": "pinv"}]
    with limits.raised(max_cases=n):
        suite = suite_from_dict(data, str(ROOT / "benchmarks" / "big.toml"))
    tracemalloc.start()
    try:
        cases = suite.expand()
        assert len(cases) == n and cases[n - 1].seed == n - 1
        expanding = tracemalloc.get_traced_memory()[1]
        small = suite_from_dict({**data, "seeds": 2000}, str(ROOT / "benchmarks" / "big.toml")).expand()
        tracemalloc.reset_peak()
        before = tracemalloc.get_traced_memory()[0]
        chosen = select(small, None)
        planning = tracemalloc.get_traced_memory()[1] - before
    finally:
        tracemalloc.stop()
    assert expanding < 50_000, expanding  # a list of the 200,000 Case objects: about 50 MB
    assert len(chosen.ids) == 2000 and np.unique(chosen.ids).size == 2000
    assert planning < 2000 * 40, planning  # the 2,000 Case objects alone: about 430 kB
    assert chosen.ids[17] == id64(small[17].case_id)


def test_resume_skips_done_and_failed_cases_and_retry_failed_reruns_these(tmp_path, monkeypatch):
    ran: list[int] = []

    def instant(job):  # the harness's decisions only: a case "runs" in no time
        ran.append(job.case.seed)
        return dict(failed_row(job, "", 0.0), status="ok", reason=None), None

    monkeypatch.setattr(inline, "run_case", instant)
    monkeypatch.setattr(inline, "warm_case", lambda case: 0.0)
    out, only, suite = tmp_path / "out", "smoke/pinv/*", load_suite(SMOKE)
    first = run_suite(suite, out, executor="inline", only=only, progress=False)
    table = load(out)
    failed = table.loc[table["seed"] == 1, "case_id"].item()
    table.loc[table["seed"] == 1, "status"] = "failed"
    table.to_parquet(out / RESULTS_FILE, index=False)
    assert [(c.action, c.why) for c in plan_suite(suite, out, resume=True, only=only).cases] == [
        ("skip", "done"),
        ("skip", "failed"),
    ]
    plan = plan_suite(suite, out, resume=True, only=only, retry_failed=True)
    assert [(c.action, c.why) for c in plan.cases] == [("skip", "done"), ("run", "failed before")]
    again = run_suite(suite, out, executor="inline", resume=True, only=only, progress=False)
    assert len(again) == 2 and (again["status"] == "failed").sum() == 1  # skipped, kept
    retried = run_suite(suite, out, executor="inline", resume=True, only=only, retry_failed=True, progress=False)
    assert list(retried["case_id"]) == list(first["case_id"]) and (retried["status"] == "ok").all()
    assert ran == [0, 1, 1]  # the first run's two cases, then only the failed one
    assert json.loads((out / "provenance.json").read_text())[-1]["cases"] == 1
    assert load(out).set_index("case_id").loc[failed, "status"] == "ok"


def test_the_compaction_holds_a_batch_of_rows_not_the_table(tmp_path, monkeypatch):
    rows = _rows(2000)
    store = ResultsStore(tmp_path / "out", part_rows=500)  # four parts
    for row in rows:
        store.add(row, None)
    monkeypatch.setattr(results_module, "CHUNK", 250)
    tracemalloc.start()
    try:
        store.close()  # the compaction: the parts read and the table written, 250 rows at a time
        streamed = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert list(load(tmp_path / "out")["case_id"]) == [r["case_id"] for r in rows]
    # the whole table in pandas took about 4.7 MB here (Python and numpy objects; Arrow's strings aside)
    assert streamed < 2_000_000, streamed
