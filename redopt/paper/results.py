"""A loaded results directory of the paper suite: the table with each case's preview interval,
and the run logs and robots, loaded as they are asked for."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..bench.results import load, load_run
from ..errors import ConfigError, RedoptError
from ..robot import Robot
from ..run import Run
from ..scenario import load_scenario

__all__ = ["PaperResults", "load_paper", "INTERVALS"]

INTERVALS = (1.2, 0.6, 0.3, 0.15)
"""The paper's preview intervals t~ [s]."""


@dataclass
class PaperResults:
    """The results table (with an ``interval`` column, t~ [s]) and caches of run logs and robots."""

    directory: Path
    table: pd.DataFrame
    _runs: dict[str, Run] = field(default_factory=dict, init=False, repr=False)
    _robots: dict[str, Robot] = field(default_factory=dict, init=False, repr=False)

    def run(self, case_id: str) -> Run:
        """The per-step log of one case."""
        if case_id not in self._runs:
            self._runs[case_id] = load_run(self.directory, case_id)
        return self._runs[case_id]

    def robot(self, run: Run) -> Robot:
        """The arm of ``run``'s scenario: its file (``run.scenario_source``), else the shipped
        scenario of its name; loaded once per scenario."""
        ref = run.scenario_source or run.scenario
        if ref not in self._robots:
            try:
                self._robots[ref] = load_scenario(ref).robot
            except RedoptError as e:
                raise ConfigError(
                    f"{self.directory}: the scenario of the {run.scenario}/{run.resolver} runs ({ref!r}) "
                    f"does not load, so their robot is unknown: {e}"
                ) from e
        return self._robots[ref]

    def select(self, scenario: str, resolver: str, plant: str, interval: float) -> pd.DataFrame:
        """The ``ok`` rows of one scenario, resolver, plant and t~, by seed."""
        t = self.table
        sel = (t["scenario"] == scenario) & (t["resolver"] == resolver) & (t["plant"] == plant)
        sel &= np.isclose(t["interval"], interval) & (t["status"] == "ok")
        return t[sel].sort_values("seed")


def load_paper(directory: str | Path) -> PaperResults:
    """Load a results directory of the paper suite."""
    df = load(directory)
    df["interval"] = [json.loads(p).get("interval", np.nan) for p in df["params"]]
    return PaperResults(Path(directory), df)
