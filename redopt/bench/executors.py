"""Executors run cases and hand each finished one (row, run log) to a callback as it completes.

Every executor runs in two phases. **Warm-up**: one untimed build-and-first-step per distinct
(scene instance, resolver settings), so that every kernel a timed case needs is compiled and
cached before any timed case starts. **Timed runs**: the cases themselves.

* ``process`` (default): persistent worker processes (spawned, one case at a time each), each
  pinned to a core of its own (the untimed warm-up uses every core). By default one core fewer
  than the machine has (at least one), so the harness, the OS and outside load keep a core and no
  two timed cases share one (``timing = "isolated"``); more workers than that are allowed up to
  the core count and marked ``timing = "shared"``. A case past its time limit (plus a 5 s grace)
  has its worker killed, even inside native code; a worker that dies (segfault, os._exit, out
  of memory) gives its case a ``failed`` row; either way a fresh worker replaces it. Workers die with their parent.
* ``serial``: the same with one worker: one case at a time.
* ``inline``: in this process (resolvers registered at run time with ``redopt.registry.register``
  exist only here). The time limit is cooperative (checked between control periods) plus a
  SIGALRM for a step that never returns to Python; native code that never returns cannot be
  stopped.
* ``dask``: a Dask distributed cluster: an existing one (``scheduler="tcp://HOST:PORT"``) or a
  LocalCluster on loopback with one core fewer than the machine (scratch files under the results
  directory). The time limit is cooperative; a task whose worker dies is retried by Dask and, if it
  keeps killing workers, becomes a ``failed`` row (``timing = "dask"``).

Worker processes use one BLAS thread each. The same case gives the same numbers on every executor
(timing columns aside). A worker process's notes on compiling (``redopt.compiled.note``) are sent
to the client, which passes them on to its own (``redopt.compiled.notes_to``): printed above the
progress bars, or dropped; Dask workers print theirs, unless the client drops its own.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import multiprocessing as mp
import os
import re
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, overload

import numpy as np

from ..compiled import note, notes_dropped, notes_to
from ..errors import ConfigError, UnknownNameError, ValueRangeError
from ..interrupt import ignore
from ..run import Run
from .case import failed_row, run_case, warm_case
from .suite import Case

__all__ = [
    "EXECUTORS",
    "execute",
    "default_workers",
    "usable_cores",
    "warm_positions",
    "Picked",
    "check_executor",
    "timing_mode",
    "probe_scheduler",
]

EXECUTORS = ("process", "serial", "inline", "dask")
Result = Callable[[dict[str, Any], dict[str, Any], Run | None], None]
Tick = Callable[[], None]
_GRACE = 5.0  # [s] beyond the cooperative limit before a worker is killed
DASK_WINDOW = 4
"""Tasks per Dask worker submitted at a time: the client holds that many cases, not the sweep."""
_SCHEDULER = re.compile(r"^(tcp|tls|ws|wss)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def usable_cores() -> list[int]:
    """The cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return list(range(os.cpu_count() or 1))


def default_workers() -> int:
    """One worker per core, less one core for the harness and the rest of the machine (>= 1)."""
    return max(1, len(usable_cores()) - 1)


