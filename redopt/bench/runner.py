"""``run_suite``: expand a suite, skip what is done, warm up, run the rest on an executor, save as
it goes. The results directory is locked for the whole run (one writer).

What the harness holds does not grow with the number of cases beyond a few bytes a case: the
suite is expanded lazily (``Suite.expand``: a case is made when it is read), the plan is arrays of
positions and 64-bit case ids (12 bytes a case), the stored rows are read a batch at a time
for their ids, keys and status (``ResultsStore.scan``), and the table is compacted a batch at a
time. Only the table ``run_suite`` returns holds every row."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import registry
from ..compiled import note_sink, notes_to
from ..errors import ConfigError, ResultsLostError
from ..files import atomic_path, inside, remove, write_text
from .case import Job, id64
from .executors import Executor, Picked, run_on, usable_cores, warm_positions
from .executors import executor as make_executor
from .lock import locked
from .outdir import check_out_dir, start_over
from .progress import Ticker
from .progress import bar as progress_bar
from .provenance import load_average, provenance, read_segments
from .results import has_results, ids64, scan
from .store import ResultsStore
from .suite import Suite, SuiteCases, matches
from .suite_file import load_suite

__all__ = ["run_suite", "check_out"]


def check_out(out: Path) -> None:
    """ConfigError unless ``out`` is (or can become) a writable directory; creates it."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=inside(".", out), prefix=".probe.", suffix=".tmp")  # a new name
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError(f"--out {out}: cannot write there ({e.strerror or e})") from e


def run_suite(
    suite: Suite | str | Path,
    out: str | Path,
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    only: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    force: bool = False,
    messages: bool | None = None,
) -> pd.DataFrame:
    """Run every case of ``suite`` into the results directory ``out``; return the results table.

    ``out`` must be new or empty. With ``resume``, cases already in its table are skipped
    (``retry_failed`` runs the failed ones again), cases whose resolver code, defaults or redopt
    version changed are run again (the stale rows dropped), and a directory of another suite is
    refused. With ``force``, what redopt wrote there (results, run folders, report, figures) is
    deleted first, and a directory that holds anything else is refused. ``progress``: show
    progress bars; ``messages`` (default: as ``progress``): print what is rerun, what is deleted
    and the closing line on stderr.
    """
    s = suite if isinstance(suite, Suite) else load_suite(suite)
    ex = make_executor(executor, workers, scheduler)
    out = Path(out)
    talk = progress if messages is None else messages
    cases = s.expand()
    chosen = select(cases, only)
    doomed = check_out_dir(out, resume, force)
    resumed = resume and has_results(out)
    _check_runtime_resolvers(cases.resolvers(chosen.index), ex)
    ex.probe()
    check_out(out)
    with locked(out):
        if doomed:
            start_over(out, talk)  # checked again, under the lock
        if resumed:
            check_same_suite(out, s)
        # cases that run in other processes: saved by a thread of this one while the next case runs
        store = ResultsStore(out, background=not ex.in_process)
        with registry.using(*s.classes):  # the suite's own resolver classes (suite_from_dict(resolvers=...))
            return _run_locked(s, out, store, cases, chosen, ex, retry_failed, progress, talk)


