"""The results table of a benchmark directory: one row per case, appended as each case finishes
(a line of the journal, then a Parquet part of a thousand rows) and compacted into one Parquet and
one CSV table when a run ends and when it resumes (each file written to a temporary name and
renamed, so every file is always whole), and the per-step logs under ``runs/``, one folder per case
named for it and ending in its id (``runs/cluttered-qp-s0-<case_id>/``; folders of older
directories, ``runs/<case_id>/``, load too).

Layout of a results directory::

    results.parquet, results.csv   the table (redopt.bench.columns.COLUMNS) as of the last compaction
    results.parts/part-NNNNNN.parquet
                                   rows finished since, a thousand a part (during a run, or after a crash)
    results.jsonl                  rows finished since the last part (one JSON a line)
    .lock                          held by the run writing here (its PID inside)
    runs/SCENARIO-RESOLVER-sSEED-<case_id>/run.npz, run.json   per-step log of each case (redopt.run)
    provenance.json                one record per run segment: versions, commit, CPU, date, executor
    suite.toml                     the suite file as run
    report.md, figures/            written by ``redopt report``

:func:`load` reads the table, the parts and the journal together (a row in several of them: the
newest counts), so every finished row is there at every moment, also while a run writes.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..files import CONTROL, inside, open_read, plain
from ..limits import NAME_PATTERN
from .case import CASE_ID, id64
from .columns import COLUMNS, PANDAS_DTYPES, ROW_COLUMNS

__all__ = [
    "load",
    "scan",
    "has_results",
    "typed",
    "empty_table",
    "part_files",
    "journal_frames",
    "StoredTable",
    "check_table",
    "ids64",
    "RESULTS_FILE",
    "CSV_FILE",
    "JOURNAL_FILE",
    "PARTS_DIR",
    "CHUNK",
    "JOURNAL_CHUNK",
]

RESULTS_FILE = "results.parquet"
CSV_FILE = "results.csv"
JOURNAL_FILE = "results.jsonl"
PARTS_DIR = "results.parts"
CHUNK = 2000
"""Rows of a table read or written at a time (a Parquet row group of the table): the memory of the
compaction and of a scan is that of a batch, whatever the size of the table."""
JOURNAL_CHUNK = 250
"""Journal lines typed at a time when read (a line's dict is large; the typed rows are small)."""
MAX_TABLE_BYTES = 1 << 34
"""[B] The largest results table or part read (a million cases take about 100 MB)."""
MAX_JOURNAL_BYTES = 1 << 30
"""[B] The largest journal read (it holds the rows since the last part: a thousand)."""


def typed(df: pd.DataFrame) -> pd.DataFrame:
    """The table in the columns of :data:`~redopt.bench.columns.COLUMNS`, with their types."""
    df = df.reindex(columns=list(ROW_COLUMNS))
    for c in COLUMNS:
        values = df[c.name] if c.kind == "str" else pd.to_numeric(df[c.name])
        df[c.name] = values.astype(PANDAS_DTYPES[c.kind])
    return df


def empty_table() -> pd.DataFrame:
    return typed(pd.DataFrame(columns=list(ROW_COLUMNS)))


def has_results(directory: str | Path) -> bool:
    """Whether ``directory`` holds results: a table, a journal or parts."""
    d = Path(directory)
    return (d / RESULTS_FILE).exists() or (d / JOURNAL_FILE).exists() or bool(part_files(d))


def part_files(d: Path) -> list[Path]:
    """The parts of ``d``, oldest first (not the temporary files of a part being written)."""
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        return sorted(
            p for p in inside(PARTS_DIR, d).iterdir() if p.name.startswith("part-") and p.suffix == ".parquet"
        )
    return []


def ids64(case_ids: Iterable[Any]) -> np.ndarray:
    """Case ids as a ``uint64`` array (:func:`id64`; a missing id as the string ``"<NA>"``): 8
    bytes an id, where a set of the strings takes about a hundred."""
    return np.fromiter((id64(x if isinstance(x, str) else str(x)) for x in case_ids), np.uint64)


_REQUIRED = ("case_id", "scenario", "label", "status", "seed")


def _journal_lines(path: Path) -> Iterator[dict[str, Any]]:
    with open_read(path.name, path.parent, MAX_JOURNAL_BYTES, "results journal") as f:
        for raw in f:
            try:
                row = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):  # cut short by a crash, or garbage
                continue
            if isinstance(row, dict) and "case_id" in row:
                yield row


