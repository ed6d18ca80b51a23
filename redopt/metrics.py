"""Scores of a run, named as the benchmark harness's results table names them.

:data:`METRICS` declares every score once: its name (the results table's column), its type, its
definition with unit, whether it depends on how the time was taken, and how it is computed from
the run's log. ``metrics(run)`` returns them in that order, followed by ``min_clearance_<link>_m``
(the smallest signed distance [m] of each link that has a pair), which the results table leaves out.

A run of a dynamic scene (``body/*`` arrays: a body moves or emerges) also scores its moving and
emerging bodies, each from the step it became visible to the resolver: the columns
``dynamic_clearance_m``, ``dynamic_collision_steps`` and ``appearance_to_closest_s``, and per body
(left out of the results table) ``appeared_<body>_s``, ``clearance_<body>_m``,
``collision_steps_<body>`` and ``time_to_closest_<body>_s``. A static run has NaN and 0 there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .run import Run

__all__ = ["metrics", "Metric", "METRICS", "METRIC_NAMES", "body_scores", "SUCCESS", "SuccessBounds"]

Kind = Literal["str", "int", "float"]


SLACK_INFO = "clearance_slack"
"""The ``Command.info`` name under which a resolver logs the largest slack [m] it gave a
clearance constraint in a period (the ``slack_steps`` metric counts the periods above 1e-6 m)."""


@dataclass(frozen=True)
class _Log:
    """What several metrics share, computed once per run."""

    run: Run
    err: NDArray[np.float64]  # hand error per step [m]
    d: NDArray[np.float64]  # distances (K, pairs) [m]
    ct: NDArray[np.float64]  # compute (wall) time per sample [s] (periods without a sample left out)
    cpu: NDArray[np.float64]  # CPU time per sample [s]
    angle: NDArray[np.float64]  # hand orientation error per step [rad] (0 for a position task)
    lat: NDArray[np.float64]  # applied latency per step [s] (NaN: no sample)


@dataclass(frozen=True)
class Metric:
    """One score: ``kind`` is the column type ("str", "int" or "float"); ``timing`` marks scores
    that depend on when, where and how the case ran rather than on the case."""

    name: str
    kind: Kind
    doc: str
    compute: Callable[[_Log], Any] = field(repr=False, compare=False)
    timing: bool = False
    no_run: Any = None
    """The value of a case that produced no run, where it is not the kind's default (:attr:`empty`)."""

    @property
    def empty(self) -> Any:
        """The value of a case that produced no run: :attr:`no_run` if set, else 0 for counts, NaN
        for measures, "" for text."""
        if self.no_run is not None:
            return self.no_run
        return {"int": 0, "float": float("nan"), "str": ""}[self.kind]


def _stat(x: NDArray[Any], fn: Any) -> float:
    return float(fn(x)) if x.size else float("nan")


_NOT_DYNAMIC = float("nan")
"""The value of the dynamic-scene scores of a static run: one object, so that two score dicts of
the same static run compare equal (a container compares its members by identity first)."""


def body_scores(run: Run) -> dict[str, dict[str, float]]:
    """Per moving or emerging body of a dynamic run, by name: ``appeared`` (the time it became
    visible [s]), ``clearance`` (its smallest pair distance from then on [m]), ``collisions`` (steps
    from then on with one of its pairs at distance <= 0) and ``to_closest`` (time from its
    appearance to that smallest distance [s]); NaN where it never appeared. Empty for a static run."""
    if "body/visible" not in run.arrays or not run.steps:
        return {}
    names = [str(x) for x in run.arrays["body/names"]]
    dynamic = np.asarray(run.arrays["body/dynamic"], dtype=bool)
    visible = np.asarray(run.arrays["body/visible"], dtype=bool)[: run.steps]
    d, t = run["distance"], run["t"]
    pair_body = [p.split("/", 1)[1] for p in run.pair_names]
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(names):
        if not dynamic[i]:
            continue
        cols = [k for k, b in enumerate(pair_body) if b == name]
        nan = float("nan")
        if not np.any(visible[:, i]) or not cols:
            out[name] = {"appeared": nan, "clearance": nan, "collisions": 0.0, "to_closest": nan}
            continue
        k0 = int(np.argmax(visible[:, i]))
        per_step = d[k0:, cols].min(axis=1)
        closest = int(np.argmin(per_step))
        out[name] = {
            "appeared": float(t[k0]),
            "clearance": float(per_step[closest]),
            "collisions": float(np.sum(per_step <= 0)),
            "to_closest": float(t[k0 + closest] - t[k0]),
        }
    return out


def _dynamic(s: _Log, key: str) -> float:
    scores = body_scores(s.run)
    if key == "collisions":
        if not scores:
            return 0
        visible = np.asarray(s.run.arrays["body/visible"], dtype=bool)[: s.run.steps]
        names = [str(x) for x in s.run.arrays["body/names"]]
        pair_body = [p.split("/", 1)[1] for p in s.run.pair_names]
        hit = np.zeros(s.run.steps, dtype=bool)
        for name in scores:
            i = names.index(name)
            for k, b in enumerate(pair_body):
                if b == name:
                    hit |= visible[:, i] & (s.d[:, k] <= 0)
        return int(np.sum(hit))
    seen = {n: v for n, v in scores.items() if np.isfinite(v["clearance"])}
    if not seen:
        return _NOT_DYNAMIC
    worst = min(seen, key=lambda n: seen[n]["clearance"])
    return float(seen[worst]["clearance" if key == "clearance" else "to_closest"])


