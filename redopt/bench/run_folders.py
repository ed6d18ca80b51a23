"""The run folders of a results directory: ``runs/SCENARIO-RESOLVER-sSEED-<case_id>/`` (``run.npz``,
``run.json``; ``runs/<case_id>/`` in directories written before the folders had names), found by a
case id or a unique prefix of one: what the harness writes, the report and the viewer read."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..files import inside
from ..run import Run
from .case import CASE_ID

__all__ = ["run_folder_name", "run_folder", "run_folder_of", "load_run"]


def run_folder_name(row: dict[str, Any]) -> str:
    """The folder under ``runs/`` of a case's log: ``SCENARIO-RESOLVER-sSEED-<case_id>``, e.g.
    ``cluttered-qp-s0-6f1c0e2a9b3d4c5e`` (the names are safe path parts, checked at load time)."""
    return f"{row['scenario']}-{row['resolver']}-s{row['seed']}-{row['case_id']}"


class _Folders:
    """The run folders of the last ``runs/`` directory scanned, by case id (one directory kept, so
    that loading every log of a results directory scans it once)."""

    def __init__(self) -> None:
        self.runs: Path | None = None
        self.by_id: dict[str, Path] = {}

    def find(self, runs: Path, case_id: str) -> Path | None:
        found = self.by_id.get(case_id) if runs == self.runs else None
        if found is not None and found.is_dir():
            return found
        self.runs, self.by_id = runs, {}
        with os.scandir(inside(runs.name, runs.parent)) as entries:
            for e in entries:
                if e.is_dir(follow_symlinks=False) or e.is_symlink():  # a link: found, then refused
                    self.by_id[e.name.rsplit("-", 1)[-1]] = Path(e.path)
        return self.by_id.get(case_id)


_FOLDERS = _Folders()


def run_folder(directory: str | Path, case_id: str) -> Path:
    """The folder of case ``case_id``'s log in a results directory: ``runs/...-<case_id>/``, or
    ``runs/<case_id>/`` in a directory written before the folders had names (ConfigError if none)."""
    if not CASE_ID.fullmatch(case_id):
        raise ConfigError(f"case id {case_id[:80]!r}: expected 16 hexadecimal digits (a column of results.csv)")
    runs = inside("runs", directory)
    if (runs / case_id).is_dir():
        return inside(case_id, runs)
    found = None
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        found = _FOLDERS.find(runs, case_id)
    if found is None:
        raise ConfigError(f"{runs}: no run folder of case {case_id!r} (runs/...-{case_id}/)")
    return inside(found.name, runs)


def run_folder_of(directory: str | Path, prefix: str) -> Path:
    """The run folder of the one case whose id is ``prefix`` or starts with it (what a user types
    after a results directory); ConfigError if none or several do."""
    if not prefix.strip():
        raise ConfigError(f"{directory}: CASE_ID: expected a case id or a prefix of one, got {prefix!r}")
    runs = inside("runs", directory)  # a link planted there is refused, not followed
    folders = {p.name.rsplit("-", 1)[-1]: p for p in sorted(runs.iterdir()) if p.is_dir() or p.is_symlink()}
    if prefix in folders:
        return folders[prefix]
    found = [cid for cid in folders if cid.startswith(prefix)]
    if len(found) == 1:
        return folders[found[0]]
    if not found:
        raise ConfigError(f"{directory}: no case id starts with {prefix!r} ({len(folders)} run folders in runs/)")
    shown = ", ".join(sorted(found)[:5]) + (", ..." if len(found) > 5 else "")
    raise ConfigError(f"{directory}: {len(found)} case ids start with {prefix!r} ({shown}); give more of it")


def load_run(directory: str | Path, case_id: str) -> Run:
    """The per-step log of one case of a results directory."""
    return Run.load(run_folder(directory, case_id), root=directory)