def journal_frames(path: Path) -> list[pd.DataFrame]:
    """The journal's rows as typed frames of at most :data:`JOURNAL_CHUNK` rows ([] if it is gone)."""
    frames: list[pd.DataFrame] = []
    chunk: list[dict[str, Any]] = []

    def flush() -> None:
        try:
            frame = typed(pd.DataFrame(chunk))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: not a redopt results journal ({e})") from e
        frames.append(_checked(frame, path))  # before a compaction could write its rows anywhere
        chunk.clear()

    try:
        for row in _journal_lines(path):
            chunk.append(row)
            if len(chunk) >= JOURNAL_CHUNK:
                flush()
    except FileNotFoundError:  # compacted or moved into a part before we opened it: the rows are elsewhere
        raise _MovedError from None
    if chunk:
        flush()
    return frames


class _MovedError(Exception):
    """A file vanished while it was read (a writer compacted it): read again."""


def _table(path: Path, what: str) -> pd.DataFrame:
    try:
        with open_read(path.name, path.parent, MAX_TABLE_BYTES, what) as f:
            df = pd.read_parquet(f)
    except FileNotFoundError:
        raise _MovedError from None
    except ConfigError:
        raise
    except Exception as e:  # truncated, foreign or not Parquet at all
        raise ConfigError(f"{path}: not a readable {what} ({type(e).__name__}: {str(e)[:120]})") from e
    missing = [c for c in _REQUIRED if c not in df.columns]
    if missing:
        raise ConfigError(f"{path}: not a redopt results table (no column {', '.join(missing)})")
    try:
        frame = typed(df)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{path}: not a redopt results table ({e})") from e
    return _checked(frame, path)


_MAX_TEXT = 10_000
"""Characters a text cell read back from a table may have (a suite's labels and parameters are far shorter)."""
_FREE_TEXT = ("reason",)
"""Text columns that may hold anything (an exception's message): every use of them flattens it."""


_JSON_TEXT = ("params", "effective_params", "perturb")
"""Columns of JSON text (a setting's parameters, the perturbation)."""


def _json_control(text: str) -> bool:
    """Whether the JSON ``text`` is not what redopt writes there: a string inside it holds a control
    character, or it does not parse (or nests too deep)."""

    def walk(x: Any) -> bool:
        if isinstance(x, str):
            return bool(CONTROL.search(x))
        if isinstance(x, dict):
            return any(walk(k) or walk(v) for k, v in x.items())
        if isinstance(x, list):
            return any(walk(v) for v in x)
        return False

    try:
        return walk(json.loads(text))
    except (ValueError, RecursionError):
        return True  # redopt writes these with json.dumps: text that does not parse is not its


def _checked(df: pd.DataFrame, where: Path) -> pd.DataFrame:
    """``df`` if what it holds is what a suite could have written (names become file names and
    every text report text): scenario and resolver names (:data:`redopt.limits.NAME_PATTERN`),
    16-digit hexadecimal case ids, and every other text column (the free-text ``reason`` aside)
    without control characters (:data:`redopt.files.CONTROL`) and at most :data:`_MAX_TEXT`
    characters; ConfigError naming the first bad row otherwise."""
    tests = [
        (c, ~df[c].fillna("").astype(str).str.fullmatch(pattern), allowed)
        for c, pattern, allowed in (
            ("scenario", NAME_PATTERN.pattern, "a name of 1-64 letters, digits and _ . + -"),
            ("resolver", NAME_PATTERN.pattern, "a name of 1-64 letters, digits and _ . + -"),
            ("case_id", CASE_ID.pattern, "16 hexadecimal digits"),
        )
        if c in df
    ]
    for c in df.columns:
        if c in _FREE_TEXT or c in ("scenario", "resolver", "case_id") or _KINDS.get(c) != "str":
            continue
        text = df[c].fillna("").astype(str)
        bad = text.str.contains(CONTROL.pattern) | (text.str.len() > _MAX_TEXT)
        tests.append((c, bad, f"text of at most {_MAX_TEXT} characters without control characters"))
    for c in _JSON_TEXT:  # their strings, once parsed, become report text too
        if c in df:
            values = df[c].dropna().astype(str)
            flagged = {v for v in values.unique() if _json_control(v)}
            if flagged:
                tests.append(
                    (c, values.isin(flagged).reindex(df.index, fill_value=False), "JSON without control characters")
                )
    for column, bad, allowed in tests:
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            value = plain(str(df[column].iloc[i]))
            raise ConfigError(
                f"{where}: row {i}: {column} {value[:80]!r}: not what redopt writes ({allowed}); "
                "the table was changed by hand or by someone else"
            )
    return df


def _read(d: Path) -> pd.DataFrame:
    # the journal first, then the parts, then the table: a writer moves rows the other way (journal
    # -> part -> table), each file whole before the one it replaces goes, so every row is in one of them
    journal = journal_frames(d / JOURNAL_FILE) if (d / JOURNAL_FILE).exists() else []
    parts = [_table(p, "results part") for p in part_files(d)]
    path = d / RESULTS_FILE
    table = [_table(path, "results table")] if path.exists() else []
    frames = [f for f in table + parts + journal if len(f)]
    if not frames:
        return empty_table()
    df = frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)
    if len(frames) == 1 and df["case_id"].is_unique:  # a compacted table: not copied (copy on write)
        return df.reset_index(drop=True)
    return df.drop_duplicates("case_id", keep="last").reset_index(drop=True)


