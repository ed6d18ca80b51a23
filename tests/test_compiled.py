"""The compile cache as untrusted ground (redopt.compiled; docs/reliability.md, Untrusted ground):
created private whatever the umask; a cache or entry that others could have written is refused; a
library is loaded only if it is the one built (its recorded SHA-256), else rebuilt once with a note;
no write follows a link planted there; compiles leave no build folder behind, and those that a
killed compile left are swept. A planted library carries a constructor that leaves a marker file
if it is ever loaded."""

from __future__ import annotations

import os
import subprocess
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from redopt import compiled

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (or REDOPT_COMPILE=0)")

_PLANTED = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
    const char *path = getenv("REDOPT_TEST_MARKER");
    FILE *f = path ? fopen(path, "w") : NULL;
    if (f) { fputs("the planted library ran\n", f); fclose(f); }
}
"""


@pytest.fixture
def cache(monkeypatch, tmp_path) -> Path:
    monkeypatch.delenv("REDOPT_COMPILE", raising=False)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("REDOPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("REDOPT_TEST_MARKER", str(tmp_path / "marker"))
    return tmp_path / "cache" / "casadi"


@pytest.fixture
def planted(tmp_path) -> Path:
    """A shared library whose constructor writes the marker file."""
    c = tmp_path / "planted.c"
    c.write_text(_PLANTED)
    lib = tmp_path / "planted.so"
    subprocess.run([compiled.compiler() or "gcc", "-shared", "-fPIC", str(c), "-o", str(lib)], check=True)
    return lib


def _function(name: str = "sq") -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.sumsqr(x)])


def _fast(notes: list[str] | None = None) -> compiled.FastFunction:
    sink = notes.append if notes is not None else None
    with compiled.notes_to(sink), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return compiled.fast(_function())


def _library(cache: Path) -> Path:
    (library,) = cache.glob("*.so")
    return library


def test_the_cache_is_created_private_under_a_permissive_umask(cache):
    old = os.umask(0o002)
    try:
        f = _fast()
    finally:
        os.umask(old)
    assert f.compiled and f(np.array([1.0, 2.0, 2.0]))[0][0] == 9.0
    for folder in (cache, cache.parent):
        assert oct(folder.stat().st_mode & 0o777) == oct(0o700)
    library = _library(cache)
    assert not library.stat().st_mode & 0o022
    assert (library.parent / (library.name + ".sha256")).read_text().strip() == compiled.digest(library)


def test_a_cache_others_may_write_is_refused_and_nothing_in_it_loaded(cache, planted, tmp_path):
    _fast()
    library = _library(cache)
    planted_bytes = planted.read_bytes()
    library.write_bytes(planted_bytes)
    (library.parent / (library.name + ".sha256")).write_text(compiled.digest(library) + "\n")  # a forged record
    cache.chmod(0o777)
    with pytest.warns(UserWarning, match="not using the compile cache: .* writable by others"):
        f = compiled.fast(_function())
    assert not f.compiled and f(np.array([1.0, 2.0, 2.0]))[0][0] == 9.0  # CasADi's VM, the same numbers
    assert not (tmp_path / "marker").exists() and library.read_bytes() == planted_bytes


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="changing a file's owner needs root")
def test_an_entry_of_another_user_is_refused(cache, planted, tmp_path):
    _fast()
    library = _library(cache)
    library.write_bytes(planted.read_bytes())
    record = library.parent / (library.name + ".sha256")
    record.write_text(compiled.digest(library) + "\n")
    os.chown(library, 65534, 65534)
    with pytest.warns(UserWarning, match="belongs to user id 65534"):
        assert not compiled.fast(_function()).compiled
    assert not (tmp_path / "marker").exists()


def test_a_library_not_the_one_built_is_rebuilt_once_not_loaded(cache, planted, tmp_path):
    _fast()
    library = _library(cache)
    library.write_bytes(planted.read_bytes())  # another library under the expected name, no matching record
    notes: list[str] = []
    f = _fast(notes)
    assert f.compiled and f(np.array([1.0, 2.0, 2.0]))[0][0] == 9.0
    assert not (tmp_path / "marker").exists()
    assert any("unusable" in n and "truncated or replaced" in n for n in notes), notes
    again: list[str] = []
    assert _fast(again).compiled and again == []  # rebuilt once: the next process loads it silently


@pytest.mark.parametrize("damage", ["truncated", "empty", "no record"])
def test_a_damaged_library_is_rebuilt_once_with_a_note(cache, damage):
    _fast()
    library = _library(cache)
    record = library.parent / (library.name + ".sha256")
    if damage == "truncated":
        library.write_bytes(library.read_bytes()[:200])
    elif damage == "empty":
        library.write_bytes(b"")
    else:
        record.unlink()
    notes: list[str] = []
    f = _fast(notes)
    assert f.compiled and f(np.array([3.0, 0.0, 4.0]))[0][0] == 25.0
    assert len([n for n in notes if "rebuilding it" in n]) == 1
    assert record.read_text().strip() == compiled.digest(library)


def test_writes_into_the_cache_follow_no_link(cache, tmp_path):
    notes: list[str] = []
    _fast(notes)
    library = _library(cache)
    lock = library.with_suffix(".lock")
    for f in cache.iterdir():
        f.unlink()
    outside = tmp_path / "outside"
    outside.mkdir()
    lock.symlink_to(outside / "created-through-the-lock")  # a dangling link at the lock's name
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        f = compiled.fast(_function())
    assert not f.compiled  # refused (one warning), not written through
    assert list(outside.iterdir()) == []


def test_compiles_leave_no_build_folder_and_sweep_those_of_dead_processes(cache, monkeypatch, tmp_path):
    tmp = tmp_path / "tmpdir"
    tmp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    cache.mkdir(parents=True, mode=0o700)
    cache.parent.chmod(0o700)
    dead = cache / ".build-999999999-abc"  # no process has this PID
    dead.mkdir()
    (dead / "kernel.c").write_text("int x;")
    mine = cache / f".build-{os.getpid()}-live"
    mine.mkdir()
    assert _fast().compiled
    assert not dead.exists() and mine.exists()  # a live compile's folder stays
    assert list(tmp.iterdir()) == []  # nothing generated or compiled in $TMPDIR
    assert [p.name for p in cache.iterdir() if p.name.startswith(".build-")] == [mine.name]


@pytest.mark.parametrize("which", ["library", "record"])
def test_a_fifo_in_the_cache_is_refused_not_waited_on(cache, which):
    _fast()
    library = _library(cache)
    target = library if which == "library" else library.parent / (library.name + ".sha256")
    target.unlink()
    os.mkfifo(target, 0o600)
    code = (
        "import warnings, casadi as ca; from redopt import compiled\n"
        "x = ca.SX.sym('x', 3)\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    f = compiled.fast(ca.Function('sq', [x], [ca.sumsqr(x)]))\n"
        "print(f.compiled, any('not a regular file' in str(m.message) for m in w))\n"
    )
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=os.environ)
    assert done.stdout.split() == ["False", "True"], done.stderr[-500:]


def test_a_build_folder_named_by_no_pid_is_left_alone(cache):
    cache.mkdir(parents=True, mode=0o700)
    cache.parent.chmod(0o700)
    odd = cache / ".build-99999999999999999999999-x"
    odd.mkdir()
    assert _fast().compiled and odd.exists()
