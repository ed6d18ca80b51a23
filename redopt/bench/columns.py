"""The columns of the results table, declared once: name, type and whether the value depends on
when, where and how a case ran. The metric columns come from :data:`redopt.metrics.METRICS`.
docs/benchmarks.md (Columns) defines each one.

The order is the order of ``results.parquet`` and ``results.csv``; the types map to pandas as
``str`` -> ``string``, ``int`` -> ``Int64`` (nullable), ``float`` -> ``float64``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..metrics import METRICS, Kind

__all__ = ["Column", "COLUMNS", "ROW_COLUMNS", "TIMING_COLUMNS", "PANDAS_DTYPES"]


@dataclass(frozen=True)
class Column:
    """One column of the results table."""

    name: str
    kind: Kind
    timing: bool = False
    """Depends on when, where and how the case ran, not on the case: every other column is
    identical on every executor."""


_CASE = (
    Column("case_id", "str"),
    Column("case_key", "str"),
    Column("scenario", "str"),
    Column("resolver", "str"),
    Column("label", "str"),
    Column("params", "str"),
    Column("seed", "int"),
    Column("plant", "str"),
)
_RECORD = (
    Column("seeds_represented", "int"),
    Column("effective_params", "str"),
    Column("fingerprint", "str"),
    Column("geometry", "str"),
    Column("redopt_version", "str"),
    Column("scenario_hash", "str"),
    Column("perturb", "str"),
    Column("family", "str"),
    Column("sampling", "str"),
    Column("latency", "str"),
    Column("late", "str"),
    Column("timing", "str", timing=True),
    Column("workers", "int", timing=True),
    Column("cpu_count", "int"),
    Column("worker", "str", timing=True),
    Column("core", "int", timing=True),
    Column("load_start", "float", timing=True),
    Column("load_end", "float", timing=True),
    Column("started_at", "float", timing=True),
    Column("ended_at", "float", timing=True),
    Column("compile_s", "float", timing=True),
)

COLUMNS: tuple[Column, ...] = (
    _CASE
    + tuple(Column(m.name, m.kind, m.timing) for m in METRICS)
    + (Column("wall_time_s", "float", timing=True),)
    + _RECORD
)
"""Every column of the results table, in order."""
ROW_COLUMNS = tuple(c.name for c in COLUMNS)
"""Column names of the results table, in order."""
TIMING_COLUMNS = tuple(c.name for c in COLUMNS if c.timing)
"""Columns that depend on when, where and how a case ran, not on the case."""
PANDAS_DTYPES = {"str": "string", "int": "Int64", "float": "float64"}