def _deadline_misses(s: _Log) -> int:
    if s.run.latency == "none":
        return int(np.sum(s.ct > s.run.h))
    return int(np.sum(s.lat[np.isfinite(s.lat)] > s.run.h))


def _cpu_share(s: _Log) -> float:
    return float(np.sum(s.cpu) / np.sum(s.ct)) if s.cpu.size and np.sum(s.ct) > 0 else float("nan")


@dataclass(frozen=True)
class SuccessBounds:
    """What a successful run keeps to (the ``success`` score)."""

    tracking_max_m: float = 5e-3
    """[m] The hand's largest error from its target."""
    tracking_rms_m: float = 1e-3
    """[m] The RMS of the hand error over the run."""
    orientation_max_rad: float = 0.05
    """[rad] A pose task's largest hand orientation error."""


SUCCESS = SuccessBounds()


def _failure(s: _Log) -> str:
    """The first cause, by step, that a run fails :data:`SUCCESS` ("" if it does not)."""
    n = s.run.steps
    first: list[tuple[int, int, str]] = []  # (step, precedence at a tie, cause)

    def at(mask: NDArray[np.bool_], order: int, cause: str) -> None:
        if mask.size and mask.any():
            first.append((int(np.argmax(mask)), order, cause))

    if s.d.size:
        at(np.any(s.d <= 0, axis=-1), 0, "collision")
    at(np.asarray(s.run.arrays.get("joint_limit_hit", np.zeros(n)), dtype=bool), 1, "joint limit")
    at((s.err > SUCCESS.tracking_max_m) | (s.angle > SUCCESS.orientation_max_rad), 2, "lost tracking")
    if s.run.status != "ok":
        first.append((n, 3, "solver failure"))
    if s.err.size and float(np.sqrt(np.mean(s.err**2))) > SUCCESS.tracking_rms_m:
        first.append((n, 4, "tracking RMS"))
    if not n and not first:
        return "solver failure"
    return min(first)[2] if first else ""


