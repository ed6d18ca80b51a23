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
import hashlib
import json
import os
import queue
import re
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..files import CONTROL, atomic_path, inside, make_dirs, open_append, open_read, plain, remove
from ..limits import NAME_PATTERN
from ..run import Run
from .columns import COLUMNS, PANDAS_DTYPES, ROW_COLUMNS

__all__ = [
    "ResultsStore",
    "load",
    "load_run",
    "run_folder",
    "run_folder_name",
    "has_results",
    "RESULTS_FILE",
    "CSV_FILE",
    "JOURNAL_FILE",
    "PARTS_DIR",
    "id64",
    "ids64",
    "scan",
]

RESULTS_FILE = "results.parquet"
CSV_FILE = "results.csv"
JOURNAL_FILE = "results.jsonl"
PARTS_DIR = "results.parts"
PART_ROWS = 1000
"""Rows of one Parquet part: the journal is moved into a part when it holds this many."""
SYNC_EVERY = 1.0
"""[s] The journal is flushed after every row (a crash of the process loses no finished row) and
synced to the disk at most this often (a crash of the machine loses at most this many seconds)."""
_CHUNK = 2000
"""Rows of a table read or written at a time (a Parquet row group of the table): the memory of the
compaction and of a scan is that of a batch, whatever the size of the table."""
_JOURNAL_CHUNK = 250
"""Journal lines typed at a time when read (a line's dict is large; the typed rows are small)."""
QUEUE_DEPTH = 8
"""Finished cases that may wait for the background writer (``ResultsStore(background=True)``)."""
MAX_TABLE_BYTES = 1 << 34
"""[B] The largest results table or part read (a million cases take about 100 MB)."""
MAX_JOURNAL_BYTES = 1 << 30
"""[B] The largest journal read (it holds the rows since the last part: a thousand)."""


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    """The table in the columns of :data:`~redopt.bench.columns.COLUMNS`, with their types."""
    df = df.reindex(columns=list(ROW_COLUMNS))
    for c in COLUMNS:
        values = df[c.name] if c.kind == "str" else pd.to_numeric(df[c.name])
        df[c.name] = values.astype(PANDAS_DTYPES[c.kind])
    return df


def _empty() -> pd.DataFrame:
    return _typed(pd.DataFrame(columns=list(ROW_COLUMNS)))


def _atomic_write(path: Path, root: Path, write: Any, sync: bool = False) -> None:
    with atomic_path(os.path.abspath(path), root) as tmp:
        write(tmp)
        if sync:  # on the disk before it replaces anything: a part stands in for journal lines
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def run_folder_name(row: dict[str, Any]) -> str:
    """The folder under ``runs/`` of a case's log: ``SCENARIO-RESOLVER-sSEED-<case_id>``, e.g.
    ``cluttered-qp-s0-6f1c0e2a9b3d4c5e`` (the names are safe path parts, checked at load time)."""
    return f"{row['scenario']}-{row['resolver']}-s{row['seed']}-{row['case_id']}"


def has_results(directory: str | Path) -> bool:
    """Whether ``directory`` holds results: a table, a journal or parts."""
    d = Path(directory)
    return (d / RESULTS_FILE).exists() or (d / JOURNAL_FILE).exists() or bool(_parts(d))


def _parts(d: Path) -> list[Path]:
    """The parts of ``d``, oldest first (not the temporary files of a part being written)."""
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        return sorted(
            p for p in inside(PARTS_DIR, d).iterdir() if p.name.startswith("part-") and p.suffix == ".parquet"
        )
    return []


_HEX_ID = re.compile(r"[0-9a-f]{16}")


def id64(case_id: str) -> int:
    """A case id as a 64-bit number: the id's 16 hex digits themselves (so no two ids share one),
    or, for a string that is not such an id, the first 8 bytes of its BLAKE2b hash."""
    if _HEX_ID.fullmatch(case_id):
        return int(case_id, 16)
    return int.from_bytes(hashlib.blake2b(case_id.encode(), digest_size=8).digest(), "big")


