"""What produced a set of results: versions, git commit, CPU, date, suite file hash, and how the
times were taken. ``provenance.json`` holds a list: one record per run segment (a first run and
every ``--resume``), appended, never overwritten."""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["provenance", "PACKAGES", "read_segments", "load_average"]

PACKAGES = (
    "redopt",
    "numpy",
    "scipy",
    "casadi",
    "python-fcl",
    "qpsolvers",
    "osqp",
    "daqp",
    "pandas",
    "pyarrow",
    "matplotlib",
    "dask",
    "distributed",
)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        # --no-optional-locks: a query must not rewrite the checkout's index
        git = ["git", "--no-optional-locks", "-C", str(here)]
        out = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run([*git, "status", "--porcelain"], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if out.returncode != 0:
        return "unknown"
    return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def load_average() -> float:
    """The 1-minute load average (NaN where the OS has none)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return float("nan")


def read_segments(directory: Path) -> list[dict[str, Any]]:
    """The provenance records of a results directory, oldest first ([] if none or unreadable)."""
    path = directory / "provenance.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    if isinstance(data, dict):  # written before segments existed
        return [data]
    return [d for d in data if isinstance(d, dict)] if isinstance(data, list) else []


def provenance(suite_source: str, suite_hash: str) -> dict[str, Any]:
    """A JSON-able record of the environment of a benchmark run."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "suite": suite_source,
        "suite_sha256": suite_hash,
        "git_commit": _commit(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu(),
        "cpu_count": os.cpu_count(),
        "versions": versions,
    }
