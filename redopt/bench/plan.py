"""What ``run_suite`` would do, without doing it (``redopt bench --dry-run``): every case with
``run`` or ``skip`` and why, and what ``force`` would delete. Nothing is written."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .case import Case
from .outdir import check_out_dir, described
from .results import has_results
from .runner import check_same_suite, ledger, select
from .suite import Suite
from .suite_file import load_suite

__all__ = ["plan_suite", "SuitePlan", "PlannedCase"]


@dataclass(frozen=True)
class PlannedCase:
    """A case of a plan and what the run would do with it: ``action`` "run" or "skip", and why:
    ``"new"``, ``"stale: gradient code"`` (stored under another id: code, defaults, version or
    scenario changed), ``"failed before"`` (run again: ``retry_failed``), ``"done"``, ``"failed"``
    (skipped: stored as failed)."""

    case: Case
    action: str
    why: str


@dataclass(frozen=True)
class SuitePlan:
    """What ``run_suite`` would do (``plan_suite``): every case with its action, and what ``force``
    would delete."""

    suite: Suite
    out: Path
    cases: tuple[PlannedCase, ...]
    deleted: tuple[Path, ...] = ()

    def count(self, action: str) -> int:
        return sum(1 for c in self.cases if c.action == action)

    def summary(self) -> str:
        """One line: how many cases would run, how many are skipped and why."""
        why = Counter(c.why.split(":")[0] for c in self.cases)
        parts = [f"{why[k]} {k}" for k in ("new", "stale", "failed before", "done", "failed") if why[k]]
        deleted = f"; --force would delete {described(self.out, list(self.deleted))}" if self.deleted else ""
        return (
            f"{self.suite.name}: would run {self.count('run')} of {len(self.cases)} case(s) into {self.out} "
            f"({', '.join(parts) or 'no cases'}){deleted}; nothing written (--dry-run)"
        )


def plan_suite(
    suite: Suite | str | Path,
    out: str | Path,
    resume: bool = False,
    only: str | None = None,
    retry_failed: bool = False,
    force: bool = False,
) -> SuitePlan:
    """What ``run_suite`` with these arguments would run and skip, without writing anything; the
    same ConfigError as ``run_suite`` where it would refuse ``out``. It decides as ``run_suite``
    does (``redopt.bench.runner.ledger``), and lists every case."""
    s = suite if isinstance(suite, Suite) else load_suite(suite)
    out = Path(out)
    cases = s.expand()
    chosen = select(cases, only)
    doomed = check_out_dir(out, resume, force)
    if resume and has_results(out):
        check_same_suite(out, s)
        held = ledger(out, cases, chosen)
        failed = np.isin(chosen.ids, held.failed)
        done = np.isin(chosen.ids, held.done)
        stale = {int(at): held.reason(k) for k, at in enumerate(held.stale_at)}  # the newest row of a key counts
    else:
        failed = done = np.zeros(len(chosen.index), bool)
        stale = {}
    planned = []
    for j, i in enumerate(chosen.index):
        c = cases[int(i)]
        if failed[j]:
            planned.append(PlannedCase(c, "run", "failed before") if retry_failed else PlannedCase(c, "skip", "failed"))
        elif done[j]:
            planned.append(PlannedCase(c, "skip", "done"))
        elif j in stale:
            planned.append(PlannedCase(c, "run", f"stale: {stale[j]}"))
        else:
            planned.append(PlannedCase(c, "run", "new"))
    return SuitePlan(s, out, tuple(planned), tuple(doomed))