def ids64(case_ids: Iterable[Any]) -> np.ndarray:
    """Case ids as a ``uint64`` array (:func:`id64`; a missing id as the string ``"<NA>"``): 8
    bytes an id, where a set of the strings takes about a hundred."""
    return np.fromiter((id64(x if isinstance(x, str) else str(x)) for x in case_ids), np.uint64)


class ResultsStore:
    """The rows of a results directory, written append-only as cases finish.

    :meth:`add` saves a case's run log, then appends its row to ``results.jsonl`` (flushed at once,
    synced at most every :data:`SYNC_EVERY` seconds); every :data:`PART_ROWS` rows the journal's
    rows become one Parquet part under ``results.parts/`` and the journal starts again. So the cost
    of saving a case does not grow with the table, and the store holds no rows in memory (a part
    is made from the journal's lines). :meth:`close` (and opening a directory that has parts or a
    journal: a resume) compacts the table, the parts and the journal into ``results.parquet`` and
    ``results.csv``, the one step whose cost grows with the table, once per run segment; it reads
    and writes them a batch of :data:`_CHUNK` rows at a time, so its memory does not grow with
    the table (:meth:`drop` and :meth:`scan` likewise).

    With ``background``, a thread of this process does the saving, in order, while the caller
    goes on (at most :data:`QUEUE_DEPTH` cases wait for it; :meth:`close` saves every one that
    waits): for executors whose cases run in other processes, so that the next case starts while
    the last one is saved. The first error of the thread is raised by the next :meth:`add` or by
    :meth:`close`."""

    def __init__(self, directory: str | Path, part_rows: int | None = None, background: bool = False) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.part_rows = part_rows or PART_ROWS
        self.background = background
        self._writer: _Writer | None = None
        self._pending = 0  # rows in the journal, not yet in a part
        self._journal: IO[str] | None = None
        self._synced = time.monotonic()
        self._added = False  # rows added since the table was written
        if (self.dir / JOURNAL_FILE).exists() or _parts(self.dir):
            self.compact()
        elif (self.dir / RESULTS_FILE).exists():
            _check_table(self.dir / RESULTS_FILE, "results table")

    def frame(self) -> pd.DataFrame:
        """Every row of the directory (what :func:`load` gives)."""
        self._wait()
        self._flush_journal()
        return load(self.dir) if has_results(self.dir) else _empty()

    def _wait(self) -> None:
        if self._writer is not None:
            self._writer.queue.join()

    def scan(self, columns: Sequence[str]) -> Iterator[pd.DataFrame]:
        """Every row of the directory, in these columns only (typed; missing from an older table:
        empty), in batches of at most :data:`_CHUNK` rows (what :func:`scan` gives)."""
        self._wait()
        self._flush_journal()
        return scan(self.dir, columns)

    def drop(self, case_ids: Iterable[str] | np.ndarray) -> None:
        """Forget the rows of these cases (ids, or their :func:`ids64`; e.g. to run failed ones
        again): the table is written again without them, a batch at a time (before a run adds
        rows; the time grows with the table, the memory does not)."""
        drop = case_ids if isinstance(case_ids, np.ndarray) else ids64(case_ids)
        if drop.size:
            self._rewrite(np.unique(drop.astype(np.uint64)))

    def add(self, row: dict[str, Any], run: Run | None) -> None:
        """Save the run log (if any), then journal the row: a crash in between only redoes this
        case (with ``background``: queue them for the thread that does so)."""
        if not self.background:
            self._save(row, run)
            return
        if self._writer is None:
            self._writer = _Writer(self._save)
        self._raise()
        self._writer.queue.put((row, run))

    def _raise(self) -> None:
        """Raise the writer thread's error, once."""
        if self._writer is not None and self._writer.error is not None and not self._writer.raised:
            self._writer.raised = True
            raise self._writer.error

    def _stop(self) -> BaseException | None:
        """Let the writer thread save what waits, and end; its error not raised yet, if any."""
        writer, self._writer = self._writer, None
        if writer is None:
            return None
        writer.queue.put(None)
        writer.join()
        return writer.error if not writer.raised else None

    def _save(self, row: dict[str, Any], run: Run | None) -> None:
        if run is not None:
            run.save(Path("runs") / run_folder_name(row), root=self.dir)
        if self._journal is None:
            self._journal = open_append(JOURNAL_FILE, self.dir)
        self._journal.write(json.dumps(row, default=_plain) + "\n")
        self._journal.flush()
        now = time.monotonic()
        if now - self._synced > SYNC_EVERY:
            os.fsync(self._journal.fileno())
            self._synced = now
        self._added = True
        self._pending += 1
        if self._pending >= self.part_rows:
            self._write_part()

    def _flush_journal(self) -> None:
        if self._journal is not None:
            self._journal.flush()

    def _close_journal(self) -> None:
        if self._journal is not None:
            with contextlib.suppress(OSError):
                os.fsync(self._journal.fileno())
            self._journal.close()
            self._journal = None

    def _write_part(self) -> None:
        """The journal's rows (read back: the journal holds exactly the rows since the last part,
        or since the store compacted it) as the next part; then the journal starts again."""
        self._close_journal()
        frames = _journal(self.dir / JOURNAL_FILE)
        df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0] if frames else _empty()
        parts = _parts(self.dir)
        number = int(parts[-1].stem.removeprefix("part-")) + 1 if parts else 0
        make_dirs(PARTS_DIR, self.dir)
        path = self.dir / PARTS_DIR / f"part-{number:06d}.parquet"
        _atomic_write(path, self.dir, lambda p: df.to_parquet(p, index=False), sync=True)
        remove(JOURNAL_FILE, self.dir)  # its rows are in the part (a reader may see both)
        self._pending = 0
        _release_memory()

    def compact(self) -> None:
        """Write the table, the parts and the journal as one table (Parquet and CSV; each row as
        last written), then delete the parts and the journal. The rows are read and written a
        batch at a time: the memory does not grow with the table."""
        self._rewrite(None)

    def _rewrite(self, drop: np.ndarray | None) -> None:
        """:meth:`compact`, less the rows whose :func:`ids64` are in ``drop`` (sorted)."""
        self._close_journal()
        d = self.dir
        plan = _kept(d, drop)
        if plan is None:
            return
        sources, journal, splits = plan

        def batches() -> Iterator[pd.DataFrame]:
            for src, kept in zip(sources, splits, strict=False):
                yield from src.batches(kept)
            for frame, kept in zip(journal, splits[len(sources) :], strict=True):
                yield frame[kept].reset_index(drop=True)

        _write_table(d, batches())
        for part in _parts(d):  # in the table now: a reader that saw a part finds its rows there
            remove(os.path.abspath(part), d)
        with contextlib.suppress(OSError):
            remove(PARTS_DIR, d)
        remove(JOURNAL_FILE, d)
        self._pending = 0
        self._added = False
        _release_memory()

    def close(self) -> None:
        """Save what waits, then compact (:meth:`compact`) what was added: at the end of a run,
        also an interrupted one (a new directory gets its table, empty if no case finished)."""
        error = self._stop()
        try:
            if self._added or not (self.dir / RESULTS_FILE).exists():
                self.compact()  # a new directory without rows gets an empty table
        finally:
            if error is not None:
                raise error

    save = close