def _run_locked(
    s: Suite,
    out: Path,
    store: ResultsStore,
    cases: SuiteCases,
    chosen: Chosen,
    ex: Executor,
    retry_failed: bool,
    progress: bool,
    talk: bool,
) -> pd.DataFrame:
    held = ledger(out, cases, chosen)
    stale = held.stale_ids(skip_failed=retry_failed)  # with retry_failed, a failed row goes as failed
    why = held.why(skip_failed=retry_failed)
    dropped = np.union1d(held.failed, stale) if retry_failed else stale
    if dropped.size:
        store.drop(dropped)
    done = np.setdiff1d(held.done, dropped)
    del held
    todo = chosen.index[~np.isin(chosen.ids, done)]  # positions in the suite's cases
    del done
    segment = provenance(s.source, s.source_hash) | {
        "suite_name": s.name,
        "reference": s.reference,
        "executor": ex.name,
        "workers": ex.workers,
        "scheduler": ex.scheduler,
        "timing": ex.timing,
        "usable_cores": len(usable_cores()),
        "load_start": load_average(),
        "cases": len(todo),
        "rerun_stale": int(stale.size),
        "rerun_reason": why if stale.size else "",
    }
    _write_provenance(out, read_segments(out) + [segment])
    home = _identity(out)
    if Path(s.source).is_file() and Path(s.source).resolve() != inside("suite.toml", out).resolve():
        with atomic_path("suite.toml", out) as tmp:
            shutil.copyfile(s.source, tmp)
    if talk and stale.size:
        print(f"rerunning {stale.size} case(s) whose {why} changed", file=sys.stderr)
    planned = Picked(cases, todo)  # made as they are read: the plan is not held
    warm = warm_positions(planned)
    warm_bar = (
        progress_bar(len(warm), 0, f"{s.name}: warm-up (building and compiling)", estimate=False)
        if progress and planned
        else None
    )
    ticker = Ticker(warm_bar, note_sink()) if warm_bar is not None else None
    total = len(chosen.index)
    bar = None
    failures = [0]
    t0 = time.perf_counter()

    def on_warm() -> None:
        if warm_bar is not None and ticker is not None:
            warm_bar.update(1)
            ticker.done()

    def on_result(job: Job, row: dict[str, Any], run: Any) -> None:
        nonlocal bar
        _check_still_there(out, home)
        if warm_bar is not None and ticker is not None and bar is None:
            ticker.stop()
            warm_bar.close()
        if progress and bar is None:
            bar = progress_bar(total, total - len(todo), f"{s.name}: timed runs")
        store.add(row, run)
        if row["status"] != "ok":
            failures[0] += 1
        if bar is not None:
            bar.set_postfix_str(f"failed={failures[0]}", refresh=False)  # drawn by update, at most 10 times a second
            bar.update(1)

    try:
        with notes_to(ticker.sink) if ticker is not None else contextlib.nullcontext():
            ex.scratch = inside(".dask-scratch", out)  # where a local Dask cluster may write
            run_on(ex, planned, on_result, on_warm, warm)
    finally:
        if ticker is not None:
            ticker.stop()
        for b in (warm_bar, bar):
            if b is not None:
                b.close()
        try:
            store.close()
        except OSError:
            _check_still_there(out, home)  # the folder went: say so, not what failed to be written
            raise
        _check_still_there(out, home)
        segment["load_end"] = load_average()
        segment["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        _write_provenance(out, read_segments(out)[:-1] + [segment])
        with contextlib.suppress(OSError):
            remove(".dask-scratch", out)
    if talk:
        print(
            f"{len(todo)} case(s) run in {time.perf_counter() - t0:.1f} s, {failures[0]} failed; "
            f"{total - len(todo)} already done; results in {out}",
            file=sys.stderr,
        )
    frame = store.frame()
    keep = np.isin(ids64(frame["case_id"]), chosen.ids)
    return frame if keep.all() else frame[keep].reset_index(drop=True)  # no copy of a whole table


def _identity(out: Path) -> tuple[int, int]:
    st = os.stat(out)
    return st.st_dev, st.st_ino


def _check_still_there(out: Path, home: tuple[int, int]) -> None:
    """ResultsLostError if ``out`` was deleted or replaced while the suite ran: the results went
    into a folder no longer reachable by its name."""
    try:
        same = _identity(out) == home
    except OSError:
        same = False
    if not same:
        raise ResultsLostError(
            f"{out}: the results directory was deleted or replaced while the suite ran; the results written "
            "into it are lost (run the suite again, into a folder nothing else touches)"
        )


def _write_provenance(out: Path, segments: list[dict[str, Any]]) -> None:
    write_text("provenance.json", json.dumps(segments, indent=2, default=str) + "\n", out)


def check_same_suite(out: Path, s: Suite) -> None:
    names = {seg.get("suite_name") or Path(str(seg.get("suite", ""))).stem for seg in read_segments(out)}
    names.discard("")
    others = sorted(n for n in names if n != s.name)
    if others:
        raise ConfigError(
            f"{out}: holds results of suite {others[0]!r}, not of {s.name!r}; "
            "--resume continues the same suite only: choose another --out"
        )


def _check_runtime_resolvers(resolvers: set[str], ex: Executor) -> None:
    if ex.in_process:
        return
    from importlib import metadata

    from ..registry import ENTRY_POINT_GROUP

    installed = {ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    local = sorted(resolvers - installed)
    if local:
        raise ConfigError(
            f"resolver(s) {', '.join(local)}: known to this process only (redopt.registry.register, or a suite's "
            f"resolvers=[...]), so the {ex.name} executor's workers cannot build them: use executor='inline', "
            "or install them as a plug-in (entry point group redopt.resolvers, docs/resolvers.md)"
        )


@dataclass(frozen=True)
class Chosen:
    """The cases a run is asked for (all, or those of ``--only``): their positions in the suite's
    cases (``Suite.expand``; 32-bit) and their 64-bit ids (``redopt.bench.case.id64``), 12 bytes
    a case, in the suite's order."""

    index: np.ndarray
    ids: np.ndarray


def select(cases: SuiteCases, only: str | None) -> Chosen:
    """The cases of ``only`` (None: every case), each made once, for its id; ConfigError if
    ``only`` matches none."""
    ids = np.empty(len(cases), np.uint64)
    keep = np.ones(len(cases), bool)
    for i, c in enumerate(cases):
        cid = c.case_id
        ids[i] = id64(cid)
        if only and not matches(c, only, cid):
            keep[i] = False
    if only and not keep.any():
        raise ConfigError(f"--only {only!r}: matched 0 of {len(cases)} cases")
    dtype = np.int32 if len(cases) < 2**31 else np.int64  # 4 bytes a case for any real sweep
    index = np.flatnonzero(keep).astype(dtype) if only else np.arange(len(cases), dtype=dtype)
    return Chosen(index, ids[keep] if only else ids)


LEDGER_COLUMNS = ("case_id", "case_key", "status")
"""The columns of the stored rows that decide what a run skips, reruns or drops."""
_WHY_COLUMNS = ("case_id", "fingerprint", "effective_params", "redopt_version")


@dataclass
class Ledger:
    """What a results directory holds against the cases a run is asked for, in 64-bit ids: every
    stored row (``done``, sorted), the failed ones (``failed``, sorted), and the stale ones: rows
    asked for again by a case of another id (its code, defaults, version or scenario changed), in
    the table's order, with the position (in ``Chosen``) of the case that asks for each, whether
    the row failed, and what changed (``reasons[code]``)."""

    done: np.ndarray
    failed: np.ndarray
    stale: np.ndarray
    stale_at: np.ndarray
    stale_failed: np.ndarray
    stale_why: np.ndarray
    reasons: list[str]

    def reason(self, k: int) -> str:
        """What changed for stale row ``k``."""
        code = int(self.stale_why[k])
        return self.reasons[code] if code >= 0 else "configuration"

    def stale_ids(self, skip_failed: bool = False) -> np.ndarray:
        """The stale rows' ids (sorted; ``skip_failed``: not those of failed rows)."""
        return np.unique(self.stale[~self.stale_failed] if skip_failed else self.stale)

    def why(self, skip_failed: bool = False) -> str:
        """What changed, with how many rows each (e.g. ``"pinv code (3)"``)."""
        codes = self.stale_why[~self.stale_failed] if skip_failed else self.stale_why
        counts = Counter(self.reasons[int(k)] for k in codes if k >= 0)
        return ", ".join(f"{k} ({v})" for k, v in sorted(counts.items())) or "configuration"


def ledger(directory: Path, cases: SuiteCases, chosen: Chosen) -> Ledger:
    """The :class:`Ledger` of the rows stored in ``directory`` (none: an empty one) against the
    ``chosen`` cases. The rows are read a batch at a time, in :data:`LEDGER_COLUMNS`; their
    fingerprint, parameters and version (to say why a row is stale) for the stale rows only."""
    done: list[np.ndarray] = []
    failed: list[np.ndarray] = []
    stale: list[np.ndarray] = []
    stale_at: list[np.ndarray] = []
    stale_failed: list[np.ndarray] = []
    wanted: tuple[np.ndarray, np.ndarray] | None = None  # the chosen cases' keys, sorted, and their positions
    for df in scan(directory, LEDGER_COLUMNS) if has_results(directory) else ():
        if df.empty:
            continue
        rid = ids64(df["case_id"])
        bad = df["status"].ne("ok").fillna(True).to_numpy(bool)
        done.append(rid)
        failed.append(rid[bad])
        if wanted is None:  # made once, and only for a directory that holds rows
            keys = np.fromiter((id64(cases[int(i)].case_key) for i in chosen.index), np.uint64, len(chosen.index))
            order = np.argsort(keys, kind="stable")
            wanted = keys[order], order
        sorted_keys, order = wanted
        has_key = df["case_key"].notna().to_numpy(bool)
        rkey = np.zeros(len(df), np.uint64)
        rkey[has_key] = ids64(df["case_key"][has_key])
        pos, found = _lookup(sorted_keys, rkey)
        at = order[pos]  # the chosen case of the row's key, where there is one
        is_stale = has_key & found & (chosen.ids[at] != rid)
        stale.append(rid[is_stale])
        stale_at.append(at[is_stale])
        stale_failed.append(bad[is_stale])
    held = Ledger(
        done=np.unique(_concat(done, np.uint64)),
        failed=np.unique(_concat(failed, np.uint64)),
        stale=_concat(stale, np.uint64),
        stale_at=_concat(stale_at, np.int64),
        stale_failed=_concat(stale_failed, bool),
        stale_why=np.zeros(0, np.int16),
        reasons=[],
    )
    _explain(held, directory, cases, chosen)
    return held


def _lookup(sorted_values: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per value, its position in ``sorted_values`` (non-empty) and whether it is there."""
    pos = np.minimum(np.searchsorted(sorted_values, values), len(sorted_values) - 1)
    return pos, sorted_values[pos] == values


def _concat(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)


def _explain(held: Ledger, directory: Path, cases: SuiteCases, chosen: Chosen) -> None:
    """Fill ``held.stale_why``: per stale row, what changed (the resolver's code, its defaults,
    redopt's version, or the scenario), from the row's record and the case that asks for it (-1:
    the row was not found)."""
    held.stale_why = np.full(len(held.stale), -1, np.int16)
    if not held.stale.size:
        return
    order = np.argsort(held.stale, kind="stable")
    sorted_stale = held.stale[order]
    reasons: dict[str, int] = {}
    for df in scan(directory, _WHY_COLUMNS):
        rid = ids64(df["case_id"])
        pos, found = _lookup(sorted_stale, rid)
        rows = np.flatnonzero(found)
        records = df.iloc[rows].astype(object).where(df.iloc[rows].notna(), None).to_dict("records")
        for row, r in zip(rows, records, strict=True):
            k = int(order[pos[row]])
            c = cases[int(chosen.index[held.stale_at[k]])]
            if r.get("fingerprint") != c.fingerprint:
                reason = f"{c.resolver} code"
            elif r.get("effective_params") != json.dumps(c.effective, sort_keys=True):
                reason = f"{c.resolver} parameters (defaults)"
            elif r.get("redopt_version") != c.version:
                reason = "redopt version"
            else:
                reason = "scenario or perturbation"
            held.stale_why[k] = reasons.setdefault(reason, len(reasons))
    held.reasons = list(reasons)
