"""The harness at scale: results are written append-only (a journal line per case, a Parquet part
per thousand rows), compacted into the table at the end and on resume, into exactly the table the
whole-table writing gave; a run killed between parts resumes losing no finished case; the report
reads each run log once. No timings are asserted: benchmarks/bench_harness.py measures them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import redopt
from redopt.bench import load, load_suite, plan_suite, run_suite, write_report
from redopt.bench import results as results_module
from redopt.bench.case import failed_row
from redopt.bench.results import CSV_FILE, JOURNAL_FILE, PARTS_DIR, RESULTS_FILE, ResultsStore, _plain, _typed

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "benchmarks" / "smoke.toml"


def _rows(n: int) -> list[dict]:
    """n rows with every column (failed rows of the smoke suite's first case, ids made distinct),
    with values of every kind: text, counts, floats, NaN."""
    case = load_suite(SMOKE).cases()[0].to_dict()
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
        assert len(store._buffer) == i % 4  # the store holds at most one part's rows
        assert list(load(tmp_path)["case_id"]) == [r["case_id"] for r in rows[:i]]  # readable at every moment
    first = (tmp_path / PARTS_DIR / "part-000000.parquet").stat()
    store.add(_rows(11)[10], None)
    again = (tmp_path / PARTS_DIR / "part-000000.parquet").stat()
    assert (again.st_ino, again.st_mtime_ns) == (first.st_ino, first.st_mtime_ns)  # a part is never rewritten
    store.close()
    assert (tmp_path / RESULTS_FILE).exists() and not (tmp_path / PARTS_DIR).exists()
    assert not (tmp_path / JOURNAL_FILE).exists()
    assert len(load(tmp_path)) == 11


def test_compaction_gives_the_table_the_whole_table_writing_gave(tmp_path):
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
    whole = _typed(pd.DataFrame(list(by_id.values())))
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
    store._journal.close()  # the process dies here: two parts and a journal of two rows, no table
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
    (tmp_path / JOURNAL_FILE).write_text("".join(json.dumps(r, default=_plain) + "\n" for r in rows))
    assert _parts(tmp_path) == ["part-000000.parquet"]
    assert list(load(tmp_path)["case_id"]) == [r["case_id"] for r in rows]


_KILLED = """
import os, sys
from redopt.bench import executors, results, run_suite
results.PART_ROWS = 2
real, done = executors.run_case, [0]

def dies_at_the_sixth(case):
    done[0] += 1
    if done[0] == 6:
        os._exit(9)  # killed: no finally, no compaction
    return real(case)

executors.run_case = dies_at_the_sixth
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
    store._journal.close()
    (tmp_path / "out" / PARTS_DIR / ".part-000001.parquet.abc.tmp").write_bytes(b"cut short")
    df = run_suite(SMOKE, tmp_path / "out", executor="inline", only="smoke/pinv/*", force=True, progress=False)
    assert len(df) == 2 and len(load(tmp_path / "out")) == 2
    assert not (tmp_path / "out" / PARTS_DIR).exists()


def test_a_sweep_in_parts_gives_the_table_and_report_of_one_in_one_part(tmp_path, monkeypatch):
    whole = run_suite(SMOKE, tmp_path / "whole", executor="inline", progress=False)
    monkeypatch.setattr(results_module, "PART_ROWS", 2)
    parts = run_suite(SMOKE, tmp_path / "parts", executor="inline", progress=False)
    columns = [c for c in whole.columns if c not in redopt.bench.TIMING_COLUMNS and not c.startswith("step_")]
    columns = [c for c in columns if c not in ("cpu_share", "deadline_misses", "worker")]
    pd.testing.assert_frame_equal(whole[columns], parts[columns], check_exact=True)
    loaded: list[str] = []
    real = results_module.Run.load

    def counted(directory):
        loaded.append(Path(directory).name)
        return real(directory)

    monkeypatch.setattr(results_module.Run, "load", counted)
    text = write_report(tmp_path / "parts").read_text()
    assert sorted(loaded) == sorted(set(loaded)) and len(loaded) == 6  # every log read once
    assert "## smoke" in text and "| pinv | ideal | 2/2 |" in text
    for fig in ("timeseries_smoke.png", "compute_time.png", "quality_cost.png"):
        assert (tmp_path / "parts" / "figures" / fig).stat().st_size > 1000


class _FullDisk:
    """A run log whose saving fails like a full disk."""

    def save(self, directory):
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
