"""``run_suite``: expand a suite, skip what is done, run the rest on an executor, save as it goes."""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

from .executors import execute
from .provenance import provenance
from .results import ResultsStore
from .suite import Suite, load_suite

__all__ = ["run_suite"]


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
) -> pd.DataFrame:
    """Run every case of ``suite`` into the results directory ``out``; return the results table.

    Without ``resume`` an existing results table in ``out`` is an error (nothing is overwritten);
    with it, cases already in the table are skipped (``retry_failed`` runs the failed ones again).
    """
    from ..errors import ConfigError

    s = suite if isinstance(suite, Suite) else load_suite(suite)
    out = Path(out)
    if (out / "results.parquet").exists() and not resume:
        raise ConfigError(f"{out}: already holds results; pass --resume to continue them or choose another --out")
    store = ResultsStore(out)
    cases = s.cases(only)
    if retry_failed:
        store.drop({str(r["case_id"]) for r in store.rows if r["status"] != "ok"})
    done = store.done_ids()
    todo = [c for c in cases if c.case_id not in done]
    (out / "provenance.json").write_text(json.dumps(provenance(s.source, s.source_hash), indent=2) + "\n")
    if Path(s.source).exists() and Path(s.source).resolve() != (out / "suite.toml").resolve():
        shutil.copyfile(s.source, out / "suite.toml")
    bar = _bar(len(cases), len(cases) - len(todo), s.name) if progress else None
    failures = [0]
    t0 = time.perf_counter()

    def on_result(case: dict[str, Any], row: dict[str, Any], run: Any) -> None:
        store.add(row, run)
        if row["status"] != "ok":
            failures[0] += 1
        if bar is not None:
            bar.set_postfix_str(f"failed={failures[0]}")
            bar.update(1)

    try:
        execute([c.to_dict() for c in todo], on_result, executor, workers, scheduler)
    finally:
        if bar is not None:
            bar.close()
    if progress:
        print(
            f"{len(todo)} case(s) run in {time.perf_counter() - t0:.1f} s, {failures[0]} failed; "
            f"{len(cases) - len(todo)} already done; results in {out}",
            file=sys.stderr,
        )
    frame = store.frame()
    ids = {c.case_id for c in cases}
    return frame[frame["case_id"].isin(ids)].reset_index(drop=True)


def _bar(total: int, initial: int, name: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=name, unit="case", file=sys.stderr, dynamic_ncols=True)
