"""Writing a results directory: :class:`ResultsStore` appends each finished case (its run log,
then its row in the journal, a Parquet part every thousand rows) and compacts the table, the parts
and the journal into one Parquet and one CSV table (the layout: ``redopt.bench.results``)."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from ..files import atomic_path, make_dirs, open_append, remove
from ..run import Run
from .results import (
    CSV_FILE,
    JOURNAL_FILE,
    PARTS_DIR,
    RESULTS_FILE,
    StoredTable,
    check_table,
    empty_table,
    has_results,
    ids64,
    journal_frames,
    load,
    part_files,
    scan,
)
from .run_folders import run_folder_name

__all__ = ["ResultsStore", "PART_ROWS", "SYNC_EVERY", "QUEUE_DEPTH", "plain_value", "rows_kept"]

PART_ROWS = 1000
"""Rows of one Parquet part: the journal is moved into a part when it holds this many."""
SYNC_EVERY = 1.0
"""[s] The journal is flushed after every row (a crash of the process loses no finished row) and
synced to the disk at most this often (a crash of the machine loses at most this many seconds)."""
QUEUE_DEPTH = 8
"""Finished cases that may wait for the background writer (``ResultsStore(background=True)``)."""


def _atomic_write(path: Path, root: Path, write: Any, sync: bool = False) -> None:
    with atomic_path(os.path.abspath(path), root) as tmp:
        write(tmp)
        if sync:  # on the disk before it replaces anything: a part stands in for journal lines
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


class ResultsStore:
    """The rows of a results directory, written append-only as cases finish.

    :meth:`add` saves a case's run log, then appends its row to ``results.jsonl`` (flushed at once,
    synced at most every :data:`SYNC_EVERY` seconds); every :data:`PART_ROWS` rows the journal's
    rows become one Parquet part under ``results.parts/`` and the journal starts again. So the cost
    of saving a case does not grow with the table, and the store holds no rows in memory (a part
    is made from the journal's lines). :meth:`close` (and opening a directory that has parts or a
    journal: a resume) compacts the table, the parts and the journal into ``results.parquet`` and
    ``results.csv``, the one step whose cost grows with the table, once per run segment; it reads
    and writes them a batch of :data:`CHUNK` rows at a time, so its memory does not grow with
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
        if (self.dir / JOURNAL_FILE).exists() or part_files(self.dir):
            self.compact()
        elif (self.dir / RESULTS_FILE).exists():
            check_table(self.dir / RESULTS_FILE, "results table")

    @property
    def pending(self) -> int:
        """Rows in the journal, not yet in a part."""
        return self._pending

    def frame(self) -> pd.DataFrame:
        """Every row of the directory (what :func:`load` gives)."""
        self._wait()
        self._flush_journal()
        return load(self.dir) if has_results(self.dir) else empty_table()

    def _wait(self) -> None:
        if self._writer is not None:
            self._writer.queue.join()

    def scan(self, columns: Sequence[str]) -> Iterator[pd.DataFrame]:
        """Every row of the directory, in these columns only (typed; missing from an older table:
        empty), in batches of at most :data:`CHUNK` rows (what :func:`scan` gives)."""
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
        self._journal.write(json.dumps(row, default=plain_value) + "\n")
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
        frames = journal_frames(self.dir / JOURNAL_FILE)
        df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0] if frames else empty_table()
        parts = part_files(self.dir)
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
        plan = rows_kept(d, drop)
        if plan is None:
            return
        sources, journal, splits = plan

        def batches() -> Iterator[pd.DataFrame]:
            for src, kept in zip(sources, splits, strict=False):
                yield from src.batches(kept)
            for frame, kept in zip(journal, splits[len(sources) :], strict=True):
                yield frame[kept].reset_index(drop=True)

        _write_table(d, batches())
        for part in part_files(d):  # in the table now: a reader that saw a part finds its rows there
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


def plain_value(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    return None if x is pd.NA else str(x)


Kept = tuple[list[StoredTable], list[pd.DataFrame], list[np.ndarray]]
"""The files of rows of a directory, the journal's rows, and per file the mask of rows kept."""


def rows_kept(d: Path, drop: np.ndarray | None) -> Kept | None:
    """The files of rows of ``d`` (the table, then the parts; the journal's rows, typed) and, per
    file, which of its rows a rewrite keeps: the newest row of each case, less those whose
    :func:`ids64` are in ``drop``. None: nothing to rewrite (nothing of ``drop`` in the one table
    there is). It holds the rows' ids, 8 bytes a row, while it decides; then a mask, 1 byte a row."""
    sources = ([StoredTable(d / RESULTS_FILE, "results table")] if (d / RESULTS_FILE).exists() else []) + [
        StoredTable(p, "results part") for p in part_files(d)
    ]
    journal = journal_frames(d / JOURNAL_FILE) if (d / JOURNAL_FILE).exists() else []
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

    return pa.Schema.from_pandas(empty_table(), preserve_index=False)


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
                empty_table().to_csv(csv, index=False)  # the header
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
