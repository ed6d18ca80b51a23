"""Executors run a suite's cases and hand each finished one (row, run log) to a callback as it
completes: ``process`` (default), ``serial``, ``inline`` and ``dask``, one module each behind
:class:`~redopt.bench.executors.base.Executor`, named in :data:`EXECUTORS`. The runner and the
report ask the executor (its workers, its timing, whether it runs in this process), never its name.

Worker processes use one BLAS thread each. The same case gives the same numbers on every executor
(timing columns aside). A worker process's notes on compiling (``redopt.compiled.note``) are sent
to the client, which passes them on to its own (``redopt.compiled.notes_to``): printed above the
progress bars, or dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...errors import UnknownNameError
from ..case import Case
from .base import Executor, Picked, Result, Tick, default_workers, usable_cores, warm_positions
from .dask import Dask
from .inline import Inline
from .processes import Processes, Serial

__all__ = [
    "EXECUTORS",
    "Executor",
    "timing_sentence",
    "execute",
    "executor",
    "check_executor",
    "default_workers",
    "usable_cores",
    "warm_positions",
    "Picked",
    "run_on",
]

EXECUTORS: dict[str, type[Executor]] = {cls.name: cls for cls in (Processes, Serial, Inline, Dask)}
"""Every executor by name (the first is the default)."""


def timing_sentence(mode: str) -> str:
    """How the timing mode ``mode`` (a row's ``timing``) takes step times, as its executor declares
    it (``mode`` itself for a mode no executor declares, e.g. of an older redopt)."""
    for cls in EXECUTORS.values():
        if mode in cls.timings:
            return cls.timings[mode]
    return mode


def _class(name: str) -> type[Executor]:
    if name not in EXECUTORS:
        raise UnknownNameError(f"--executor: unknown executor {name!r}; valid: {', '.join(EXECUTORS)}")
    return EXECUTORS[name]


def check_executor(name: str, workers: int | None, scheduler: str | None) -> None:
    """Refuse (before anything runs or is written) an executor setting that cannot work: an unknown
    executor (UnknownNameError), a number of workers out of range (ValueRangeError), a scheduler
    that does not fit (ConfigError)."""
    _class(name).check(workers, scheduler)


def executor(
    name: str, workers: int | None = None, scheduler: str | None = None, scratch: Path | None = None
) -> Executor:
    """The executor ``name`` with its settings, checked (as :func:`check_executor`).
    ``scratch``: where a local Dask cluster may write."""
    return _class(name)(workers, scheduler, scratch)


def execute(
    cases: Sequence[Case],
    on_result: Result,
    name: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    scratch: Path | None = None,
    on_warm: Tick | None = None,
    warm: np.ndarray | None = None,
) -> None:
    """Warm up, then run ``cases`` (a sequence read in order, so that it may make them as they are
    read) on executor ``name`` and call ``on_result(job, row, run)`` for each as it finishes;
    ``on_warm()`` after each warm-up task. ``warm``: the positions of the cases to warm up
    (:func:`warm_positions`, if the caller has them already)."""
    run_on(executor(name, workers, scheduler, scratch), cases, on_result, on_warm, warm)


def run_on(
    ex: Executor, cases: Sequence[Case], on_result: Result, on_warm: Tick | None = None, warm: np.ndarray | None = None
) -> None:
    """:func:`execute` on an executor already made."""
    if not cases:
        return
    ex.run(Picked(cases, warm_positions(cases) if warm is None else warm), cases, on_result, on_warm)
