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
file read back must be a regular file within a size bound (:func:`open_read`): a FIFO or a
device in its place is refused, not waited on or read for ever.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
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
    "open_read",
    "no_links",
    "read_bytes",
    "plain",
    "CONTROL",
    "file_mode",
    "umask",
]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)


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


def plain(text: str) -> str:
    """``text`` with every run of control characters (C0, DEL, C1, and the Unicode line and paragraph
    separators) as one space: a name or message that cannot start a line of its own."""
    return CONTROL.sub(" ", text)


CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
"""Control characters: what :func:`plain` replaces."""


def _parts(path: str | Path, root: str | Path) -> tuple[Path, tuple[str, ...]]:
    """The root (absolute) and the parts of ``path`` below it. ``path`` is relative to ``root``, or
    absolute (a caller holding a path that starts with the root gives ``os.path.abspath`` of it:
    a relative path is never read from the working directory, so a root named like one of its
    folders, ``runs``, is not misread); it must stay within ``root`` once ``..`` is resolved
    (UnsafePathError)."""
    base = Path(os.path.abspath(root))
    given = Path(path)
    full = Path(os.path.normpath(given if given.is_absolute() else base / given))
    try:
        rel = full.relative_to(base)
    except ValueError:
        raise UnsafePathError(
            f"{plain(str(path))}: outside {plain(str(root))}; redopt writes and reads only inside it"
        ) from None
    return base, rel.parts


def _link_error(where: Path, root: str | Path) -> UnsafePathError:
    return UnsafePathError(
        f"{plain(str(where))}: a symbolic link in {plain(str(root))}; redopt neither writes nor reads through links "
        "there (remove it, or choose another folder)"
    )


def inside(path: str | Path, root: str | Path) -> Path:
    """``path`` as a path under ``root`` (see :func:`_parts` for how it is read), checked: it stays
    within ``root``, and no part of it below ``root`` that exists, the last one included, is a
    symbolic link (:class:`UnsafePathError` otherwise)."""
    base, parts = _parts(path, root)
    current = base
    for part in parts:
        current = current / part
        try:
            mode = os.lstat(current).st_mode
        except FileNotFoundError:
            break
        except NotADirectoryError:
            raise UnsafePathError(f"{plain(str(current))}: a part of it is not a directory") from None
        if stat.S_ISLNK(mode):
            raise _link_error(current, root)
    return Path(root).joinpath(*parts)  # in the caller's terms: relative if the root was


def _dir_fd(base: Path, parts: tuple[str, ...], root: str | Path, create: bool = False) -> int:
    """A descriptor of the directory ``base/parts``, each part opened below the last without
    following a link (so a part swapped for a link meanwhile is refused, not followed); missing
    parts are created with ``create``."""
    fd = os.open(base, os.O_RDONLY | _DIRECTORY | _CLOEXEC)  # the root itself may be a link
    try:
        current = base
        for part in parts:
            current = current / part
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, 0o777, dir_fd=fd)
            try:
                child = os.open(part, os.O_RDONLY | _DIRECTORY | _NOFOLLOW | _CLOEXEC, dir_fd=fd)
            except OSError as e:
                if e.errno in (errno.ELOOP, errno.ENOTDIR):
                    if stat.S_ISLNK(_lmode(current)):
                        raise _link_error(current, root) from None
                    raise UnsafePathError(
                        f"{plain(str(current))}: expected a directory in {plain(str(root))}"
                    ) from None
                raise
            os.close(fd)
            fd = child
    except BaseException:
        os.close(fd)
        raise
    return fd


def _pinned(fd: int, fallback: Path) -> Path:
    """A path that opens the file open as ``fd`` itself (/proc/self/fd/N, where the system has it:
    no later swap of a name or a folder can redirect it), else ``fallback``."""
    pinned = Path(f"/proc/self/fd/{fd}")
    return pinned if pinned.exists() else fallback


def make_dirs(path: str | Path, root: str | Path) -> Path:
    """Create the directory ``path`` under ``root`` and the missing ones between (the mode
    ``Path.mkdir`` gives), refusing links and non-directories on the way."""
    base, parts = _parts(path, root)
    base.mkdir(parents=True, exist_ok=True)
    os.close(_dir_fd(base, parts, root, create=True))
    return Path(root).joinpath(*parts)


