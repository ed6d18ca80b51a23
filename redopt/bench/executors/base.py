"""What every executor shares: the :class:`Executor` base class (its name, how many workers it
runs, how it takes step times, its checks), the cores this process may use, and the warm-up's
choice of cases.

Every executor runs in two phases. **Warm-up**: one untimed build-and-first-step per distinct
(scene instance, resolver settings), so that every kernel a timed case needs is compiled and
cached before any timed case starts. **Timed runs**: the cases themselves, each handed to a
worker as a :class:`~redopt.bench.case.Job` (the case and how its time is taken).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, ClassVar, overload

import numpy as np

from ...errors import ConfigError, ValueRangeError
from ...run import Run
from ..case import Case, Job

__all__ = ["Executor", "Result", "Tick", "Picked", "warm_positions", "usable_cores", "default_workers", "GRACE"]

Result = Callable[[Job, dict[str, Any], Run | None], None]
"""``on_result(job, row, run)``: called once per timed case as it finishes (``run`` None: no log)."""
Tick = Callable[[], None]
GRACE = 5.0  # [s] beyond the cooperative limit before a worker is killed


def usable_cores() -> list[int]:
    """The cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return list(range(os.cpu_count() or 1))


def default_workers() -> int:
    """One worker per core, less one core for the harness and the rest of the machine (>= 1)."""
    return max(1, len(usable_cores()) - 1)


class Executor:
    """Runs the warm-up and the timed cases of a suite and hands each result to a callback.

    A subclass sets ``name``, ``timings`` (each timing mode it records in the rows, with the
    sentence the report prints for it) and, where they differ from the defaults, the class flags;
    it implements :meth:`run`. The table ``redopt.bench.executors.EXECUTORS`` maps names to
    subclasses: adding an executor is one module and one entry there."""

    name: ClassVar[str]
    timings: ClassVar[dict[str, str]]
    """Timing mode -> how that mode takes step times (one sentence, for the report)."""
    one_at_a_time: ClassVar[bool] = False
    """Runs one case at a time whatever ``workers`` says (only ``workers = 1`` is accepted)."""
    in_process: ClassVar[bool] = False
    """Runs the cases in the calling process: resolvers registered at run time exist there, and the
    results are saved in the foreground."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None, scratch: Path | None = None) -> None:
        self.check(workers, scheduler)
        self.scheduler, self.scratch = scheduler, scratch
        self.workers = 1 if self.one_at_a_time else (workers or default_workers())

    @classmethod
    def check(cls, workers: int | None, scheduler: str | None) -> None:
        """Refuse (before anything runs or is written) a setting that cannot work: a number of
        workers out of range (ValueRangeError), a scheduler where none is taken (ConfigError)."""
        cls.check_workers(workers, bound=True)
        if scheduler is not None:
            raise ConfigError("--scheduler: only with --executor dask")

    @classmethod
    def check_workers(cls, workers: int | None, bound: bool) -> None:
        """ValueRangeError unless ``workers`` is None or a whole number >= 1 (at most this machine's
        cores when ``bound``; 1 for an executor that runs one case at a time)."""
        if workers is None:
            return
        cores = len(usable_cores())
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueRangeError(f"--workers: expected a whole number >= 1, got {workers!r}")
        if bound and not cls.one_at_a_time and workers > cores:
            raise ValueRangeError(
                f"--workers: at most {cores} (this machine's cores), got {workers}: more workers than cores "
                "would make timed cases share cores"
            )
        if cls.one_at_a_time and workers != 1:
            raise ValueRangeError(f"--workers: the {cls.name} executor runs one case at a time, got {workers}")

    @property
    def timing(self) -> str:
        """How this executor with its workers takes step times (a key of ``timings``)."""
        return next(iter(self.timings))

    def probe(self) -> None:
        """ConfigError unless what the executor connects to answers (checked before anything is
        written); nothing to check by default."""

    def run(self, warm: Sequence[Case], cases: Sequence[Case], on_result: Result, on_warm: Tick | None) -> None:
        """Warm up ``warm``, then run ``cases`` (read in order) and call ``on_result(job, row,
        run)`` for each as it finishes; ``on_warm()`` after each warm-up task."""
        raise NotImplementedError


def _warm_key(c: Case) -> int:
    """What the warm-up of case ``c`` builds (scene instance, resolver settings), as a 64-bit hash."""
    instance = c.seed if c.perturb.get("bodies_m") else 0  # only moved bodies change the kernels
    key = json.dumps([c.scenario_hash, c.perturb, instance, c.resolver, c.params], sort_keys=True, default=str)
    return int.from_bytes(hashlib.blake2b(key.encode(), digest_size=8).digest(), "big")


def warm_positions(cases: Iterable[Case]) -> np.ndarray:
    """The positions in ``cases`` of the cases the warm-up builds (the first case of each distinct
    scene instance and resolver settings), in order: 8 bytes a case while it is made, whatever the
    number of distinct ones, where the cases themselves are not held."""
    keys = np.fromiter((_warm_key(c) for c in cases), np.uint64)
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


class Picked(Sequence[Case]):
    """The cases at ``positions`` of ``cases``, read from it as they are read: a view, not a list."""

    def __init__(self, cases: Sequence[Case], positions: np.ndarray) -> None:
        self.cases, self.positions = cases, positions

    def __len__(self) -> int:
        return len(self.positions)

    @overload
    def __getitem__(self, i: int) -> Case: ...
    @overload
    def __getitem__(self, i: slice) -> list[Case]: ...
    def __getitem__(self, i: int | slice) -> Case | list[Case]:
        if isinstance(i, slice):
            return [self.cases[int(p)] for p in self.positions[i]]
        return self.cases[int(self.positions[i])]

    def __iter__(self) -> Iterator[Case]:
        return (self.cases[int(p)] for p in self.positions)


def time_limit(c: Case) -> float:
    """The case's time limit [s] (inf for none)."""
    return c.time_limit or float("inf")