def check_executor(executor: str, workers: int | None, scheduler: str | None) -> None:
    """Refuse (before anything runs or is written) an executor setting that cannot work: an unknown
    executor (UnknownNameError), a number of workers out of range (ValueRangeError), a scheduler
    that does not fit (ConfigError)."""
    if executor not in EXECUTORS:
        raise UnknownNameError(f"--executor: unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if workers is not None:
        cores = len(usable_cores())
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueRangeError(f"--workers: expected a whole number >= 1, got {workers!r}")
        if executor in ("process", "dask") and not (executor == "dask" and scheduler) and workers > cores:
            raise ValueRangeError(
                f"--workers: at most {cores} (this machine's cores), got {workers}: more workers than cores "
                "would make timed cases share cores"
            )
        if executor in ("serial", "inline") and workers != 1:
            raise ValueRangeError(f"--workers: the {executor} executor runs one case at a time, got {workers}")
    if scheduler is not None:
        if executor != "dask":
            raise ConfigError("--scheduler: only with --executor dask")
        if not _SCHEDULER.match(scheduler):
            raise ConfigError(f"--scheduler: expected an address like tcp://HOST:PORT, got {scheduler!r}")


def probe_scheduler(scheduler: str) -> None:
    """ConfigError unless a Dask scheduler answers at ``scheduler`` (checked before anything is written)."""
    try:
        from dask.distributed import Client
    except ImportError as e:
        raise ConfigError("--executor dask needs Dask: pip install 'redopt[distributed]'") from e
    try:
        Client(scheduler, timeout=10).close()
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({e})") from e


def _warm_key(case: dict[str, Any]) -> int:
    """What the warm-up of ``case`` builds (scene instance, resolver settings), as a 64-bit hash."""
    c = Case.from_dict(case)
    instance = c.seed if c.perturb.get("bodies_m") else 0  # only moved bodies change the kernels
    key = json.dumps([c.scenario_hash, c.perturb, instance, c.resolver, c.params], sort_keys=True, default=str)
    return int.from_bytes(hashlib.blake2b(key.encode(), digest_size=8).digest(), "big")


def warm_positions(cases: Iterable[dict[str, Any]]) -> np.ndarray:
    """The positions in ``cases`` of the cases the warm-up builds (the first case of each distinct
    scene instance and resolver settings), in order: 8 bytes a case while it is made, whatever the
    number of distinct ones, where the cases themselves are not held."""
    keys = np.fromiter((_warm_key(c) for c in cases), np.uint64)
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


class Picked(Sequence[dict[str, Any]]):
    """The cases at ``positions`` of ``cases``, read from it as they are read (and passed through
    ``read``, e.g. ``Case.to_dict`` for a suite's ``Case`` objects): a view, not a list of them."""

    def __init__(
        self, cases: Sequence[Any], positions: np.ndarray, read: Callable[[Any], dict[str, Any]] | None = None
    ) -> None:
        self.cases, self.positions, self.read = cases, positions, read

    def __len__(self) -> int:
        return len(self.positions)

    def _at(self, p: Any) -> dict[str, Any]:
        case = self.cases[int(p)]
        return case if self.read is None else self.read(case)

    @overload
    def __getitem__(self, i: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, i: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, i: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(i, slice):
            return [self._at(p) for p in self.positions[i]]
        return self._at(self.positions[i])

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self._at(p) for p in self.positions)


def execute(
    cases: Sequence[dict[str, Any]],
    on_result: Result,
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    scratch: Path | None = None,
    on_warm: Tick | None = None,
    warm: np.ndarray | None = None,
) -> None:
    """Warm up, then run ``cases`` (``Case.to_dict()``s; a sequence read in order, so that it may
    make them as they are read) and call ``on_result(case, row, run)`` for each as it finishes;
    ``on_warm()`` after each warm-up task. ``scratch``: where a local Dask cluster may write.
    ``warm``: the positions of the cases to warm up (:func:`warm_positions`, if the caller has
    them already)."""
    check_executor(executor, workers, scheduler)
    if not cases:
        return
    first = Picked(cases, warm_positions(cases) if warm is None else warm)
    if executor == "inline":
        _inline(first, cases, on_result, on_warm)
    elif executor in ("serial", "process"):
        n = 1 if executor == "serial" else (workers or default_workers())
        _processes(first, cases, on_result, on_warm, n)
    else:
        _dask(first, cases, on_result, on_warm, workers or default_workers(), scheduler, scratch)


def timing_mode(executor: str, n: int) -> str:
    """How ``executor`` with ``n`` workers takes step times: ``isolated`` (n at most the cores
    less one, each pinned), ``shared`` (more), ``inline`` or ``dask``."""
    if executor in ("inline", "dask"):
        return executor
    return "isolated" if n <= max(1, len(usable_cores()) - 1) else "shared"


# -- inline -------------------------------------------------------------------------------------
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


def _inline(
    warm: Sequence[dict[str, Any]], cases: Sequence[dict[str, Any]], on_result: Result, on_warm: Tick | None
) -> None:
    timed_out: dict[str, str] = {}  # case id -> its warm-up hit the time limit: not run again
    for case in warm:
        c = Case.from_dict(case)
        started = time.monotonic()
        with _alarm(c.time_limit or 0):
            warm_case(case)
        if c.time_limit and time.monotonic() - started > c.time_limit:
            timed_out[c.case_id] = (
                f"exceeded the per-case time limit of {c.time_limit:g} s in its untimed warm-up (not run again)"
            )
        if on_warm:
            on_warm()
    for case in cases:
        case = {**case, "timing": "inline", "workers": 1}
        if timed_out and Case.from_dict(case).case_id in timed_out:
            on_result(case, failed_row(case, timed_out[Case.from_dict(case).case_id], 0.0), None)
            continue
        state = _ProcessState()
        with _alarm(Case.from_dict(case).time_limit or 0):
            row, run = run_case(case)
        lost = state.restore()  # this process runs the next case too: what it changed is put back
        if lost:
            warnings.warn(
                f"case {row.get('case_id', '?')}: its resolver changed this process's {', '.join(lost)}, which "
                "cannot be put back; later cases inherit it (run such resolvers on the process executor)",
                stacklevel=2,
            )
        on_result(case, row, run)


# -- worker processes ---------------------------------------------------------------------------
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
    """A line a worker sends its client while running a job (e.g. that it compiles a kernel)."""

    text: str


class _ProcessState:
    """What a case may change for the whole worker process and the next case would inherit: the
    environment, the working directory, the umask and the resource limits. Taken before each job
    and put back after it; what cannot be put back (a hard limit lowered) retires the worker, so
    the next case starts in a fresh one."""

    def __init__(self) -> None:
        self.environ = dict(os.environ)
        self.cwd = os.getcwd()
        self.umask = os.umask(0o022)
        os.umask(self.umask)
        self.limits = _rlimits()

    def restore(self) -> list[str]:
        """Put everything back; the names of what could not be."""
        failed = []
        if dict(os.environ) != self.environ:
            os.environ.clear()
            os.environ.update(self.environ)
        try:
            if os.getcwd() != self.cwd:
                os.chdir(self.cwd)
        except OSError:
            failed.append("working directory")
        os.umask(self.umask)
        if self.limits:
            import resource

            for name, (kind, saved) in self.limits.items():
                try:
                    if resource.getrlimit(kind) != saved:
                        resource.setrlimit(kind, saved)
                except (OSError, ValueError):
                    failed.append(name)
        return failed


def _rlimits() -> dict[str, tuple[int, tuple[int, int]]]:
    try:
        import resource
    except ImportError:  # not on this platform
        return {}
    out = {}
    for name in dir(resource):
        if name.startswith("RLIMIT_"):
            kind = getattr(resource, name)
            with contextlib.suppress(OSError, ValueError):
                out[name] = (kind, resource.getrlimit(kind))
    return out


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
            kind, case = message
            state = _ProcessState()
            result = warm_case(case) if kind == "warm" else run_case(case)
            lost = state.restore()
            if lost:  # the next case would inherit what this one changed: retire (the client starts another)
                conn.send(_Retiring(", ".join(lost)))
            conn.send(result)
            if lost:
                return


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(dict.fromkeys(_ONE_THREAD, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Worker:
    def __init__(self, ctx: Any, core: int | None) -> None:
        self.core = core
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, core), daemon=True)
        with _one_blas_thread():
            self.proc.start()
        child.close()
        self.job: tuple[str, dict[str, Any]] | None = None
        self.started = 0.0
        self.retiring = False

    def give(self, job: tuple[str, dict[str, Any]]) -> None:
        self.job, self.started = job, time.monotonic()
        self.conn.send(job)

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


class _Jobs:
    """The jobs of a phase, taken from an iterable one at a time (a queue that is never copied)."""

    def __init__(self, jobs: Iterable[tuple[str, dict[str, Any]]]) -> None:
        self._jobs = iter(jobs)
        self._next = next(self._jobs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> tuple[str, dict[str, Any]]:
        job, self._next = self._next, next(self._jobs, None)
        assert job is not None
        return job

    def peek_id(self) -> str:
        """The case id of the next job ("" for none)."""
        return Case.from_dict(self._next[1]).case_id if self._next is not None else ""


def _processes(
    warm: Sequence[dict[str, Any]], cases: Sequence[dict[str, Any]], on_result: Result, on_warm: Tick | None, n: int
) -> None:
    ctx = mp.get_context("spawn")
    cores = usable_cores()
    n = min(n, len(cases))
    n_warm = min(max(n, len(cores)), max(n, len(warm)))  # the untimed warm-up may use every core
    pin = n_warm <= len(cores)
    slots = [cores[-(i + 1)] if pin else None for i in range(n_warm)]  # the timed workers keep core 0 free
    timing = timing_mode("process", n)
    pool = [_Worker(ctx, core) for core in slots]
    timed_out: dict[str, str] = {}  # case id -> why its warm-up was killed: it is not run again
    try:
        _drain(ctx, pool, _Jobs(("warm", c) for c in warm), on_result, on_warm, timed_out)
        for w in pool[n:]:  # the extra warm-up workers retire before anything is timed
            _retire(w)
        del pool[n:]
        pending = _Jobs(("run", {**c, "timing": timing, "workers": n}) for c in cases)
        _drain(ctx, pool, pending, on_result, on_warm, timed_out)
    finally:
        for w in pool:
            _retire(w)


def _retire(w: _Worker) -> None:
    if w.proc.is_alive() and w.job is None:
        with contextlib.suppress(Exception):
            w.conn.send(None)  # a clean exit
    w.proc.join(timeout=1)
    if w.proc.is_alive():
        w.kill()
    else:
        w.kill_group()  # what a plug-in forked and left behind


def _drain(
    ctx: Any, pool: list[_Worker], pending: _Jobs, on_result: Result, on_warm: Tick | None, timed_out: dict[str, str]
) -> None:
    """Run the jobs of one phase; a phase ends when every worker is idle again. A warm-up killed
    at the time limit is entered in ``timed_out``; that case's timed run is then its failed row,
    at once (it would hang as long again)."""
    while pending or any(w.job is not None for w in pool):
        for i, w in enumerate(pool):
            while w.job is None and pending and timed_out and pending.peek_id() in timed_out:
                kind, case = pending.popleft()
                on_result(case, failed_row(case, timed_out[Case.from_dict(case).case_id], 0.0), None)
            if w.job is None and pending:
                if w.retiring:  # it ended after a case that changed its process for good
                    _retire(w)
                    pool[i] = w = _Worker(ctx, w.core)
                w.give(pending.popleft())
        busy = [w for w in pool if w.job is not None]
        ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.5)
        now = time.monotonic()
        for i, w in enumerate(pool):
            if w.job is None:
                continue
            kind, case = w.job
            if w.conn in ready:
                try:
                    result = w.conn.recv()
                except (EOFError, OSError):
                    pass  # died while sending: handled as a dead worker below
                else:
                    if isinstance(result, _Note):  # the job goes on
                        note(result.text)
                        continue
                    if isinstance(result, _Retiring):
                        w.retiring = True
                        continue
                    w.job = None
                    if kind == "warm":
                        if on_warm:
                            on_warm()
                    else:
                        on_result(case, *result)
                    continue
            limit = Case.from_dict(case).time_limit or float("inf")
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
                w.job = None
                pool[i] = _Worker(ctx, w.core)
                if kind == "warm":
                    if late:
                        timed_out[Case.from_dict(case).case_id] = f"{reason} in its untimed warm-up (not run again)"
                    if on_warm:
                        on_warm()
                else:
                    on_result(case, failed_row(case, reason, now - w.started), None)


# -- dask ---------------------------------------------------------------------------------------
def _dask(
    warm: Sequence[dict[str, Any]],
    cases: Sequence[dict[str, Any]],
    on_result: Result,
    on_warm: Tick | None,
    n: int,
    scheduler: str | None,
    scratch: Path | None,
) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        raise ConfigError("--executor dask needs Dask: pip install 'redopt[distributed]'") from e
    cluster = None
    try:
        if scheduler:
            client = Client(scheduler, timeout=10)
        else:
            with _one_blas_thread():
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    local_directory=str(scratch) if scratch else None,
                )
            client = Client(cluster)
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"--scheduler {scheduler or '(local cluster)'}: cannot connect ({e})") from e
    try:
        workers = len(client.scheduler_info().get("workers", {})) or n
        quiet = notes_dropped()
        window = max(DASK_WINDOW * workers, 1)
        for _case, _fut in _submitted(client, as_completed, warm_case, warm, quiet, window):
            if on_warm:
                on_warm()
        tagged = ({**c, "timing": "dask", "workers": workers} for c in cases)
        for case, fut in _submitted(client, as_completed, run_case, tagged, quiet, window):
            try:
                row, run = fut.result()
            except Exception as e:  # KilledWorker and friends
                row, run = failed_row(case, f"dask task failed: {type(e).__name__}: {e}"), None
            on_result(case, row, run)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _submitted(
    client: Any,
    as_completed: Any,
    job: Callable[[dict[str, Any]], Any],
    cases: Iterable[dict[str, Any]],
    quiet: bool,
    window: int,
) -> Iterator[tuple[dict[str, Any], Any]]:
    """``(case, future)`` of ``job(case)`` on the cluster as each finishes, with at most ``window``
    tasks submitted at a time (the next one as one finishes): the client holds a window of cases
    and futures, not one per case of the sweep."""
    todo = iter(cases)
    pending: dict[Any, dict[str, Any]] = {}

    def submit(case: dict[str, Any]) -> Any:
        fut = client.submit(_dask_task, job, case, quiet, pure=False)
        pending[fut] = case
        return fut

    done = as_completed([submit(c) for c in itertools.islice(todo, window)])
    for fut in done:
        case = pending.pop(fut)
        following = next(todo, None)
        if following is not None:
            done.add(submit(following))
        yield case, fut


def _dask_task(job: Callable[[dict[str, Any]], Any], case: dict[str, Any], quiet: bool) -> Any:
    """``job(case)`` on a Dask worker, its notes on compiling dropped when ``quiet``."""
    with notes_to(None) if quiet else contextlib.nullcontext():
        return job(case)
