"""``dask``: a Dask distributed cluster: an existing one (``scheduler="tcp://HOST:PORT"``) or a
LocalCluster on loopback with one core fewer than the machine (scratch files under the results
directory). The time limit is cooperative; a task whose worker dies is retried by Dask and, if it
keeps killing workers, becomes a ``failed`` row (``timing = "dask"``). The client holds a window
of tasks, not the sweep; Dask workers print their notes on compiling unless the client drops its
own."""

from __future__ import annotations

import contextlib
import itertools
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, ClassVar

from ...compiled import notes_dropped, notes_to
from ...errors import ConfigError
from ..case import Case, Job
from ..worker import failed_row, run_case, warm_case
from .base import Executor, Result, Tick
from .isolation import one_blas_thread

__all__ = ["Dask", "DASK_WINDOW", "probe_scheduler"]

DASK_WINDOW = 4
"""Tasks per Dask worker submitted at a time: the client holds that many cases, not the sweep."""
_SCHEDULER = re.compile(r"^(tcp|tls|ws|wss)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")
_NEEDS = "--executor dask needs Dask: pip install 'redopt[distributed]'"


def probe_scheduler(scheduler: str) -> None:
    """ConfigError unless a Dask scheduler answers at ``scheduler`` (checked before anything is written)."""
    try:
        from dask.distributed import Client
    except ImportError as e:
        raise ConfigError(_NEEDS) from e
    try:
        Client(scheduler, timeout=10).close()
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({e})") from e


class Dask(Executor):
    """A Dask cluster, one case per worker thread."""

    name = "dask"
    timings: ClassVar[dict[str, str]] = {
        "dask": "on a Dask cluster, one case per worker thread; see each row's worker and load"
    }

    @classmethod
    def check(cls, workers: int | None, scheduler: str | None) -> None:
        cls.check_workers(workers, bound=scheduler is None)  # a cluster's own cores bound its workers
        if scheduler is not None and not _SCHEDULER.match(scheduler):
            raise ConfigError(f"--scheduler: expected an address like tcp://HOST:PORT, got {scheduler!r}")

    def probe(self) -> None:
        if self.scheduler:
            probe_scheduler(self.scheduler)

    def run(self, warm: Sequence[Case], cases: Sequence[Case], on_result: Result, on_warm: Tick | None) -> None:
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError as e:
            raise ConfigError(_NEEDS) from e
        cluster = None
        try:
            if self.scheduler:
                client = Client(self.scheduler, timeout=10)
            else:
                with one_blas_thread():
                    cluster = LocalCluster(
                        n_workers=self.workers,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                        local_directory=str(self.scratch) if self.scratch else None,
                    )
                client = Client(cluster)
        except (OSError, TimeoutError, ValueError) as e:
            raise ConfigError(f"--scheduler {self.scheduler or '(local cluster)'}: cannot connect ({e})") from e
        try:
            workers = len(client.scheduler_info().get("workers", {})) or self.workers
            quiet = notes_dropped()
            window = max(DASK_WINDOW * workers, 1)
            for _case, _fut in _submitted(client, as_completed, warm_case, warm, quiet, window):
                if on_warm:
                    on_warm()
            jobs = (Job(c, self.timing, workers) for c in cases)
            for job, fut in _submitted(client, as_completed, run_case, jobs, quiet, window):
                try:
                    row, run = fut.result()
                except Exception as e:  # KilledWorker and friends
                    row, run = failed_row(job, f"dask task failed: {type(e).__name__}: {e}"), None
                on_result(job, row, run)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _submitted(
    client: Any, as_completed: Any, task: Callable[[Any], Any], work: Iterable[Any], quiet: bool, window: int
) -> Iterator[tuple[Any, Any]]:
    """``(item, future)`` of ``task(item)`` on the cluster as each finishes, with at most ``window``
    tasks submitted at a time (the next one as one finishes): the client holds a window of cases
    and futures, not one per case of the sweep."""
    todo = iter(work)
    pending: dict[Any, Any] = {}

    def submit(item: Any) -> Any:
        fut = client.submit(_dask_task, task, item, quiet, pure=False)
        pending[fut] = item
        return fut

    done = as_completed([submit(c) for c in itertools.islice(todo, window)])
    for fut in done:
        item = pending.pop(fut)
        following = next(todo, None)
        if following is not None:
            done.add(submit(following))
        yield item, fut


def _dask_task(task: Callable[[Any], Any], item: Any, quiet: bool) -> Any:
    """``task(item)`` on a Dask worker, its notes on compiling dropped when ``quiet``."""
    with notes_to(None) if quiet else contextlib.nullcontext():
        return task(item)
