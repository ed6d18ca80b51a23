"""The rules of a results directory's folder: a run goes into a new or empty one; ``resume``
continues one; ``force`` starts over, deleting what redopt wrote there (the table, journal,
provenance, suite copy, run folders, parts, report, figures, reproduction) and nothing else: a folder that
holds other files is refused."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from ..errors import ConfigError
from ..files import inside, no_links, remove
from .results import CSV_FILE, JOURNAL_FILE, PARTS_DIR, RESULTS_FILE, has_results

__all__ = ["check_out_dir", "check_no_links", "own_entries", "described", "start_over"]

_OWN_FILES = (RESULTS_FILE, CSV_FILE, JOURNAL_FILE, "provenance.json", "suite.toml", "report.md", ".lock")
_OWN_DIRS = {  # what redopt writes in each of its folders of a results directory
    "runs": None,  # run folders: checked by _run_folder
    PARTS_DIR: (".parquet",),  # rows finished since the table was compacted (and parts being written)
    "figures": (".png",),
    "reproduction": (".png", ".md"),
    ".dask-scratch": (),  # a local Dask cluster's scratch space: anything
}
_TEMPORARY = re.compile(r"^\..+\.tmp$|^\.probe\.\d+$")  # a write cut short (atomic writes, the probe)


def own_entries(out: Path) -> list[Path]:
    """The entries of the results directory ``out`` that redopt wrote (what ``force`` deletes);
    ConfigError naming the others if it holds anything else."""
    own, other = [], []
    for entry in sorted(out.iterdir()):
        name = entry.name
        if entry.is_dir() and not entry.is_symlink() and name in _OWN_DIRS:
            kinds = _OWN_DIRS[name]
            contents = sorted(entry.iterdir())
            if name == "runs":
                stray = [f for f in contents if not _run_folder(f)]
            else:
                stray = [f for f in contents if kinds and not (_plain_file(f) and (f.suffix in kinds or _temporary(f)))]
            if stray:
                other.extend(stray)
            else:
                own.append(entry)
        elif _plain_file(entry) and (name in _OWN_FILES or _TEMPORARY.match(name)):
            own.append(entry)
        else:
            other.append(entry)
    if other:
        shown = ", ".join(str(p.relative_to(out)) for p in other[:5]) + (
            f" and {len(other) - 5} more" if len(other) > 5 else ""
        )
        raise ConfigError(
            f"--force {out}: holds files redopt did not write ({shown}); --force deletes only redopt's own: "
            "move them away or choose another --out"
        )
    return own


def _plain_file(f: Path) -> bool:
    """Whether ``f`` is a regular file and not a link (redopt writes no links)."""
    return f.is_file() and not f.is_symlink()


def _temporary(f: Path) -> bool:
    return bool(_TEMPORARY.match(f.name))


def _run_folder(folder: Path) -> bool:
    """Whether ``folder`` is a run folder redopt wrote (run.npz, run.json, temporary files)."""
    return (
        folder.is_dir()
        and not folder.is_symlink()
        and all(
            _plain_file(f) and (f.name in ("run.npz", "run.json") or _TEMPORARY.match(f.name)) for f in folder.iterdir()
        )
    )


def described(out: Path, entries: list[Path]) -> str:
    """What ``entries`` of ``out`` are, in one line: ``results.parquet, runs/ (6 run folders)``."""
    parts = []
    for e in entries:
        if e.name == ".lock":
            continue
        if e.is_dir():
            n = sum(1 for _ in e.iterdir())
            parts.append(f"{e.name}/ ({n} {'run folder' if e.name == 'runs' else 'file'}{'s' if n != 1 else ''})")
        else:
            parts.append(e.name)
    return ", ".join(parts)


def _nonempty(out: Path) -> list[Path]:
    """The entries of ``out`` (none if it does not exist), the lock file aside."""
    if not out.is_dir():
        return []
    return [e for e in sorted(out.iterdir()) if e.name != ".lock"]


def check_no_links(out: Path) -> None:
    """UnsafePathError if one of the names redopt writes in ``out`` (its files and folders, and the
    run folders under ``runs/``) is a symbolic link: checked before a run writes anything."""
    names = [*_OWN_FILES, *_OWN_DIRS]
    for name in names:
        inside(name, out)
    runs = out / "runs"
    if runs.is_dir() and not runs.is_symlink():
        with os.scandir(runs) as entries:
            for e in entries:
                no_links(Path("runs") / e.name, out)  # the folder itself, and its run.json and run.npz


def check_out_dir(out: Path, resume: bool, force: bool) -> list[Path]:
    """What ``force`` would delete in ``out`` (ConfigError when a run must not go there: ``out``
    holds anything, ``resume`` and ``force`` aside)."""
    if resume and force:
        raise ConfigError("--force and --resume: choose one (--force starts over, --resume continues)")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    entries = _nonempty(out)
    if entries:
        check_no_links(out)
    if resume or not entries:
        return []
    if force:
        return own_entries(out)
    if has_results(out):
        raise ConfigError(
            f"{out}: already holds results; pass --resume to continue them, --force to delete them and start "
            "over, or choose another --out"
        )
    raise ConfigError(
        f"--out {out}: exists and is not empty ({described(out, entries[:5])}"
        f"{', ...' if len(entries) > 5 else ''}); choose another --out (--force deletes only what redopt wrote)"
    )


def start_over(out: Path, talk: bool) -> None:
    """Delete what redopt wrote in ``out`` (the caller holds its lock, which stays), saying so on
    stderr when ``talk``; ConfigError, deleting nothing, if it holds anything else."""
    doomed = [e for e in own_entries(out) if e.name != ".lock"]
    if not doomed:
        return
    if talk:
        print(f"--force: deleting what redopt wrote in {out}: {described(out, doomed)}", file=sys.stderr)
    for entry in doomed:
        remove(entry.name, out)
