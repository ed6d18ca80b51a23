"""Running one case: the function every executor calls (in this process, a worker process or a
Dask worker). It never raises: any failure becomes a ``failed`` row with its reason."""

from __future__ import annotations

import functools
import json
import time
import traceback
from typing import Any

import numpy as np

from .. import resolvers
from ..metrics import METRIC_NAMES, metrics
from ..plant import make_plant
from ..run import Run
from ..scenario import Scenario, load_scenario
from ..simulate import simulate

__all__ = ["run_case", "failed_row", "ROW_COLUMNS"]

ROW_COLUMNS = ("case_id", "scenario", "resolver", "label", "params", "seed", "plant") + METRIC_NAMES + ("wall_time_s",)
"""Columns of the results table, in order."""


@functools.lru_cache(maxsize=16)
def _scenario(name: str, scenario_hash: str) -> Scenario:  # noqa: ARG001 - the hash keys the cache
    return load_scenario(name)


def _base_row(case: dict[str, Any]) -> dict[str, Any]:
    from .suite import Case

    c = Case(**case)
    return {
        "case_id": c.case_id,
        "scenario": c.scenario,
        "resolver": c.resolver,
        "label": c.label,
        "params": json.dumps(c.params, sort_keys=True),
        "seed": c.seed,
        "plant": c.plant_label,
    }


def failed_row(case: dict[str, Any], reason: str, wall_time: float = float("nan")) -> dict[str, Any]:
    """The row of a case that produced no run (e.g. its worker died)."""
    row: dict[str, Any] = {k: float("nan") for k in ROW_COLUMNS}
    row.update(_base_row(case))
    row.update(
        status="failed",
        reason=reason,
        steps=0,
        collision_steps=0,
        limit_hits=0,
        deadline_misses=0,
        wall_time_s=wall_time,
    )
    return row


def run_case(case: dict[str, Any]) -> tuple[dict[str, Any], Run | None]:
    """Simulate one case (a ``Case.to_dict()``); return its results row and its run log."""
    t0 = time.perf_counter()
    try:
        scenario = _scenario(case.get("scenario_ref") or case["scenario"], case["scenario_hash"])
        plant_spec = dict(case["plant"])
        plant = make_plant(plant_spec.pop("type"), "plant", **plant_spec)
        resolver = resolvers.make(case["resolver"], **case["params"])
        run = simulate(scenario, resolver, seed=case["seed"], plant=plant, time_limit=case.get("time_limit"))
    except Exception as e:  # configuration errors at case time (e.g. a plug-in vanished)
        tb = traceback.format_exception_only(type(e), e)[-1].strip()
        return failed_row(case, f"setup failed: {tb}", time.perf_counter() - t0), None
    scores = metrics(run)
    row: dict[str, Any] = {k: float("nan") for k in ROW_COLUMNS}
    row.update(_base_row(case))
    row.update({k: v for k, v in scores.items() if k in ROW_COLUMNS})
    row["wall_time_s"] = time.perf_counter() - t0
    for k, v in row.items():
        if isinstance(v, np.generic):
            row[k] = v.item()
    return row, run