METRICS: tuple[Metric, ...] = (
    Metric("status", "str", '"ok" or "failed"', lambda s: s.run.status),
    Metric("reason", "str", "why a run failed (empty if ok)", lambda s: s.run.reason),
    Metric("steps", "int", "completed control periods", lambda s: s.run.steps),
    Metric(
        "tracking_rms_m",
        "float",
        "RMS over the steps of the hand error |r_n(q(t_k)) - r_d(t_k)| [m]",
        lambda s: float(np.sqrt(np.mean(s.err**2))) if s.err.size else float("nan"),
    ),
    Metric("tracking_max_m", "float", "largest hand error over the steps [m]", lambda s: _stat(s.err, np.max)),
    Metric(
        "tracking_final_m",
        "float",
        "hand error at the last step [m]",
        lambda s: float(s.err[-1]) if s.err.size else float("nan"),
    ),
    Metric(
        "orientation_rms_rad",
        "float",
        "RMS over the steps of a pose task's hand orientation error, the angle between R_n(q(t_k)) and "
        "R_d(t_k) [rad]; 0 for a position task",
        lambda s: float(np.sqrt(np.mean(s.angle**2))) if s.angle.size else float("nan"),
    ),
    Metric(
        "orientation_max_rad",
        "float",
        "largest hand orientation error over the steps [rad]; 0 for a position task",
        lambda s: _stat(s.angle, np.max),
    ),
    Metric("amsi_mean", "float", "mean AMSI of q(t_k) over the steps", lambda s: _stat(s.run["amsi"], np.mean)),
    Metric("amsi_min", "float", "smallest AMSI over the steps", lambda s: _stat(s.run["amsi"], np.min)),
    Metric("amsip_mean", "float", "mean AMSIP of q(t_k) over the steps", lambda s: _stat(s.run["amsip"], np.mean)),
    Metric("amsip_min", "float", "smallest AMSIP over the steps", lambda s: _stat(s.run["amsip"], np.min)),
    Metric("omega_mean", "float", "mean hand manipulability over the steps", lambda s: _stat(s.run["omega"], np.mean)),
    Metric("omega_min", "float", "smallest hand manipulability", lambda s: _stat(s.run["omega"], np.min)),
    Metric(
        "min_clearance_m",
        "float",
        "smallest signed link-body distance over all pairs and steps [m]",
        lambda s: _stat(s.d, np.min) if s.d.size else float("nan"),
    ),
    Metric(
        "collision_steps",
        "int",
        "steps with some pair at distance <= 0",
        lambda s: int(np.sum(np.any(s.d <= 0, axis=-1))) if s.d.size else 0,
    ),
    Metric(
        "dynamic_clearance_m",
        "float",
        "smallest signed distance of a pair of a moving or emerging body, counted from the step the body became "
        "visible to the resolver [m]; NaN for a static scene",
        lambda s: _dynamic(s, "clearance"),
    ),
    Metric(
        "dynamic_collision_steps",
        "int",
        "steps, after its appearance, with some pair of a moving or emerging body at distance <= 0; 0 for a "
        "static scene",
        lambda s: _dynamic(s, "collisions"),
    ),
    Metric(
        "appearance_to_closest_s",
        "float",
        "time from the appearance of the body of dynamic_clearance_m to its closest approach [s]; NaN for a "
        "static scene",
        lambda s: _dynamic(s, "to_closest"),
    ),
    Metric(
        "limit_hits",
        "int",
        "periods in which a joint position or speed limit acted",
        lambda s: int(np.sum(s.run["limit_hit"])),
    ),
    Metric(
        "slack_steps",
        "int",
        f"periods whose command softened a clearance constraint: the resolver's logged info "
        f"{SLACK_INFO!r} above 1e-6 m (the MPC's slacks; 0 for a resolver that logs none)",
        lambda s: int(np.sum(np.asarray(s.run.arrays.get(f"info/{SLACK_INFO}", np.zeros(0))) > 1e-6)),
    ),
    Metric(
        "step_time_median_s",
        "float",
        "median compute (wall) time per step [s]",
        lambda s: _stat(s.ct, np.median),
        timing=True,
    ),
    Metric(
        "step_time_p95_s",
        "float",
        "95th percentile of the compute time per step [s]",
        lambda s: _stat(s.ct, lambda x: np.percentile(x, 95)),
        timing=True,
    ),
    Metric(
        "step_time_max_s", "float", "largest compute time of a step [s]", lambda s: _stat(s.ct, np.max), timing=True
    ),
    Metric(
        "step_cpu_median_s",
        "float",
        "median CPU time per step of the thread that ran it [s]",
        lambda s: _stat(s.cpu, np.median),
        timing=True,
    ),
    Metric(
        "cpu_share",
        "float",
        "total CPU time / total wall time of the steps: below about 0.9 the steps shared their core",
        _cpu_share,
        timing=True,
    ),
    Metric(
        "deadline_misses",
        "int",
        "samples whose command was later than the control period h: its applied latency (a latency rule other "
        'than "none") or, under latency "none", its compute (wall) time',
        _deadline_misses,
        timing=True,
    ),
    Metric(
        "latency_max_s",
        "float",
        'largest applied latency of a command, from its sample to its effect [s] (0 under latency "none")',
        lambda s: _stat(s.lat[np.isfinite(s.lat)], np.max),
        timing=True,
    ),
    Metric(
        "success",
        "int",
        "1 if the run finished the path with no collision step, no joint clipped at its limit, the hand within "
        f"{SUCCESS.tracking_max_m * 1e3:g} mm of its target at every step and {SUCCESS.tracking_rms_m * 1e3:g} mm RMS "
        f"(a pose task: within {SUCCESS.orientation_max_rad:g} rad) and no failure; else 0",
        lambda s: int(_failure(s) == ""),
    ),
    Metric(
        "failure_cause",
        "str",
        'the first reason a run did not succeed, by time: "collision", "joint limit", "lost tracking" (the '
        'hand beyond the bound), "solver failure" (the run failed), "tracking RMS" (the RMS bound, judged at '
        'the end); "" for a success',
        _failure,
        no_run="solver failure",
    ),
)
"""Every score of a run, in the order of the results table's columns."""
METRIC_NAMES = tuple(m.name for m in METRICS)


def metrics(run: Run) -> dict[str, Any]:
    """The scores of ``run`` (:data:`METRICS`, then the clearance of each link); NaN where a run
    has no steps."""
    err = np.linalg.norm(run["hand"] - run["target"], axis=-1) if run.steps else np.empty(0)
    cpu = run.arrays.get("compute_cpu", np.empty(0))  # logs written before it existed have none
    # logs written before it existed are of position tasks: no orientation error
    angle = run.arrays.get("orientation_error", np.zeros(run.steps))
    ct = np.asarray(run["compute_time"], dtype=float)
    sampled = np.isfinite(ct)  # a period without a sample (the controller still computing) has NaN
    if cpu.size == ct.size:
        cpu = cpu[sampled]
    # logs written before it existed ran without latency
    lat = np.asarray(run.arrays.get("latency", np.zeros(run.steps)), dtype=float)
    log = _Log(run, err, run["distance"], ct[sampled], cpu, angle, lat)
    out: dict[str, Any] = {m.name: m.compute(log) for m in METRICS}
    for name, clearance in run.link_clearance().items():
        out[f"min_clearance_{name}_m"] = float(clearance.min()) if clearance.size else float("nan")
    for name, score in body_scores(run).items():
        out[f"appeared_{name}_s"] = score["appeared"]
        out[f"clearance_{name}_m"] = score["clearance"]
        out[f"collision_steps_{name}"] = int(score["collisions"])
        out[f"time_to_closest_{name}_s"] = score["to_closest"]
    return out
