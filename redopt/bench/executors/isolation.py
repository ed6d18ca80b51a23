"""What keeps one case from reaching the next one run by the same process: the process state a
case may change (put back after it, or the worker retires) and one BLAS thread per worker."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["ProcessState", "one_blas_thread"]

_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


class ProcessState:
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


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Processes started inside use one BLAS thread each (the variables are put back after)."""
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
