"""Files redopt writes and reads, and the directory they belong to.

Every output file is written whole (to a temporary name in the same directory, created exclusively,
then renamed over the target) and gets the mode every other output file gets, ``0o666`` less the
umask (``0o644`` under the usual umask 022); directories get ``0o777`` less the umask, as
``Path.mkdir`` gives.

A results directory (and a run's ``--out``) is ground that others may have prepared: every write
and read inside one names the directory as its ``root`` and goes through :func:`inside`, which
refuses a path that leaves the root (``..``, an absolute path elsewhere) or passes through a
symbolic link below it (the last part included): :class:`UnsafePathError`, before anything is
written. The root itself may be a link (a results folder on another disk); what lies in it may not.
Files are then opened without following links (``O_NOFOLLOW``; temporary names ``O_EXCL``), and a
file read back must be a regular file within a size bound (:func:`regular_file`): a FIFO or a
device in its place is refused, not waited on or read for ever.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import ConfigError

__all__ = [
    "UnsafePathError",
    "inside",
    "make_dirs",
    "atomic_path",
    "write_text",
    "open_append",
    "open_lock",
    "remove",
    "regular_file",
    "file_mode",
    "umask",
]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


class UnsafePathError(ConfigError):
    """A path inside a directory redopt writes to (or reads from) that leaves it or passes through a
    symbolic link, or a file there that is not a regular file of a plausible size."""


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


def inside(path: str | Path, root: str | Path) -> Path:
    """``path`` (relative to ``root``, or absolute) as a path under ``root``, checked: it stays
    within ``root`` once ``..`` is resolved, and no part of it below ``root`` that exists, the last
    one included, is a symbolic link (:class:`UnsafePathError` otherwise)."""
    base = Path(os.path.abspath(root))
    full = Path(os.path.normpath(base / path))
    try:
        rel = full.relative_to(base)
    except ValueError:
        raise UnsafePathError(f"{path}: outside {root}; redopt writes and reads only inside it") from None
    current = base
    for part in rel.parts:
        current = current / part
        try:
            mode = os.lstat(current).st_mode
        except FileNotFoundError:
            break
        except NotADirectoryError:
            raise UnsafePathError(f"{current}: a part of it is not a directory (in {root})") from None
        if stat.S_ISLNK(mode):
            raise UnsafePathError(
                f"{current}: a symbolic link in {root}; redopt neither writes nor reads through links there "
                "(remove it, or choose another folder)"
            )
    return full


def make_dirs(path: str | Path, root: str | Path) -> Path:
    """Create the directory ``path`` under ``root`` and the missing ones between (the mode
    ``Path.mkdir`` gives), refusing links and non-directories on the way (:func:`inside`)."""
    full = inside(path, root)
    base = Path(os.path.abspath(root))
    base.mkdir(parents=True, exist_ok=True)
    current = base
    for part in full.relative_to(base).parts:
        current = current / part
        with contextlib.suppress(FileExistsError):
            os.mkdir(current)
        if not stat.S_ISDIR(os.lstat(current).st_mode):  # a link or a file raced into its place
            raise UnsafePathError(f"{current}: expected a directory in {root}, found something else")
    return full


@contextlib.contextmanager
def atomic_path(path: str | Path, root: str | Path | None = None) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to (created exclusively: never a link); when the
    block ends it gets :func:`file_mode` (``mkstemp`` would leave 0o600) and replaces ``path``
    (a link there is replaced, not followed); if the block fails it is removed. With ``root``:
    ``path`` is checked with :func:`inside` first."""
    target = inside(path, root) if root is not None else Path(path)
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


def write_text(path: str | Path, text: str, root: str | Path) -> Path:
    """Write ``text`` (UTF-8) to ``path`` under ``root``, whole (:func:`atomic_path`)."""
    with atomic_path(path, root) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return inside(path, root)


def _open(path: Path, flags: int) -> int:
    """``os.open`` of a regular file that is not a link (UnsafePathError for anything else)."""
    try:
        fd = os.open(path, flags | _NOFOLLOW | _CLOEXEC | _NONBLOCK, 0o666)
    except OSError as e:
        mode = _lmode(path)
        if stat.S_ISLNK(mode):
            raise UnsafePathError(f"{path}: a symbolic link; redopt neither writes nor reads through it") from e
        if mode and not stat.S_ISREG(mode):
            raise UnsafePathError(f"{path}: not a regular file") from e
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise UnsafePathError(f"{path}: not a regular file")
    if _NONBLOCK:
        os.set_blocking(fd, True)
    return fd


def _lmode(path: Path) -> int:
    try:
        return os.lstat(path).st_mode
    except OSError:
        return 0


def open_append(path: str | Path, root: str | Path) -> IO[str]:
    """``path`` under ``root`` opened to append text (created if missing; never through a link)."""
    fd = _open(inside(path, root), os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    return os.fdopen(fd, "a", encoding="utf-8")


def open_lock(path: str | Path, root: str | Path) -> int:
    """A descriptor of the lock file ``path`` under ``root``, read-write (created if missing, with
    the mode of every output file; never through a link)."""
    return _open(inside(path, root), os.O_RDWR | os.O_CREAT)


def remove(path: str | Path, root: str | Path) -> None:
    """Delete ``path`` under ``root``: a file, or a directory and what it holds (a link below it is
    removed, never followed); nothing if it does not exist."""
    full = inside(path, root)
    mode = _lmode(full)
    if stat.S_ISDIR(mode):
        shutil.rmtree(full)
    elif mode:
        full.unlink(missing_ok=True)


def regular_file(path: str | Path, root: str | Path, limit: int, what: str = "file") -> Path:
    """``path`` under ``root`` checked for reading: :func:`inside`, a regular file (not a FIFO,
    device or directory) of at most ``limit`` bytes (UnsafePathError otherwise; FileNotFoundError
    if it does not exist)."""
    full = inside(path, root)
    st = os.stat(full)
    if not stat.S_ISREG(st.st_mode):
        raise UnsafePathError(f"{full}: not a regular file; a redopt {what} is one")
    if st.st_size > limit:
        raise UnsafePathError(f"{full}: {st.st_size} bytes, more than a redopt {what} may have ({limit})")
    return full
