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

from ..errors import ConfigError
from ..files import plain, read_bytes
from ..limits import check_name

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


MAX_BYTES = 1 << 26
"""[B] The largest provenance.json read (a segment takes about a kilobyte)."""


def read_segments(directory: Path) -> list[dict[str, Any]]:
    """The provenance records of a results directory, oldest first ([] if none or unreadable;
    UnsafePathError for a link, FIFO or device in its place). What they say becomes report text,
    so each is cleaned as it is read (:func:`_clean`)."""
    try:
        data = json.loads(read_bytes("provenance.json", directory, MAX_BYTES, "provenance.json"))
    except (OSError, ValueError, RecursionError) as e:
        if isinstance(e, ConfigError):
            raise
        return []
    if isinstance(data, dict):  # written before segments existed
        data = [data]
    return [_clean(d) for d in data if isinstance(d, dict)] if isinstance(data, list) else []


_MAX_TEXT = 500


def _clean(segment: dict[str, Any]) -> dict[str, Any]:
    """A segment whose strings hold no control characters (a line break in one would start a line
    of its own in report.md) and at most :data:`_MAX_TEXT` characters, whose ``suite_name`` is a
    name a suite could have (:func:`redopt.limits.check_name`; dropped otherwise) and whose
    ``versions`` is a table of strings."""

    def text(x: Any) -> Any:
        if isinstance(x, str):
            return plain(x)[:_MAX_TEXT]
        if isinstance(x, list):
            return [text(v) for v in x[:100]]
        if isinstance(x, dict):
            return {text(str(k)): text(v) for k, v in list(x.items())[:100]}
        return x

    out = {text(str(k)): text(v) for k, v in segment.items()}
    if not isinstance(out.get("suite_name"), str) or check_name(out["suite_name"]) is not None:
        out.pop("suite_name", None)
    if not isinstance(out.get("versions"), dict):
        out.pop("versions", None)
    return out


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
