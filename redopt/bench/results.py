"""The results table of a benchmark directory: one row per case, journalled as each case finishes
and consolidated into Parquet and CSV (each file written to a temporary name and renamed, so both
are always whole), and the per-step logs under ``runs/``, one folder per case named for it and ending
in its id (``runs/cluttered-qp-s0-<case_id>/``; folders of older directories, ``runs/<case_id>/``,
load too).

Layout of a results directory::

    results.parquet, results.csv   the table (redopt.bench.columns.COLUMNS)
    results.jsonl                  rows finished since the table was last written (one JSON a line)
    .lock                          held by the run writing here (its PID inside)
    runs/SCENARIO-RESOLVER-sSEED-<case_id>/run.npz, run.json   per-step log of each case (redopt.run)
    provenance.json                one record per run segment: versions, commit, CPU, date, executor
    suite.toml                     the suite file as run
    report.md, figures/            written by ``redopt report``
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import ConfigError
from ..files import atomic_path
from ..run import Run
from .columns import COLUMNS, PANDAS_DTYPES, ROW_COLUMNS

__all__ = ["ResultsStore", "load", "load_run", "run_folder", "run_folder_name", "RESULTS_FILE", "JOURNAL_FILE"]

RESULTS_FILE = "results.parquet"
JOURNAL_FILE = "results.jsonl"


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    """The table in the columns of :data:`~redopt.bench.columns.COLUMNS`, with their types."""
    df = df.reindex(columns=list(ROW_COLUMNS))
    for c in COLUMNS:
        values = df[c.name] if c.kind == "str" else pd.to_numeric(df[c.name])
        df[c.name] = values.astype(PANDAS_DTYPES[c.kind])
    return df


def _atomic_write(path: Path, write: Any) -> None:
    with atomic_path(path) as tmp:
        write(tmp)


def run_folder_name(row: dict[str, Any]) -> str:
    """The folder under ``runs/`` of a case's log: ``SCENARIO-RESOLVER-sSEED-<case_id>``, e.g.
    ``cluttered-qp-s0-6f1c0e2a9b3d4c5e`` (the names are safe path parts, checked at load time)."""
    return f"{row['scenario']}-{row['resolver']}-s{row['seed']}-{row['case_id']}"


class ResultsStore:
    """Rows of a results directory, journalled case by case and consolidated into the table.

    Each finished case appends one line to ``results.jsonl`` (flushed to disk): the cost of saving
    a case does not grow with the table. The Parquet and CSV tables are rewritten from all rows at
    most every ``every`` seconds and by :meth:`close`, which then empties the journal. Readers
    (:func:`load`) merge the table and the journal, so nothing finished is ever missing."""

    def __init__(self, directory: str | Path, every: float = 30.0) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.every = every
        self.rows: dict[str, dict[str, Any]] = {}
        if (self.dir / RESULTS_FILE).exists() or (self.dir / JOURNAL_FILE).exists():
            self.rows = {str(r["case_id"]): r for r in load(self.dir).to_dict("records")}
        self._saved = time.monotonic()

    def done_ids(self) -> set[str]:
        return set(self.rows)

    def drop(self, case_ids: set[str]) -> None:
        """Forget the rows of these cases (e.g. to run failed ones again); saved by the next save."""
        for cid in case_ids:
            self.rows.pop(cid, None)
        self.save()

    def add(self, row: dict[str, Any], run: Run | None) -> None:
        """Save the run log (if any), then journal the row: a crash in between only redoes this case."""
        if run is not None:
            run.save(self.dir / "runs" / run_folder_name(row))
        self.rows[str(row["case_id"])] = row
        with open(self.dir / JOURNAL_FILE, "a") as f:
            f.write(json.dumps(row, default=_plain) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if time.monotonic() - self._saved > self.every:
            self.save()

    def frame(self) -> pd.DataFrame:
        return _typed(pd.DataFrame(list(self.rows.values())))

    def save(self) -> None:
        """Rewrite the table from every row, then empty the journal."""
        df = self.frame()
        _atomic_write(self.dir / RESULTS_FILE, lambda p: df.to_parquet(p, index=False))
        _atomic_write(self.dir / "results.csv", lambda p: df.to_csv(p, index=False))
        (self.dir / JOURNAL_FILE).unlink(missing_ok=True)
        self._saved = time.monotonic()

    close = save


def _plain(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    return None if x is pd.NA else str(x)


_REQUIRED = ("case_id", "scenario", "label", "status", "seed")


def _journal(path: Path) -> list[dict[str, Any]]:
    rows = []
    for raw in path.read_bytes().splitlines():
        try:
            row = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):  # a line cut short by a crash, or garbage
            continue
        if isinstance(row, dict) and "case_id" in row:
            rows.append(row)
    return rows


def load(directory: str | Path) -> pd.DataFrame:
    """The results table of a benchmark directory (one row per case, typed columns)."""
    d = Path(directory)
    path, journal = d / RESULTS_FILE, d / JOURNAL_FILE
    if not path.exists() and not journal.exists():
        raise ConfigError(f"{directory}: no {RESULTS_FILE} here; run `redopt bench SUITE --out {directory}` first")
    frames = []
    if path.exists():
        try:
            frames.append(pd.read_parquet(path))
        except Exception as e:  # truncated, foreign or not Parquet at all
            raise ConfigError(f"{path}: not a readable results table ({type(e).__name__}: {str(e)[:120]})") from e
        missing = [c for c in _REQUIRED if c not in frames[0].columns]
        if missing:
            raise ConfigError(f"{path}: not a redopt results table (no column {', '.join(missing)})")
    if journal.exists():
        frames.append(pd.DataFrame(_journal(journal)))
    df = pd.concat([f for f in frames if len(f)], ignore_index=True) if any(len(f) for f in frames) else frames[0]
    if len(df):
        df = df.drop_duplicates("case_id", keep="last")
    try:
        return _typed(df).reset_index(drop=True)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{path}: not a redopt results table ({e})") from e


class _Folders:
    """The run folders of the last ``runs/`` directory scanned, by case id (one directory kept, so
    that loading every log of a results directory scans it once)."""

    def __init__(self) -> None:
        self.runs: Path | None = None
        self.by_id: dict[str, Path] = {}

    def find(self, runs: Path, case_id: str) -> Path | None:
        found = self.by_id.get(case_id) if runs == self.runs else None
        if found is not None and found.is_dir():
            return found
        self.runs, self.by_id = runs, {}
        with os.scandir(runs) as entries:
            for e in entries:
                if e.is_dir():
                    self.by_id[e.name.rsplit("-", 1)[-1]] = Path(e.path)
        return self.by_id.get(case_id)


_FOLDERS = _Folders()


def run_folder(directory: str | Path, case_id: str) -> Path:
    """The folder of case ``case_id``'s log in a results directory: ``runs/...-<case_id>/``, or
    ``runs/<case_id>/`` in a directory written before the folders had names (ConfigError if none)."""
    runs = Path(directory) / "runs"
    if (runs / case_id).is_dir():
        return runs / case_id
    found = None
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        found = _FOLDERS.find(runs, case_id)
    if found is None:
        raise ConfigError(f"{runs}: no run folder of case {case_id!r} (runs/...-{case_id}/)")
    return found


def load_run(directory: str | Path, case_id: str) -> Run:
    """The per-step log of one case of a results directory."""
    return Run.load(run_folder(directory, case_id))
