"""The worker's side: running one job (a case and its timing), the function every executor calls
in this process, a worker process or a Dask worker. It never raises: any failure becomes a
``failed`` row with its reason.

A case carries the scenario's text, so a worker on another machine, in another directory, needs
nothing of the client's file system. Every case builds its scenario afresh from that text (a
resolver cannot leave anything behind for the next case). Before it runs, the worker checks that
it has the resolver, the same redopt version and the same resolver code as the client; a
difference is a failed row that says which.
"""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from .. import limits, registry
from ..compiled import compile_seconds
from ..errors import ConfigError
from ..fingerprint import code_fingerprint
from ..interrupt import is_real
from ..loop import latency_label
from ..metrics import METRICS, metrics
from ..perturb import Perturbation
from ..plant import make_plant
from ..run import Run
from ..scenario import Scenario, load_instance
from ..simulate import simulate
from .case import Case, Job
from .columns import ROW_COLUMNS
from .provenance import load_average

__all__ = ["run_case", "warm_case", "failed_row", "case_scenario"]


def _job(work: Job | Case) -> Job:
    """A bare case is a job timed in this process (``inline``, one worker)."""
    return work if isinstance(work, Job) else Job(work)


def case_scenario(c: Case) -> Scenario:
    """The case's scenario instance (its seed's perturbation), built afresh from the text.
    ConfigError when the robot's files this worker reads (a URDF, its meshes) are not those the
    suite was planned with (the case's ``scenario_hash``)."""
    with limits.raised(max_steps=int(c.max_steps or limits.current().max_steps)):
        scenario, _ = load_instance(
            c.scenario_text, c.scenario_source or c.scenario, int(c.seed), Perturbation(**c.perturb)
        )
    if scenario.robot.files and c.scenario_hash and scenario.content_hash != c.scenario_hash:
        raise ConfigError(
            f"the robot's files here ({', '.join(Path(f).name for f in scenario.robot.files)}) are not those the "
            f"suite was planned with (scene hash {scenario.content_hash} here, {c.scenario_hash} in the case)"
        )
    return scenario


def _base_row(job: Job) -> dict[str, Any]:
    c = job.case
    return {
        "case_id": c.case_id,
        "case_key": c.case_key,
        "scenario": c.scenario,
        "resolver": c.resolver,
        "label": c.label,
        "params": json.dumps(c.params, sort_keys=True),
        "seed": c.seed,
        "plant": c.plant_label,
        "seeds_represented": c.seeds_represented,
        "effective_params": json.dumps(c.effective, sort_keys=True),
        "fingerprint": c.fingerprint,
        "redopt_version": c.version,
        "scenario_hash": c.scenario_hash,
        "perturb": json.dumps(c.perturb, sort_keys=True),
        "family": c.family,
        "sampling": c.loop.get("sampling", ""),
        "latency": latency_label(c.loop["latency"]) if "latency" in c.loop else "",
        "late": c.loop.get("late", ""),
        "timing": job.timing,
        "workers": job.workers,
        "cpu_count": os.cpu_count(),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "core": _core(),
    }


def _core() -> int:
    """The core this process is pinned to, or -1 when it may run on several."""
    try:
        cores = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        return -1
    return next(iter(cores)) if len(cores) == 1 else -1


def failed_row(work: Job | Case, reason: str, wall_time: float = float("nan")) -> dict[str, Any]:
    """The row of a job that produced no run (e.g. its worker died): every metric at its value
    for no steps (0 for counts, NaN for measures)."""
    row: dict[str, Any] = {k: float("nan") for k in ROW_COLUMNS}
    row.update(_base_row(_job(work)))
    row.update({m.name: m.empty for m in METRICS if m.kind != "str" or m.no_run is not None})
    row.update(status="failed", reason=reason, wall_time_s=wall_time, compile_s=0.0)
    return row


def _worker_mismatch(c: Case) -> str | None:
    """Why this worker cannot run case ``c`` faithfully, or None."""
    from .. import __version__

    host = socket.gethostname()
    if c.version != __version__:
        return f"worker {host} has redopt {__version__}, the client {c.version}: install the same version"
    try:
        cls = registry.get(c.resolver)
    except Exception as e:
        return f"worker {host} cannot load resolver {c.resolver!r}: {e}"
    mine = code_fingerprint(cls)
    if mine != c.fingerprint:
        return (
            f"worker {host} has other code for resolver {c.resolver!r} "
            f"(fingerprint {mine}, the client's {c.fingerprint}): install the same version"
        )
    return None


def run_case(work: Job | Case) -> tuple[dict[str, Any], Run | None]:
    """Simulate one job (or a bare case, timed ``inline``); return its results row and its run log."""
    t0 = time.perf_counter()
    load_start = load_average()
    job = _job(work)
    c = job.case
    try:
        mismatch = _worker_mismatch(c)
        if mismatch:
            return failed_row(job, mismatch, time.perf_counter() - t0), None
        scenario = case_scenario(c)
        plant_spec = dict(c.plant)
        plant = make_plant(plant_spec.pop("type"), "plant", **plant_spec)
        resolver = registry.make(c.resolver, **c.params)
        compiled0, started = compile_seconds(), time.time()
        run = simulate(scenario, resolver, seed=c.seed, plant=plant, time_limit=c.time_limit, **c.loop)
        run.perturb = dict(c.perturb)  # the instance's draw, for whoever rebuilds the scene
        ended = time.time()
    except BaseException as e:  # configuration errors at case time (e.g. a plug-in vanished)
        if is_real(e):
            raise
        tb = traceback.format_exception_only(type(e), e)[-1].strip()
        return failed_row(job, f"setup failed: {tb}", time.perf_counter() - t0), None
    scores = metrics(run)
    row: dict[str, Any] = {k: float("nan") for k in ROW_COLUMNS}
    row.update(_base_row(job))
    row.update({k: v for k, v in scores.items() if k in ROW_COLUMNS})
    row.update(
        wall_time_s=time.perf_counter() - t0,
        load_start=load_start,
        load_end=load_average(),
        started_at=started,
        ended_at=ended,
        compile_s=compile_seconds() - compiled0,
        geometry=run.geometry,
        sampling=run.sampling,
        latency=latency_label(run.latency),
        late=run.late,
    )
    for k, v in row.items():
        if isinstance(v, np.generic):
            row[k] = v.item()
    return row, run


def warm_case(c: Case) -> float:
    """Build what case ``c`` needs (its resolver's reset and first step compile and cache their
    kernels), untimed; return the seconds spent compiling. Failures are left to the timed run."""
    compiled0 = compile_seconds()
    try:
        if _worker_mismatch(c) is None:
            scenario = case_scenario(c)
            resolver = registry.make(c.resolver, **c.params)
            simulate(scenario, resolver, seed=c.seed, time_limit=c.time_limit, max_periods=1)
    except BaseException as e:
        if is_real(e):
            raise
    return compile_seconds() - compiled0
