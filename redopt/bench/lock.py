"""One writer per results directory: an exclusive lock held for the whole run.

``fcntl.flock`` on ``DIR/.lock`` (released by the kernel when the holder dies, so a killed run
leaves no stale lock); the holder writes its PID there so that a second run can name it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from ..errors import ConfigError
from ..files import open_lock

__all__ = ["locked"]


@contextlib.contextmanager
def locked(directory: Path) -> Iterator[None]:
    """Hold the lock of ``directory`` (ConfigError naming the holder's PID if another run has it)."""
    fd = open_lock(".lock", directory)  # never through a link planted there
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as e:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError(
                f"{directory}: in use by another redopt run (PID {holder}); wait for it or choose another --out"
            ) from e
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
