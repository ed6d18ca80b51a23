"""CasADi functions compiled to C (gcc) once per machine and called through CasADi's buffer API.

``fast(f)`` generates C for the CasADi Function ``f``, compiles it with the C compiler into a
cache directory (``$REDOPT_CACHE``, else ``~/.cache/redopt``), keyed by a hash of the source, and
returns a :class:`FastFunction`: inputs and outputs are preallocated numpy arrays bound to the
function's memory, so a call costs the arithmetic and no conversion of its arguments. Without a
compiler (or with ``REDOPT_COMPILE=0``) the same interface runs CasADi's virtual machine after one
warning. docs/world.md (The geometry kernel) gives the measured call costs of both.

A compile (a cache miss) is announced in one line, ``compiling the geometry kernel for 'cluttered',
code 1a2b3c4d (once; cached in ~/.cache/redopt/casadi)``, naming what is compiled by the ``label``
its creator gave and the code's key (perturbed instances of one scene each have their own); a
cache hit says nothing. The line goes to stderr (through ``tqdm.write`` when tqdm is loaded,
so that a progress bar stays whole), or to the function installed by :func:`notes_to` (a bench
worker sends it to its parent; ``notes_to(None)`` drops it). Processes that need the same function
at the same time compile it once: the others wait for it (a lock per cached file) and say nothing.

The cache is trusted only as far as it is private: it is created with mode 0700, and a cache
directory or entry that is a link, belongs to another user or is writable by others is refused
(a warning; CasADi's VM runs). Each library is loaded only if it hashes (SHA-256) to what was
recorded beside it when it was built (``NAME.so.sha256``); one that does not (truncated, replaced,
or built by a redopt that kept no record) is rebuilt once, with a note saying why. Compiles run in
a private folder of the cache (``.build-<pid>-*``); one left by a killed process is removed by the
next compile.

The arrays a call returns are the function's own buffers: the next call overwrites them.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .files import UnsafePathError, open_lock, read_bytes

__all__ = [
    "FastFunction",
    "fast",
    "compiled",
    "compiled_nlpsol",
    "cache_dir",
    "private_cache",
    "UnsafeCacheError",
    "compile_library",
    "compile_seconds",
    "compiler",
    "notes_to",
    "notes_dropped",
    "note",
    "digest",
]

Array = NDArray[np.float64]
_FLAGS = ("-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled functions are kept: ``$REDOPT_CACHE`` or ``~/.cache/redopt``."""
    root = os.environ.get("REDOPT_CACHE") or Path.home() / ".cache" / "redopt"
    return Path(root) / "casadi"


class _CompileClock:
    """Seconds this process has spent running the C compiler (the harness checks that no timed
    case shares the machine with a compile)."""

    def __init__(self) -> None:
        self.seconds = 0.0


_CLOCK = _CompileClock()


def compile_seconds() -> float:
    """Total wall time [s] this process has spent in the C compiler so far."""
    return _CLOCK.seconds


Note = Callable[[str], None]


def _to_stderr(text: str) -> None:
    """Print ``text`` on stderr, above any tqdm bar of this process (which tqdm then redraws)."""
    tqdm = sys.modules.get("tqdm")
    if tqdm is not None:
        tqdm.tqdm.write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr, flush=True)


class _Notes:
    """Where this process's one-line notes on compiling go (stderr unless :func:`notes_to` says)."""

    def __init__(self) -> None:
        self.sink: Note | None = _to_stderr


_NOTES = _Notes()


@contextlib.contextmanager
def notes_to(sink: Note | None) -> Iterator[None]:
    """Send the notes on compiling to ``sink`` (None: drop them) within the block."""
    saved, _NOTES.sink = _NOTES.sink, sink
    try:
        yield
    finally:
        _NOTES.sink = saved


def note_sink() -> Note | None:
    """Where notes go here now (None: dropped)."""
    return _NOTES.sink


def notes_dropped() -> bool:
    """Whether notes are dropped here (``notes_to(None)``)."""
    return _NOTES.sink is None


def note(text: str) -> None:
    """Pass one line to the current sink (see :func:`notes_to`)."""
    if _NOTES.sink is not None:
        _NOTES.sink(text)


def _shown(path: Path) -> str:
    """``path`` with the home directory written ``~``."""
    try:
        return str(Path("~") / path.relative_to(Path.home()))
    except ValueError:
        return str(path)


