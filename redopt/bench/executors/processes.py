"""``process`` (default) and ``serial``: persistent worker processes (spawned, one case at a time
each), each pinned to a core of its own (the untimed warm-up uses every core).

``process`` runs by default one worker fewer than the machine has cores (at least one), so the
harness, the OS and outside load keep a core and no two timed cases share one
(``timing = "isolated"``); more workers than that are allowed up to the core count and marked
``timing = "shared"``. ``serial`` is the same with one worker. A case past its time limit (plus a
5 s grace) has its worker killed, even inside native code; a worker that dies (segfault, os._exit,
out of memory) gives its case a ``failed`` row; either way a fresh worker replaces it. Workers die
with their parent; a worker's prints go to stderr, its notes on compiling to the client.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, ClassVar

from ...compiled import note, notes_to
from ...interrupt import ignore
from ..case import Case, Job
from ..worker import failed_row, run_case, warm_case
from .base import GRACE, Executor, Result, Tick, time_limit, usable_cores
from .isolation import ProcessState, one_blas_thread

__all__ = ["Processes", "Serial"]

Task = tuple[str, Case | Job]
"""What a worker is given: ``("warm", case)`` or ``("run", job)``."""


def _die_with_parent() -> None:
    """Ask the kernel to kill this process when its parent dies (Linux), and watch as a fallback."""
    parent = os.getppid()
    with contextlib.suppress(Exception):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


@dataclass(frozen=True)
class _Note:
    """A line a worker sends its client while running a task (e.g. that it compiles a kernel)."""

    text: str


@dataclass(frozen=True)
class _Retiring:
    """A worker's word, before its last result, that it ends after it (``what`` it could not restore)."""

    what: str


def _worker_main(conn: Connection, core: int | None) -> None:
    ignore()  # the parent handles Ctrl-C: a KeyboardInterrupt here comes from resolver code
    with contextlib.suppress(AttributeError, OSError):
        os.setpgid(0, 0)  # a group of its own: killing it also kills what a plug-in forked
    _die_with_parent()
    os.dup2(2, 1)  # a resolver's prints (Python or native) go to stderr, never to the client's stdout
    sys.stdout = sys.stderr
    if core is not None:
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setaffinity(0, {core})
    with notes_to(lambda text: conn.send(_Note(text))):
        while True:
            message = conn.recv()
            if message is None:
                return
            kind, work = message
            state = ProcessState()
            result = warm_case(work) if kind == "warm" else run_case(work)
            lost = state.restore()
            if lost:  # the next case would inherit what this one changed: retire (the client starts another)
                conn.send(_Retiring(", ".join(lost)))
            conn.send(result)
            if lost:
                return


def _case(task: Task) -> Case:
    work = task[1]
    return work.case if isinstance(work, Job) else work


class _Worker:
    def __init__(self, ctx: Any, core: int | None) -> None:
        self.core = core
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, core), daemon=True)
        with one_blas_thread():
            self.proc.start()
        child.close()
        self.task: Task | None = None
        self.started = 0.0
        self.retiring = False

    def give(self, task: Task) -> None:
        self.task, self.started = task, time.monotonic()
        self.conn.send(task)

    def kill(self) -> None:
        self.kill_group()
        with contextlib.suppress(Exception):
            self.proc.kill()
        self.proc.join(timeout=5)
        self.conn.close()

    def kill_group(self) -> None:
        """Kill the worker's process group: whatever the resolver code forked goes with it."""
        if self.proc.pid and hasattr(os, "killpg"):
            with contextlib.suppress(OSError):  # no such group: nothing was left behind
                os.killpg(self.proc.pid, signal.SIGKILL)

    def retire(self) -> None:
        if self.proc.is_alive() and self.task is None:
            with contextlib.suppress(Exception):
                self.conn.send(None)  # a clean exit
        self.proc.join(timeout=1)
        if self.proc.is_alive():
            self.kill()
        else:
            self.kill_group()  # what a plug-in forked and left behind