class _Writer(threading.Thread):
    """Calls ``save(row, run)`` for each pair put on its queue, in order, until it gets None; after
    an error it saves nothing more and keeps the error."""

    def __init__(self, save: Any) -> None:
        super().__init__(name="redopt-results", daemon=True)
        self.save = save
        self.queue: queue.Queue[tuple[dict[str, Any], Run | None] | None] = queue.Queue(maxsize=QUEUE_DEPTH)
        self.error: BaseException | None = None
        self.raised = False
        self.start()

    def run(self) -> None:
        while True:
            item = self.queue.get()
            try:
                if item is None:
                    return
                if self.error is None:
                    self.save(*item)
            except BaseException as e:  # raised in the caller's thread (ResultsStore.add, close)
                self.error = e
            finally:
                self.queue.task_done()


def _plain(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    return None if x is pd.NA else str(x)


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


def _journal(path: Path) -> list[pd.DataFrame]:
    """The journal's rows as typed frames of at most :data:`_JOURNAL_CHUNK` rows ([] if it is gone)."""
    frames: list[pd.DataFrame] = []
    chunk: list[dict[str, Any]] = []

    def typed() -> None:
        try:
            frame = _typed(pd.DataFrame(chunk))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: not a redopt results journal ({e})") from e
        frames.append(_checked(frame, path))  # before a compaction could write its rows anywhere
        chunk.clear()

    try:
        for row in _journal_lines(path):
            chunk.append(row)
            if len(chunk) >= _JOURNAL_CHUNK:
                typed()
    except FileNotFoundError:  # compacted or moved into a part before we opened it: the rows are elsewhere
        raise _MovedError from None
    if chunk:
        typed()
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
        typed = _typed(df)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{path}: not a redopt results table ({e})") from e
    return _checked(typed, path)


_CASE_ID = r"[0-9a-f]{16}"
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
            ("case_id", _CASE_ID, "16 hexadecimal digits"),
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
    journal = _journal(d / JOURNAL_FILE) if (d / JOURNAL_FILE).exists() else []
    parts = [_table(p, "results part") for p in _parts(d)]
    path = d / RESULTS_FILE
    table = [_table(path, "results table")] if path.exists() else []
    frames = [f for f in table + parts + journal if len(f)]
    if not frames:
        return _empty()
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


class _Stored:
    """A Parquet file of rows (the table or a part), read a batch of at most :data:`_CHUNK` rows at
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
            for batch in f.iter_batches(batch_size=_CHUNK, columns=present, use_pandas_metadata=False):
                n = batch.num_rows
                kept = keep[at : at + n] if keep is not None else None
                at += n
                if kept is not None and not kept.any():
                    continue
                df = batch.to_pandas()
                if kept is not None and not kept.all():
                    df = df[kept].reset_index(drop=True)
                yield _checked(_typed(df) if wanted is None else _columns(df, wanted), self.path)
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


def _check_table(path: Path, what: str) -> None:
    """ConfigError (as :func:`load` gives) unless ``path`` is a readable results table."""
    _Stored(path, what)


def _kept(d: Path, drop: np.ndarray | None) -> tuple[list[_Stored], list[pd.DataFrame], list[np.ndarray]] | None:
    """The files of rows of ``d`` (the table, then the parts; the journal's rows, typed) and, per
    file, which of its rows a rewrite keeps: the newest row of each case, less those whose
    :func:`ids64` are in ``drop``. None: nothing to rewrite (nothing of ``drop`` in the one table
    there is). It holds the rows' ids, 8 bytes a row, while it decides; then a mask, 1 byte a row."""
    sources = ([_Stored(d / RESULTS_FILE, "results table")] if (d / RESULTS_FILE).exists() else []) + [
        _Stored(p, "results part") for p in _parts(d)
    ]
    journal = _journal(d / JOURNAL_FILE) if (d / JOURNAL_FILE).exists() else []
    ids = [src.ids() for src in sources] + [ids64(f["case_id"]) for f in journal]
    lengths = [len(i) for i in ids]
    every = np.concatenate(ids) if ids else np.zeros(0, np.uint64)
    del ids
    keep = _newest(every)  # a row in several files (or twice in one): the newest counts
    if drop is not None and drop.size:
        keep &= ~np.isin(every, drop)
    del every
    if drop is not None and keep.all() and len(sources) == 1 and not journal:
        return None  # nothing to drop from the one table there is
    splits = np.split(keep, np.cumsum(lengths)[:-1]) if lengths else []
    return sources, journal, splits


def _newest(ids: np.ndarray) -> np.ndarray:
    """Where each id is seen for the last time (what ``drop_duplicates(keep="last")`` keeps)."""
    keep = np.zeros(len(ids), bool)
    if len(ids):
        _, first = np.unique(ids[::-1], return_index=True)
        keep[len(ids) - 1 - first] = True
    return keep


def _schema() -> Any:
    import pyarrow as pa

    return pa.Schema.from_pandas(_empty(), preserve_index=False)


def _write_table(d: Path, batches: Iterable[pd.DataFrame]) -> None:
    """Write ``results.parquet`` (synced before it replaces the old one) and then ``results.csv``
    from typed batches of rows, one batch in memory at a time: the files :func:`load`'s table
    written whole gives (a Parquet row group a batch)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = _schema()
    with atomic_path(CSV_FILE, d) as csv_tmp:
        with atomic_path(RESULTS_FILE, d) as tmp:
            with pq.ParquetWriter(tmp, schema) as writer, open(csv_tmp, "w", encoding="utf-8", newline="") as csv:
                _empty().to_csv(csv, index=False)  # the header
                for df in batches:
                    if len(df):
                        writer.write_table(pa.Table.from_pandas(df, schema=schema, preserve_index=False))
                        df.to_csv(csv, index=False, header=False)
            fd = os.open(tmp, os.O_RDONLY)  # on the disk before it replaces the table
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _release_memory() -> None:
    """Give the memory Arrow's pool keeps after a part or a table was written back to the system."""
    with contextlib.suppress(Exception):
        import pyarrow as pa

        pa.default_memory_pool().release_unused()


def scan(directory: str | Path, columns: Sequence[str]) -> Iterator[pd.DataFrame]:
    """The rows of a results directory in these columns only (typed; a column an older table
    lacks: empty), in batches of at most :data:`_CHUNK` rows: a compacted table is read a batch
    at a time, so that what the harness holds does not grow with it (a directory with a journal
    or parts, e.g. of a killed run, is read whole, with :func:`load`)."""
    d = Path(directory)
    if (d / JOURNAL_FILE).exists() or _parts(d):
        yield load(d)[list(columns)]
    elif (d / RESULTS_FILE).exists():
        yield from _Stored(d / RESULTS_FILE, "results table").batches(None, columns)  # each batch checked


def load(directory: str | Path) -> pd.DataFrame:
    """The results table of a benchmark directory (one row per case, typed columns)."""
    d = Path(directory)
    if not has_results(d):
        raise ConfigError(f"{directory}: no {RESULTS_FILE} here; run `redopt bench SUITE --out {directory}` first")
    for _ in range(10):
        try:
            return _read(d)  # each file's rows checked as read (_table, _journal)
        except _MovedError:  # a writer moved rows while we read: read again
            continue
    raise ConfigError(f"{directory}: its results kept changing while they were read; try again")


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
        with os.scandir(inside(runs.name, runs.parent)) as entries:
            for e in entries:
                if e.is_dir(follow_symlinks=False) or e.is_symlink():  # a link: found, then refused
                    self.by_id[e.name.rsplit("-", 1)[-1]] = Path(e.path)
        return self.by_id.get(case_id)


_FOLDERS = _Folders()


def run_folder(directory: str | Path, case_id: str) -> Path:
    """The folder of case ``case_id``'s log in a results directory: ``runs/...-<case_id>/``, or
    ``runs/<case_id>/`` in a directory written before the folders had names (ConfigError if none)."""
    if not _HEX_ID.fullmatch(case_id):
        raise ConfigError(f"case id {case_id[:80]!r}: expected 16 hexadecimal digits (a column of results.csv)")
    runs = inside("runs", directory)
    if (runs / case_id).is_dir():
        return inside(case_id, runs)
    found = None
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        found = _FOLDERS.find(runs, case_id)
    if found is None:
        raise ConfigError(f"{runs}: no run folder of case {case_id!r} (runs/...-{case_id}/)")
    return inside(found.name, runs)


def load_run(directory: str | Path, case_id: str) -> Run:
    """The per-step log of one case of a results directory."""
    return Run.load(run_folder(directory, case_id), root=directory)