@contextlib.contextmanager
def atomic_path(path: str | Path, root: str | Path | None = None) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to (a new name created exclusively: never a
    link); when the block ends it gets :func:`file_mode` and replaces ``path`` (a link there is
    replaced, not followed); if the block fails it is removed. With ``root``: ``path`` is under it,
    the folders on the way are opened without following links, and the temporary file is written
    and renamed within the folder so opened (a folder swapped for a link meanwhile changes
    nothing); a link at ``path`` itself is refused."""
    if root is None:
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
        return
    base, parts = _parts(path, root)
    if not parts:
        raise UnsafePathError(f"{plain(str(path))}: names the folder {plain(str(root))} itself, not a file in it")
    dfd = _dir_fd(base, parts[:-1], root)
    try:
        name = parts[-1]
        with contextlib.suppress(FileNotFoundError):
            if stat.S_ISLNK(os.stat(name, dir_fd=dfd, follow_symlinks=False).st_mode):
                raise _link_error(base.joinpath(*parts), root)
        tmp_name = f".{name}.{secrets.token_hex(6)}.tmp"
        fd = os.open(tmp_name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o600, dir_fd=dfd)
        try:
            # the writer reopens the file itself (/proc/self/fd/N), not its name: a name swapped
            # for a link meanwhile is not followed, and the rename checks that it is still the file
            yield _pinned(fd, base.joinpath(*parts[:-1], tmp_name))
            os.fchmod(fd, file_mode())
            if not os.path.samestat(os.fstat(fd), os.stat(tmp_name, dir_fd=dfd, follow_symlinks=False)):
                where = plain(str(base.joinpath(*parts)))
                raise UnsafePathError(f"{where}: its temporary file was replaced while it was written")
            os.replace(tmp_name, name, src_dir_fd=dfd, dst_dir_fd=dfd)
        except BaseException:
            with contextlib.suppress(OSError):
                if os.path.samestat(os.fstat(fd), os.stat(tmp_name, dir_fd=dfd, follow_symlinks=False)):
                    os.unlink(tmp_name, dir_fd=dfd)
            raise
        finally:
            os.close(fd)
    finally:
        os.close(dfd)


def write_text(path: str | Path, text: str, root: str | Path) -> Path:
    """Write ``text`` (UTF-8) to ``path`` under ``root``, whole (:func:`atomic_path`)."""
    with atomic_path(path, root) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return inside(path, root)


def _lmode(path: Path) -> int:
    try:
        return os.lstat(path).st_mode
    except OSError:
        return 0


def _open_file(path: str | Path, root: str | Path, flags: int, single: bool) -> int:
    """``os.open`` of the regular file ``path`` under ``root`` through no link (and, with
    ``single``, with no other hard link: its writes could land in another file)."""
    base, parts = _parts(path, root)
    if not parts:
        raise UnsafePathError(f"{plain(str(path))}: names the folder {plain(str(root))} itself, not a file in it")
    full = base.joinpath(*parts)
    dfd = _dir_fd(base, parts[:-1], root)
    try:
        try:
            fd = os.open(parts[-1], flags | _NOFOLLOW | _CLOEXEC | _NONBLOCK, 0o666, dir_fd=dfd)
        except OSError as e:
            mode = _lmode(full)
            if stat.S_ISLNK(mode):
                raise _link_error(full, root) from e
            if mode and not stat.S_ISREG(mode):
                raise UnsafePathError(f"{plain(str(full))}: not a regular file") from e
            raise
    finally:
        os.close(dfd)
    st = os.fstat(fd)
    problem = (
        "not a regular file"
        if not stat.S_ISREG(st.st_mode)
        else "has other hard links"
        if single and st.st_nlink > 1
        else ""
    )
    if problem:
        os.close(fd)
        raise UnsafePathError(f"{plain(str(full))}: {problem}; redopt does not write into it")
    if _NONBLOCK:
        os.set_blocking(fd, True)
    return fd


def open_append(path: str | Path, root: str | Path) -> IO[str]:
    """``path`` under ``root`` opened to append text (created if missing; never through a link)."""
    fd = _open_file(path, root, os.O_WRONLY | os.O_APPEND | os.O_CREAT, single=True)
    return os.fdopen(fd, "a", encoding="utf-8")


def open_lock(path: str | Path, root: str | Path) -> int:
    """A descriptor of the lock file ``path`` under ``root``, read-write (created if missing, with
    the mode of every output file; never through a link or into a file with other hard links)."""
    return _open_file(path, root, os.O_RDWR | os.O_CREAT, single=True)


def open_read(path: str | Path, root: str | Path, limit: int, what: str = "file") -> IO[bytes]:
    """The regular file ``path`` under ``root``, open for reading, of at most ``limit`` bytes
    (opened through no link and without blocking on a FIFO, then checked by its descriptor, so a
    swap after a check cannot slip a FIFO or a link in; UnsafePathError otherwise,
    FileNotFoundError if it does not exist). Give it to a library that takes a file object."""
    fd = _open_file(path, root, os.O_RDONLY, single=False)
    size = os.fstat(fd).st_size
    if size > limit:
        os.close(fd)
        raise UnsafePathError(f"{plain(str(path))}: {size} bytes, more than a redopt {what} may have ({limit})")
    return os.fdopen(fd, "rb")


def read_bytes(path: str | Path, root: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` under ``root`` (:func:`open_read`)."""
    with open_read(path, root, limit, what) as f:
        return f.read(limit + 1)[:limit]


def remove(path: str | Path, root: str | Path) -> None:
    """Delete ``path`` under ``root``: a file, or a directory and what it holds (a link below it is
    removed, never followed); nothing if it does not exist; a link at ``path`` is refused."""
    base, parts = _parts(path, root)
    if not parts:
        raise UnsafePathError(f"{plain(str(path))}: redopt does not delete the folder {plain(str(root))} itself")
    try:
        dfd = _dir_fd(base, parts[:-1], root)
    except FileNotFoundError:
        return
    try:
        try:
            mode = os.stat(parts[-1], dir_fd=dfd, follow_symlinks=False).st_mode
        except FileNotFoundError:
            return
        if stat.S_ISLNK(mode):
            raise _link_error(base.joinpath(*parts), root)
        if stat.S_ISDIR(mode):
            shutil.rmtree(parts[-1], dir_fd=dfd)
        else:
            os.unlink(parts[-1], dir_fd=dfd)
    finally:
        os.close(dfd)


def no_links(path: str | Path, root: str | Path) -> Path:
    """``path`` under ``root`` checked with :func:`inside`, and, if it is a folder, each entry in it
    (one level): to refuse a planted link before anything is written, not at the write that meets it."""
    full = inside(path, root)
    if stat.S_ISDIR(_lmode(full)):
        with os.scandir(full) as entries:
            for entry in entries:
                if entry.is_symlink():
                    raise _link_error(Path(entry.path), root)
    return full