def _columns(df: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """``df`` in these columns of the table, with their types (a missing one empty)."""
    out = df.reindex(columns=list(columns))
    for name in columns:
        kind = _KINDS[name]
        values = out[name] if kind == "str" else pd.to_numeric(out[name])
        out[name] = values.astype(PANDAS_DTYPES[kind])
    return out


_KINDS = {c.name: c.kind for c in COLUMNS}


def _check_columns(path: Path, names: Iterable[str]) -> None:
    missing = [c for c in _REQUIRED if c not in set(names)]
    if missing:
        raise ConfigError(f"{path}: not a redopt results table (no column {', '.join(missing)})")


class StoredTable:
    """A Parquet file of rows (the table or a part), read a batch of at most :data:`CHUNK` rows at
    a time, typed; the errors of :func:`load` for a damaged or foreign file. The file is open only
    while it is read (a compaction of many parts holds one open file, not one per part)."""

    def __init__(self, path: Path, what: str) -> None:
        self.path, self.what = path, what
        f = self._open()
        try:
            self.names = f.schema_arrow.names
        finally:
            f.close()
        _check_columns(path, self.names)

    def _open(self) -> Any:
        import pyarrow.parquet as pq

        try:
            f = open_read(self.path.name, self.path.parent, MAX_TABLE_BYTES, self.what)
            return pq.ParquetFile(f)  # it closes the file when closed
        except FileNotFoundError:
            raise _MovedError from None
        except ConfigError:
            raise
        except Exception as e:  # truncated, foreign or not Parquet at all
            raise self._error(e) from e

    def _error(self, e: Exception) -> ConfigError:
        return ConfigError(f"{self.path}: not a readable {self.what} ({type(e).__name__}: {str(e)[:120]})")

    def batches(self, keep: np.ndarray | None = None, columns: Sequence[str] | None = None) -> Iterator[pd.DataFrame]:
        """The rows (``keep``: only those where it is true, and no batch without one), in
        ``columns`` (None: every column of the table)."""
        wanted = list(columns) if columns is not None else None
        present = None if wanted is None else [c for c in wanted if c in self.names]
        at = 0
        f = self._open()
        try:
            for batch in f.iter_batches(batch_size=CHUNK, columns=present, use_pandas_metadata=False):
                n = batch.num_rows
                kept = keep[at : at + n] if keep is not None else None
                at += n
                if kept is not None and not kept.any():
                    continue
                df = batch.to_pandas()
                if kept is not None and not kept.all():
                    df = df[kept].reset_index(drop=True)
                yield _checked(typed(df) if wanted is None else _columns(df, wanted), self.path)
        except ConfigError:
            raise
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{self.path}: not a redopt results table ({e})") from e
        except OSError as e:
            if isinstance(e, FileNotFoundError):
                raise _MovedError from None
            raise self._error(e) from e
        finally:
            f.close()

    def ids(self) -> np.ndarray:
        """Every row's :func:`id64`, in order."""
        parts = [ids64(df["case_id"]) for df in self.batches(None, ["case_id"])]
        return np.concatenate(parts) if parts else np.zeros(0, np.uint64)


def check_table(path: Path, what: str) -> None:
    """ConfigError (as :func:`load` gives) unless ``path`` is a readable results table."""
    StoredTable(path, what)


def scan(directory: str | Path, columns: Sequence[str]) -> Iterator[pd.DataFrame]:
    """The rows of a results directory in these columns only (typed; a column an older table
    lacks: empty), in batches of at most :data:`CHUNK` rows: a compacted table is read a batch
    at a time, so that what the harness holds does not grow with it (a directory with a journal
    or parts, e.g. of a killed run, is read whole, with :func:`load`)."""
    d = Path(directory)
    if (d / JOURNAL_FILE).exists() or part_files(d):
        yield load(d)[list(columns)]
    elif (d / RESULTS_FILE).exists():
        yield from StoredTable(d / RESULTS_FILE, "results table").batches(None, columns)  # each batch checked


def load(directory: str | Path) -> pd.DataFrame:
    """The results table of a benchmark directory (one row per case, typed columns)."""
    d = Path(directory)
    if not has_results(d):
        raise ConfigError(f"{directory}: no {RESULTS_FILE} here; run `redopt bench SUITE --out {directory}` first")
    for _ in range(10):
        try:
            return _read(d)  # each file's rows checked as read (_table, journal_frames)
        except _MovedError:  # a writer moved rows while we read: read again
            continue
    raise ConfigError(f"{directory}: its results kept changing while they were read; try again")
