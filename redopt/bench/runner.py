"""``run_suite``: expand a suite, skip what is done, warm up, run the rest on an executor, save as
it goes. The results directory is locked for the whole run (one writer)."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, overload

import pandas as pd

from .. import registry
from ..errors import ConfigError
from .executors import (
    check_executor,
    default_workers,
    execute,
    probe_scheduler,
    timing_mode,
    usable_cores,
    warm_cases,
)
from .lock import locked
from .outdir import check_out_dir, start_over
from .provenance import load_average, provenance, read_segments
from .results import ResultsStore, has_results
from .suite import Case, Suite, load_suite

__all__ = ["run_suite", "check_out"]


def check_out(out: Path) -> None:
    """ConfigError unless ``out`` is (or can become) a writable directory; creates it."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe.{os.getpid()}"
        probe.write_text("")
        probe.unlink()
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
    check_executor(executor, workers, scheduler)
    out = Path(out)
    talk = progress if messages is None else messages
    cases = s.cases(only)
    if only and not cases:
        raise ConfigError(f"--only {only!r}: matched 0 of {len(s.cases())} cases")
    doomed = check_out_dir(out, resume, force)
    resumed = resume and has_results(out)
    _check_runtime_resolvers(cases, executor)
    if executor == "dask" and scheduler:
        probe_scheduler(scheduler)
    check_out(out)
    with locked(out):
        if doomed:
            start_over(out, talk)  # checked again, under the lock
        if resumed:
            _check_same_suite(out, s)
        # cases that run in other processes: saved by a thread of this one while the next case runs
        store = ResultsStore(out, background=executor != "inline")
        with registry.using(*s.classes):  # the suite's own resolver classes (suite_from_dict(resolvers=...))
            return _run_locked(s, out, store, cases, executor, workers, scheduler, retry_failed, progress, talk)