class _Tasks:
    """The tasks of a phase, taken from an iterable one at a time (a queue that is never copied)."""

    def __init__(self, tasks: Iterable[Task]) -> None:
        self._tasks = iter(tasks)
        self._next = next(self._tasks, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> Task:
        task, self._next = self._next, next(self._tasks, None)
        assert task is not None
        return task

    def peek_id(self) -> str:
        """The case id of the next task ("" for none)."""
        return _case(self._next).case_id if self._next is not None else ""


class Processes(Executor):
    """Persistent worker processes, one case at a time each, each pinned to a core of its own."""

    name = "process"
    timings: ClassVar[dict[str, str]] = {
        "isolated": "one case at a time per worker process, each worker pinned to a core of its own, with at "
        "least one core left to the harness and the rest of the machine",
        "shared": "more workers than cores less one: timed steps may have shared a core",
    }

    @property
    def timing(self) -> str:
        return "isolated" if self.workers <= max(1, len(usable_cores()) - 1) else "shared"

    def run(self, warm: Sequence[Case], cases: Sequence[Case], on_result: Result, on_warm: Tick | None) -> None:
        ctx = mp.get_context("spawn")
        cores = usable_cores()
        n = min(self.workers, len(cases))
        n_warm = min(max(n, len(cores)), max(n, len(warm)))  # the untimed warm-up may use every core
        pin = n_warm <= len(cores)
        slots = [cores[-(i + 1)] if pin else None for i in range(n_warm)]  # the timed workers keep core 0 free
        timing = self.timing
        pool = [_Worker(ctx, core) for core in slots]
        timed_out: dict[str, str] = {}  # case id -> why its warm-up was killed: it is not run again
        try:
            _drain(ctx, pool, _Tasks(("warm", c) for c in warm), on_result, on_warm, timed_out)
            for w in pool[n:]:  # the extra warm-up workers retire before anything is timed
                w.retire()
            del pool[n:]
            pending = _Tasks(("run", Job(c, timing, n)) for c in cases)
            _drain(ctx, pool, pending, on_result, on_warm, timed_out)
        finally:
            for w in pool:
                w.retire()


class Serial(Processes):
    """One worker process: one case at a time."""

    name = "serial"
    timings: ClassVar[dict[str, str]] = {"isolated": Processes.timings["isolated"]}
    one_at_a_time = True


def _drain(
    ctx: Any, pool: list[_Worker], pending: _Tasks, on_result: Result, on_warm: Tick | None, timed_out: dict[str, str]
) -> None:
    """Run the tasks of one phase; a phase ends when every worker is idle again. A warm-up killed
    at the time limit is entered in ``timed_out``; that case's timed run is then its failed row,
    at once (it would hang as long again)."""
    while pending or any(w.task is not None for w in pool):
        for i, w in enumerate(pool):
            while w.task is None and pending and timed_out and pending.peek_id() in timed_out:
                _, job = pending.popleft()
                assert isinstance(job, Job)
                on_result(job, failed_row(job, timed_out[job.case.case_id], 0.0), None)
            if w.task is None and pending:
                if w.retiring:  # it ended after a case that changed its process for good
                    w.retire()
                    pool[i] = w = _Worker(ctx, w.core)
                w.give(pending.popleft())
        busy = [w for w in pool if w.task is not None]
        ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.5)
        now = time.monotonic()
        for i, w in enumerate(pool):
            if w.task is None:
                continue
            kind, work = w.task
            if w.conn in ready:
                try:
                    result = w.conn.recv()
                except (EOFError, OSError):
                    pass  # died while sending: handled as a dead worker below
                else:
                    if isinstance(result, _Note):  # the task goes on
                        note(result.text)
                        continue
                    if isinstance(result, _Retiring):
                        w.retiring = True
                        continue
                    w.task = None
                    if isinstance(work, Job):
                        on_result(work, *result)
                    elif on_warm:
                        on_warm()
                    continue
            limit = time_limit(_case(w.task))
            dead = not w.proc.is_alive()
            late = now - w.started > limit + GRACE
            if dead or late:
                code = w.proc.exitcode
                w.kill()
                reason = (
                    f"worker process died (exit code {code}) while running the case"
                    if dead
                    else f"exceeded the per-case time limit of {limit:g} s; its worker was killed"
                )
                w.task = None
                pool[i] = _Worker(ctx, w.core)
                if isinstance(work, Job):
                    on_result(work, failed_row(work, reason, now - w.started), None)
                else:
                    if late:
                        timed_out[work.case_id] = f"{reason} in its untimed warm-up (not run again)"
                    if on_warm:
                        on_warm()