@contextlib.contextmanager
def _exclusive(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (created; never through a link), released when the block
    ends or the process dies; no lock where fcntl does not exist."""
    try:
        import fcntl
    except ImportError:  # not POSIX: parallel compiles of one function stay possible (and harmless)
        yield
        return
    fd = open_lock(path.name, path.parent)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def compiler() -> str | None:
    """The C compiler functions are compiled with (``$CC``, else gcc, else cc), or None when there
    is none or ``REDOPT_COMPILE=0`` (CasADi's virtual machine runs them then)."""
    if os.environ.get("REDOPT_COMPILE", "1") == "0":
        return None
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


class UnsafeCacheError(OSError):
    """The cache directory (or an entry in it) is not this user's own, or others may write to it:
    a library there could be anyone's, and loading one runs its code."""


def _check_private(path: Path, what: str, directory: bool = False) -> None:
    """UnsafeCacheError unless ``path`` is a regular file (a directory with ``directory``), no link,
    owned by this user and not writable by others."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise UnsafeCacheError(f"{what} {path} is a symbolic link")
    if not (stat.S_ISDIR(st.st_mode) if directory else stat.S_ISREG(st.st_mode)):
        raise UnsafeCacheError(f"{what} {path} is not a {'directory' if directory else 'regular file'}")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise UnsafeCacheError(f"{what} {path} belongs to user id {st.st_uid}, not to you ({os.getuid()})")
    if st.st_mode & 0o022:
        raise UnsafeCacheError(f"{what} {path} is writable by others (mode {stat.S_IMODE(st.st_mode):04o})")


def private_cache() -> Path:
    """The cache directory (:func:`cache_dir`), created with mode 0700 where missing (whatever the
    umask); UnsafeCacheError if it is not this user's own or others may write to it."""
    d = cache_dir()
    missing = []
    for folder in (d, *d.parents):
        if os.path.lexists(folder):
            break
        missing.append(folder)
    for folder in reversed(missing):
        with contextlib.suppress(FileExistsError):
            os.mkdir(folder, 0o700)
    _check_private(d, "the compile cache", directory=True)
    return d


class _CacheWarned:
    """The cache directories this process has warned about (once each)."""

    def __init__(self) -> None:
        self.dirs: set[str] = set()


_CACHE_WARNED = _CacheWarned()


def _refuse_cache(error: Exception) -> None:
    key = str(cache_dir())
    if key not in _CACHE_WARNED.dirs:
        _CACHE_WARNED.dirs.add(key)
        warnings.warn(
            f"redopt.compiled: not using the compile cache: {error}; compiled code is neither loaded from it nor "
            "written to it, so CasADi's VM runs (make it yours alone, e.g. chmod 700, or point REDOPT_CACHE at a "
            "folder of your own)",
            stacklevel=3,
        )


@contextlib.contextmanager
def _scratch(cache: Path | None) -> Iterator[Path]:
    """A private folder to generate and compile in, removed when the block ends: in the cache
    (``.build-<pid>-*``, so that one left by a killed process is found and removed by the next
    compile, :func:`_sweep`) or, without one, in the system's temporary folder."""
    if cache is None:
        with tempfile.TemporaryDirectory(prefix="redopt-build-") as tmp:
            yield Path(tmp)
        return
    folder = Path(tempfile.mkdtemp(dir=cache, prefix=f".build-{os.getpid()}-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


_STALE_AGE = 3600.0
"""[s] A temporary file in the cache older than this is left over from a write cut short."""


def _sweep(cache: Path) -> None:
    """Remove what compiles cut short left in the cache: build folders of processes that are gone,
    and temporary files older than :data:`_STALE_AGE`."""
    now = time.time()
    for entry in cache.iterdir():
        name = entry.name
        with contextlib.suppress(OSError, ValueError, OverflowError):  # a name that is no PID: left alone
            if name.startswith(".build-") and not _alive(int(name.split("-")[1])):
                shutil.rmtree(entry, ignore_errors=True)
            elif name.endswith(".tmp") and now - entry.lstat().st_mtime > _STALE_AGE:
                entry.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def digest(path: Path) -> str:
    """The SHA-256 of a file, hex (what a cached library's ``.sha256`` record holds)."""
    h = hashlib.sha256()
    with open(path, "rb", opener=lambda p, flags: os.open(p, flags | getattr(os, "O_NONBLOCK", 0))) as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _hash_file(target: Path) -> Path:
    """Where the hash of the cached library ``target`` is recorded when it is built."""
    return target.with_name(target.name + ".sha256")


def _damage(target: Path) -> str | None:
    """Why the cached library ``target`` may not be loaded (None: it may): no record of its hash,
    a hash that differs (truncated or replaced since it was built), or an entry that is not this
    user's own (UnsafeCacheError)."""
    record = _hash_file(target)
    _check_private(target, "the cached library")
    try:
        _check_private(record, "the hash record")
        recorded = read_bytes(record.name, record.parent, 1024, "hash record").decode("ascii").strip()
    except (FileNotFoundError, UnicodeDecodeError):
        return "no record of the hash it was built with"
    size = target.stat().st_size
    if digest(target) != recorded:
        return f"{size} bytes whose hash is not the one recorded at its build: truncated or replaced"
    return None


def compile_library(source: str, stem: str, optimise: str = "-O2", label: str | None = None) -> Path | None:
    """Compile C ``source`` to a shared library in the cache (reused when it is the one that was
    built, by the hash recorded then; rebuilt once, with a note, when not); None, with a warning,
    when there is no compiler, the compile failed, or the cache is not private
    (:func:`private_cache`). ``optimise``: the gcc -O flag; ``label``: what is compiled, in
    words, for the one line that announces a compile (default: the stem)."""
    cc = compiler()
    if cc is None:
        return None
    flags = (optimise, *_FLAGS)
    key = hashlib.sha256((source + cc + " ".join(flags)).encode()).hexdigest()[:20]
    what = label or repr(stem)
    try:
        cache = private_cache()
    except OSError as e:
        if isinstance(e, UnsafeCacheError):
            _refuse_cache(e)
        else:
            warnings.warn(f"redopt.compiled: {stem} not compiled ({e}); using CasADi's VM", stacklevel=2)
        return None
    target = cache / f"{stem}_{key}.so"
    try:
        if os.path.lexists(target) and _damage(target) is None:
            return target
        with _exclusive(cache / f"{stem}_{key}.lock"):
            damage = _damage(target) if os.path.lexists(target) else None
            if os.path.lexists(target) and damage is None:  # another process compiled it while this one waited
                return target
            _sweep(cache)
            if damage is not None:
                note(f"{what}: its cached library {_shown(target)} is unusable ({damage}); rebuilding it")
            # the code's key tells apart kernels of one scene's perturbed instances (one each)
            note(f"compiling {what}, code {key[:8]} (once; cached in {_shown(cache)})")
            _build(cc, flags, source, stem, target, cache)
    except (UnsafeCacheError, UnsafePathError) as e:  # a link or another user's entry in it
        _refuse_cache(e)
        return None
    except OSError as e:  # no compiler that works, or a cache directory that cannot be written
        warnings.warn(f"redopt.compiled: {stem} not compiled ({e}); using CasADi's VM", stacklevel=2)
        return None
    return target


def _build(cc: str, flags: tuple[str, ...], source: str, stem: str, target: Path, cache: Path) -> None:
    """Run the compiler on ``source`` in a private folder of the cache, then move the library to
    ``target`` and record its hash (OSError if it fails)."""
    with _scratch(cache) as tmp:
        c_file = tmp / f"{stem}.c"
        c_file.write_text(source)
        built = tmp / f"{stem}.so"
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([cc, *flags, str(c_file), "-o", str(built), "-lm"], capture_output=True, text=True)
        finally:
            _CLOCK.seconds += time.perf_counter() - t0
        if proc.returncode != 0:
            raise OSError(f"{cc} failed: {proc.stderr.strip()[:200]}")
        built_digest = digest(built)
        os.chmod(built, 0o700)
        os.replace(built, target)  # atomic: a process without the lock (no fcntl) may read it
        fd, record = tempfile.mkstemp(dir=cache, prefix=f".{target.name}.", suffix=".tmp")  # 0600, a new name
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(built_digest + "\n")
        os.replace(record, _hash_file(target))


_warned = False


class FastFunction:
    """A CasADi Function with preallocated numpy inputs and outputs (dense, in CasADi's shapes).

    Call ``f(*inputs)`` with arrays of the input shapes; it returns the output arrays (views of the
    function's buffers, overwritten by the next call). ``compiled`` says whether C code runs.
    """

    def __init__(self, function: ca.Function, compiled: bool) -> None:
        self.function, self.compiled = function, compiled
        self._buffer, self._eval = function.buffer()
        self._in = [self._bind(function.sparsity_in(i), True, i) for i in range(function.n_in())]
        self._out = [self._bind(function.sparsity_out(i), False, i) for i in range(function.n_out())]

    def _bind(self, sparsity: ca.Sparsity, is_input: bool, i: int) -> Array:
        if not sparsity.is_dense():
            raise ValueError(
                f"redopt.compiled: {self.function.name()} has a sparse {'input' if is_input else 'output'} {i}"
            )
        rows, cols = sparsity.shape
        flat = np.zeros(rows * cols)
        if is_input:
            self._buffer.set_arg(i, memoryview(flat))  # type: ignore[call-arg, arg-type]
        else:
            self._buffer.set_res(i, memoryview(flat))  # type: ignore[call-arg, arg-type]
        view = flat.reshape(cols, rows).T  # CasADi stores column-major
        return view[:, 0] if cols == 1 else view

    @property
    def outputs(self) -> tuple[Array, ...]:
        """The output buffers (their contents change with every call)."""
        return tuple(self._out)

    def __call__(self, *args: Any) -> tuple[Array, ...]:
        for dst, src in zip(self._in, args, strict=True):
            dst[...] = src
        self._eval()
        return tuple(self._out)

    def stats(self) -> dict[str, Any]:
        """The statistics of the last call (e.g. an NLP solver's ``iter_count`` and ``success``)."""
        return self._buffer.stats()


def _source(functions: list[ca.Function], name: str) -> str:
    """C source of ``functions`` in one file ``name``.c (CasADi code generation, in a temporary
    directory: no change of the working directory)."""
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    try:
        cache: Path | None = private_cache()
    except OSError:
        cache = None
    with _scratch(cache) as tmp:
        cg.generate(str(tmp) + os.sep)
        return (tmp / f"{name}.c").read_text()


def compiled(function: ca.Function, label: str | None = None, optimise: str = "-O2") -> ca.Function | None:
    """``function`` as compiled C (an external Function, cached per machine), or None without a
    compiler. ``label``: what it is, in words (see :func:`compile_library`); ``optimise``: gcc's -O."""
    name = function.name()
    library = compile_library(_source([function], name), name, optimise, label=label or f"the CasADi function {name!r}")
    return None if library is None else _loaded(lambda: ca.external(name, str(library)), library)


def _loaded(load: Callable[[], ca.Function], library: Path) -> ca.Function | None:
    """``load()`` of a cached library, or None with a warning if CasADi cannot load it."""
    try:
        return load()
    except RuntimeError as e:
        warnings.warn(
            f"redopt.compiled: cannot load {_shown(library)} ({' '.join(str(e).split())[:160]}); using CasADi's VM "
            "(delete the file to rebuild it)",
            stacklevel=3,
        )
        return None


def compiled_nlpsol(
    solver: ca.Function, plugin: str, options: dict[str, Any], label: str | None = None
) -> ca.Function | None:
    """The NLP solver ``solver`` rebuilt from its functions compiled to C (objective, constraints
    and their derivatives, cached per machine), with ``options`` (Function-valued options, e.g.
    hess_lag, compiled too); None without a compiler. ``label``: what the NLP is, in words."""
    name = solver.name()
    label = label or f"the NLP {name!r}"
    # -O1: the generated NLP code runs as fast as with -O2 and compiles faster (docs/world.md)
    functions = [solver.oracle()] + [solver.get_function(f) for f in solver.get_function()]
    library = compile_library(_source(functions, f"{name}_nlp"), f"{name}_nlp", "-O1", label)
    if library is None:
        return None
    opts = {k: v for k, v in options.items() if k != "expand"}
    for key, value in options.items():
        if isinstance(value, ca.Function):
            external = compiled(value, f"{key} of {label}")
            if external is None:
                return None
            opts[key] = external
    return _loaded(lambda: ca.nlpsol(name, plugin, str(library), opts), library)


def warn_uncompiled() -> None:
    """Warn once per process that CasADi's VM runs instead of compiled C for want of a compiler
    (a compile that failed, or a cache refused, was warned of where it happened)."""
    global _warned
    if not _warned and compiler() is None:
        _warned = True
        warnings.warn(
            "redopt.compiled: no C compiler found (or REDOPT_COMPILE=0); CasADi's VM runs instead", stacklevel=2
        )


def fast(function: ca.Function, compile: bool = True, label: str | None = None, optimise: str = "-O2") -> FastFunction:
    """``function`` compiled (cached per machine) when ``compile`` and a C compiler allow, else on
    CasADi's virtual machine; see the module docstring. ``label``: what the function is, in words,
    for the line that announces a compile (e.g. "the geometry kernel for 'cluttered'");
    ``optimise``: gcc's -O flag (-O1 compiles large generated code several times faster)."""
    if compile:
        external = compiled(function, label, optimise)
        if external is not None:
            return FastFunction(external, True)
        warn_uncompiled()
    return FastFunction(function, False)