def _run_locked(
    s: Suite,
    out: Path,
    store: ResultsStore,
    cases: list[Case],
    executor: str,
    workers: int | None,
    scheduler: str | None,
    retry_failed: bool,
    progress: bool,
    talk: bool,
) -> pd.DataFrame:
    if retry_failed:
        table = store.frame()
        store.drop(set(table.loc[table["status"] != "ok", "case_id"]))
    table = store.frame()
    stale = _stale(table, cases)
    why = _why(table, stale, cases)
    if stale:
        store.drop(set(stale))
    done = store.done_ids()
    del table
    ids = [c.case_id for c in cases]  # each id is a hash: made once
    todo = [c for c, cid in zip(cases, ids, strict=True) if cid not in done]
    del done
    n = 1 if executor in ("serial", "inline") else (workers or default_workers())
    segment = provenance(s.source, s.source_hash) | {
        "suite_name": s.name,
        "reference": s.reference,
        "executor": executor,
        "workers": n,
        "scheduler": scheduler,
        "timing": timing_mode(executor, n),
        "usable_cores": len(usable_cores()),
        "load_start": load_average(),
        "cases": len(todo),
        "rerun_stale": len(stale),
        "rerun_reason": why if stale else "",
    }
    _write_provenance(out, read_segments(out) + [segment])
    if Path(s.source).is_file() and Path(s.source).resolve() != (out / "suite.toml").resolve():
        shutil.copyfile(s.source, out / "suite.toml")
    if talk and stale:
        print(f"rerunning {len(stale)} case(s) whose {why} changed", file=sys.stderr)
    dicts = _CaseDicts(todo)
    warm_bar = (
        _bar(len(warm_cases(dicts)), 0, f"{s.name}: warm-up (building and compiling)") if progress and dicts else None
    )
    bar = None
    failures = [0]
    t0 = time.perf_counter()

    def on_warm() -> None:
        if warm_bar is not None:
            warm_bar.update(1)

    def on_result(case: dict[str, Any], row: dict[str, Any], run: Any) -> None:
        nonlocal bar
        if warm_bar is not None and bar is None:
            warm_bar.close()
        if progress and bar is None:
            bar = _bar(len(cases), len(cases) - len(todo), f"{s.name}: timed runs")
        store.add(row, run)
        if row["status"] != "ok":
            failures[0] += 1
        if bar is not None:
            bar.set_postfix_str(f"failed={failures[0]}", refresh=False)  # drawn by update, at most 10 times a second
            bar.update(1)

    try:
        execute(dicts, on_result, executor, workers, scheduler, out / ".dask-scratch", on_warm)
    finally:
        for b in (warm_bar, bar):
            if b is not None:
                b.close()
        store.close()
        segment["load_end"] = load_average()
        segment["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        _write_provenance(out, read_segments(out)[:-1] + [segment])
        shutil.rmtree(out / ".dask-scratch", ignore_errors=True)
    if talk:
        print(
            f"{len(todo)} case(s) run in {time.perf_counter() - t0:.1f} s, {failures[0]} failed; "
            f"{len(cases) - len(todo)} already done; results in {out}",
            file=sys.stderr,
        )
    frame = store.frame()
    return frame[frame["case_id"].isin(ids)].reset_index(drop=True)


def _write_provenance(out: Path, segments: list[dict[str, Any]]) -> None:
    tmp = out / f".provenance.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(segments, indent=2, default=str) + "\n")
    os.replace(tmp, out / "provenance.json")


def _check_same_suite(out: Path, s: Suite) -> None:
    names = {seg.get("suite_name") or Path(str(seg.get("suite", ""))).stem for seg in read_segments(out)}
    names.discard("")
    others = sorted(n for n in names if n != s.name)
    if others:
        raise ConfigError(
            f"{out}: holds results of suite {others[0]!r}, not of {s.name!r}; "
            "--resume continues the same suite only: choose another --out"
        )


def _check_runtime_resolvers(cases: list[Case], executor: str) -> None:
    if executor == "inline":
        return
    from importlib import metadata

    from ..registry import ENTRY_POINT_GROUP

    installed = {ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    local = sorted({c.resolver for c in cases} - installed)
    if local:
        raise ConfigError(
            f"resolver(s) {', '.join(local)}: known to this process only (redopt.registry.register, or a suite's "
            f"resolvers=[...]), so the {executor} executor's workers cannot build them: use executor='inline', "
            "or install them as a plug-in (entry point group redopt.resolvers, docs/resolvers.md)"
        )


class _CaseDicts(Sequence[dict[str, Any]]):
    """The cases as ``Case.to_dict()``s, made as they are read: the executors get every case
    without a second copy of the plan in memory."""

    def __init__(self, cases: list[Case]) -> None:
        self.cases = cases

    def __len__(self) -> int:
        return len(self.cases)

    @overload
    def __getitem__(self, i: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, i: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, i: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(i, slice):
            return [c.to_dict() for c in self.cases[i]]
        return self.cases[i].to_dict()

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (c.to_dict() for c in self.cases)


def _records(table: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Rows of ``table`` by case id, missing values as None."""
    records = table.astype(object).where(table.notna(), None).to_dict("records")
    return {str(r["case_id"]): r for r in records}


def _stale(table: pd.DataFrame, cases: list[Case]) -> list[str]:
    """Ids of stored rows (a results table) asked for again by ``cases`` under another id (code,
    defaults, version or scenario changed)."""
    if table.empty:
        return []
    wanted = {c.case_key: c.case_id for c in cases}
    keys = table["case_key"].astype(object)
    wanted_id = keys.map(lambda k: wanted.get(k) if isinstance(k, str) else None)
    stale = wanted_id.notna() & (wanted_id != table["case_id"].astype(object))
    return [str(cid) for cid in table.loc[stale, "case_id"]]


def _reasons(table: pd.DataFrame, stale: list[str], cases: list[Case]) -> dict[str, str]:
    """Per stale row of ``table`` (by case id), what changed: the resolver's code, its defaults,
    redopt's version, or the scenario."""
    by_key = {c.case_key: c for c in cases}
    rows = _records(table[table["case_id"].isin(stale)]) if stale else {}
    reasons: dict[str, str] = {}
    for cid in stale:
        r = rows.get(cid)
        if r is None:
            continue
        c = by_key.get(r["case_key"])
        if c is None:
            continue
        if r.get("fingerprint") != c.fingerprint:
            reasons[cid] = f"{c.resolver} code"
        elif r.get("effective_params") != json.dumps(c.effective, sort_keys=True):
            reasons[cid] = f"{c.resolver} parameters (defaults)"
        elif r.get("redopt_version") != c.version:
            reasons[cid] = "redopt version"
        else:
            reasons[cid] = "scenario or perturbation"
    return reasons


def _why(table: pd.DataFrame, stale: list[str], cases: list[Case]) -> str:
    """Why the ``stale`` rows of ``table`` are stale: what changed, with how many rows each."""
    reasons = Counter(_reasons(table, stale, cases).values())
    return ", ".join(f"{k} ({v})" for k, v in sorted(reasons.items())) or "configuration"


def _bar(total: int, initial: int, name: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=name, unit="case", file=sys.stderr, dynamic_ncols=True)
