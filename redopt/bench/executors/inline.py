"""``inline``: the cases run in this process, one at a time (resolvers registered at run time
with ``redopt.registry.register`` exist only here). The time limit is cooperative (checked between
control periods) plus a SIGALRM for a step that never returns to Python; native code that never
returns cannot be stopped."""

from __future__ import annotations

import contextlib
import signal
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

from ..case import Case, Job
from ..worker import failed_row, run_case, warm_case
from .base import GRACE, Executor, Result, Tick
from .isolation import ProcessState

__all__ = ["Inline"]


@contextlib.contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable or not seconds or seconds == float("inf"):
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise TimeoutError(f"the per-case time limit of {seconds:g} s was exceeded inside a step")

    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds + GRACE)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class Inline(Executor):
    """One case at a time, in the calling process."""

    name = "inline"
    timings: ClassVar[dict[str, str]] = {"inline": "in the calling process, one case at a time"}
    one_at_a_time = True
    in_process = True

    def run(self, warm: Sequence[Case], cases: Sequence[Case], on_result: Result, on_warm: Tick | None) -> None:
        timed_out: dict[str, str] = {}  # case id -> its warm-up hit the time limit: not run again
        for c in warm:
            started = time.monotonic()
            with _alarm(c.time_limit or 0):
                warm_case(c)
            if c.time_limit and time.monotonic() - started > c.time_limit:
                timed_out[c.case_id] = (
                    f"exceeded the per-case time limit of {c.time_limit:g} s in its untimed warm-up (not run again)"
                )
            if on_warm:
                on_warm()
        for c in cases:
            job = Job(c, self.timing, 1)
            if timed_out and c.case_id in timed_out:
                on_result(job, failed_row(job, timed_out[c.case_id], 0.0), None)
                continue
            state = ProcessState()
            with _alarm(c.time_limit or 0):
                row, run = run_case(job)
            lost = state.restore()  # this process runs the next case too: what it changed is put back
            if lost:
                warnings.warn(
                    f"case {row.get('case_id', '?')}: its resolver changed this process's {', '.join(lost)}, which "
                    "cannot be put back; later cases inherit it (run such resolvers on the process executor)",
                    stacklevel=2,
                )
            on_result(job, row, run)
