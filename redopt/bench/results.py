"""The results table of a benchmark directory: one row per case, saved as Parquet and CSV after
every finished case (each file written to a temporary name and renamed, so both are always whole),
and the per-step logs under ``runs/<case_id>/``.

Layout of a results directory::

    results.parquet, results.csv   the table (ROW_COLUMNS)
    runs/<case_id>/run.npz, run.json   per-step log of each case (see redopt.run)
    provenance.json                versions, commit, CPU, date, suite hash
    suite.toml                     the suite file as run
    report.md, figures/            written by ``redopt report``
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import ConfigError
from ..run import Run
from .case import ROW_COLUMNS

__all__ = ["ResultsStore", "load", "load_run", "RESULTS_FILE"]

RESULTS_FILE = "results.parquet"
_INT_COLUMNS = ("seed", "steps", "collision_steps", "limit_hits", "deadline_misses")
_STR_COLUMNS = ("case_id", "scenario", "resolver", "label", "params", "plant", "status", "reason")


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    df = df.reindex(columns=list(ROW_COLUMNS))
    for c in _STR_COLUMNS:
        df[c] = df[c].astype("string")
    for c in _INT_COLUMNS:
        df[c] = pd.to_numeric(df[c]).astype("Int64")
    for c in set(ROW_COLUMNS) - set(_STR_COLUMNS) - set(_INT_COLUMNS):
        df[c] = pd.to_numeric(df[c]).astype("float64")
    return df


def _atomic_write(path: Path, write: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class ResultsStore:
    """Rows of a results directory, appended case by case and saved after each."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.rows: list[dict[str, Any]] = []
        path = self.dir / RESULTS_FILE
        if path.exists():
            self.rows = load(self.dir).to_dict("records")

    def done_ids(self) -> set[str]:
        return {str(r["case_id"]) for r in self.rows}

    def drop(self, case_ids: set[str]) -> None:
        """Forget the rows of these cases (e.g. to run failed ones again)."""
        self.rows = [r for r in self.rows if str(r["case_id"]) not in case_ids]

    def add(self, row: dict[str, Any], run: Run | None) -> None:
        """Save the run log (if any), then the row: a crash in between only redoes this case."""
        if run is not None:
            run.save(self.dir / "runs" / str(row["case_id"]))
        self.rows = [r for r in self.rows if r["case_id"] != row["case_id"]] + [row]
        self.save()

    def frame(self) -> pd.DataFrame:
        return _typed(pd.DataFrame(self.rows))

    def save(self) -> None:
        df = self.frame()
        _atomic_write(self.dir / RESULTS_FILE, lambda p: df.to_parquet(p, index=False))
        _atomic_write(self.dir / "results.csv", lambda p: df.to_csv(p, index=False))


def load(directory: str | Path) -> pd.DataFrame:
    """The results table of a benchmark directory (one row per case, typed columns)."""
    path = Path(directory) / RESULTS_FILE
    if not path.exists():
        raise ConfigError(f"{directory}: no {RESULTS_FILE} here; run `redopt bench SUITE --out {directory}` first")
    return _typed(pd.read_parquet(path))


def load_run(directory: str | Path, case_id: str) -> Run:
    """The per-step log of one case of a benchmark directory."""
    return Run.load(Path(directory) / "runs" / case_id)
