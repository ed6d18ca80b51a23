"""The benchmark harness: suites of cases, executors, a results table, reports.

suite = redopt.bench.load_suite("benchmarks/default.toml")
plan = redopt.bench.plan_suite(suite, "results/default")  # what would run, nothing written
table = redopt.bench.run_suite(suite, "results/default")
redopt.bench.write_report("results/default")
df = redopt.bench.load("results/default"); run = redopt.bench.load_run("results/default", case_id)
redopt.bench.compare("results/before", "results/after")  # the metrics of two directories side by side

docs/cookbook.md: suites built in Python, resolver classes without registering, comparisons.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .case import Case, Job
    from .columns import COLUMNS, ROW_COLUMNS, TIMING_COLUMNS, Column
    from .comparison import compare
    from .executors import EXECUTORS
    from .plan import plan_suite
    from .report import write_report
    from .results import load
    from .run_folders import load_run
    from .runner import run_suite
    from .suite import ResolverSpec, Suite
    from .suite_file import load_suite, suite_from_dict
    from .tables import summary_table
    from .worker import run_case

_WHERE = {
    "Case": "case",
    "Job": "case",
    "run_case": "worker",
    "COLUMNS": "columns",
    "ROW_COLUMNS": "columns",
    "TIMING_COLUMNS": "columns",
    "Column": "columns",
    "compare": "comparison",
    "EXECUTORS": "executors",
    "plan_suite": "plan",
    "summary_table": "tables",
    "write_report": "report",
    "load": "results",
    "load_run": "run_folders",
    "run_suite": "runner",
    "ResolverSpec": "suite",
    "Suite": "suite",
    "load_suite": "suite_file",
    "suite_from_dict": "suite_file",
}
"""Each name the package offers and its module, imported on first use: reading a suite (and
refusing a bad one) does not wait for pandas and scipy.stats, which the results and reports need."""

__all__ = [
    "COLUMNS",
    "Case",
    "Column",
    "EXECUTORS",
    "Job",
    "ROW_COLUMNS",
    "TIMING_COLUMNS",
    "ResolverSpec",
    "Suite",
    "compare",
    "load",
    "load_run",
    "load_suite",
    "plan_suite",
    "run_case",
    "run_suite",
    "suite_from_dict",
    "summary_table",
    "write_report",
]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
