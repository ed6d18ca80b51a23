"""Output files: each written whole (to a temporary name in the same directory, then renamed over
the target) and with the mode every other output file gets, ``0o666`` less the umask (``0o644``
under the usual umask 022); directories get ``0o777`` less the umask, as ``Path.mkdir`` gives."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "file_mode", "umask"]


def umask() -> int:
    """This process's umask, read without changing it where Linux says it (``/proc/self/status``);
    elsewhere set and restored at once."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode of an output file: what ``open(path, "w")`` gives, ``0o666`` less the umask."""
    return 0o666 & ~umask()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; when the block ends it gets :func:`file_mode`
    (``mkstemp`` would leave 0o600) and replaces ``path``; if the block fails it is removed."""
    target = Path(path)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, file_mode())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
