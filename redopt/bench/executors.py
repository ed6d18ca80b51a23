"""Executors run cases and hand each finished one (row, run log) to a callback as it completes.

* ``serial``: in this process. The per-case time limit is cooperative (checked between control
  periods by the simulator) plus a SIGALRM that interrupts a step that never returns.
* ``process`` (default): persistent worker processes (spawned, one case at a time each). A case
  past its time limit (plus a 5 s grace) has its worker killed; a worker that dies (segfault,
  os._exit, out of memory) gives its case a ``failed`` row; either way a fresh worker replaces it.
* ``dask``: a Dask distributed cluster: an existing one (``scheduler="tcp://HOST:PORT"``) or a
  LocalCluster on loopback only. The time limit is cooperative only; a task whose worker dies is
  retried by Dask and, if it keeps killing workers, becomes a ``failed`` row.

The same case gives the same numbers on every executor (timing columns aside).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection, wait
from typing import Any

from ..errors import ConfigError
from ..run import Run
from .case import failed_row, run_case

__all__ = ["EXECUTORS", "execute"]

EXECUTORS = ("serial", "process", "dask")
Result = Callable[[dict[str, Any], dict[str, Any], Run | None], None]
_GRACE = 5.0  # [s] beyond the cooperative limit before a worker is killed


def execute(
    cases: list[dict[str, Any]],
    on_result: Result,
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
) -> None:
    """Run ``cases`` (``Case.to_dict()``s) and call ``on_result(case, row, run)`` for each as it finishes."""
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor: unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: expected a whole number >= 1, got {workers}")
    if not cases:
        return
    if executor == "serial":
        _serial(cases, on_result)
    elif executor == "process":
        _processes(cases, on_result, workers or os.cpu_count() or 1)
    else:
        _dask(cases, on_result, workers or os.cpu_count() or 1, scheduler)


# -- serial -------------------------------------------------------------------------------------
@contextlib.contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable or not seconds or seconds == float("inf"):
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise TimeoutError(f"the per-case time limit of {seconds:g} s was exceeded inside a step")

    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds + _GRACE)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _serial(cases: list[dict[str, Any]], on_result: Result) -> None:
    for case in cases:
        with _alarm(case.get("time_limit") or 0):
            row, run = run_case(case)
        on_result(case, row, run)


# -- worker processes ---------------------------------------------------------------------------
def _worker_main(conn: Connection) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    while True:
        case = conn.recv()
        if case is None:
            return
        conn.send(run_case(case))


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.case: dict[str, Any] | None = None
        self.started = 0.0

    def give(self, case: dict[str, Any]) -> None:
        self.case, self.started = case, time.monotonic()
        self.conn.send(case)

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.kill()
        self.proc.join(timeout=5)
        self.conn.close()


def _processes(cases: list[dict[str, Any]], on_result: Result, n: int) -> None:
    ctx = mp.get_context("spawn")
    pending = deque(cases)
    pool = [_Worker(ctx) for _ in range(min(n, len(cases)))]
    try:
        while pending or any(w.case is not None for w in pool):
            for w in pool:
                if w.case is None and pending:
                    w.give(pending.popleft())
            busy = [w for w in pool if w.case is not None]
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.5)
            now = time.monotonic()
            for i, w in enumerate(pool):
                if w.case is None:
                    continue
                case = w.case
                if w.conn in ready:
                    try:
                        row, run = w.conn.recv()
                    except (EOFError, OSError):
                        pass  # died while sending: handled as a dead worker below
                    else:
                        w.case = None
                        on_result(case, row, run)
                        continue
                limit = case.get("time_limit") or float("inf")
                dead = not w.proc.is_alive()
                late = now - w.started > limit + _GRACE
                if dead or late:
                    code = w.proc.exitcode
                    w.kill()
                    reason = (
                        f"worker process died (exit code {code}) while running the case"
                        if dead
                        else f"exceeded the per-case time limit of {limit:g} s; its worker was killed"
                    )
                    w.case = None
                    if pending:
                        pool[i] = _Worker(ctx)
                    on_result(case, failed_row(case, reason, now - w.started), None)
    finally:
        for w in pool:
            if w.proc.is_alive() and w.case is None:
                with contextlib.suppress(Exception):
                    w.conn.send(None)  # a clean exit
            w.proc.join(timeout=1)
            if w.proc.is_alive():
                w.kill()


# -- dask ---------------------------------------------------------------------------------------
def _dask(cases: list[dict[str, Any]], on_result: Result, n: int, scheduler: str | None) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        raise ConfigError("--executor dask needs Dask: pip install 'redopt[distributed]'") from e
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        client = Client(cluster)
    try:
        futures = {client.submit(run_case, case, pure=False): case for case in cases}
        for fut in as_completed(futures):
            case = futures[fut]
            try:
                row, run = fut.result()
            except Exception as e:  # KilledWorker and friends
                row, run = failed_row(case, f"dask task failed: {type(e).__name__}: {e}"), None
            on_result(case, row, run)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
