"""Scores of a run, named as the benchmark harness's results table names them.

| name | definition |
| --- | --- |
| tracking_rms_m, _max_m, _final_m | hand error |r_n(q(t_k)) - r_d(t_k)| over the steps [m] |
| amsi_mean, amsi_min, amsip_mean, amsip_min | AMSI / AMSIP of q(t_k) over the steps |
| omega_mean, omega_min | hand manipulability over the steps |
| min_clearance_m | smallest signed link-body distance over all pairs and steps [m] |
| min_clearance_<link>_m | the same for one link |
| collision_steps | steps with some pair at distance <= 0 |
| limit_hits | periods in which a joint position or speed limit acted |
| step_time_median_s, step_time_p95_s, step_time_max_s | compute (wall) time per step [s] |
| step_cpu_median_s | CPU time per step of the thread that ran it [s] |
| cpu_share | total CPU time / total wall time of the steps: below about 0.9 the steps shared their core |
| deadline_misses | steps whose compute (wall) time exceeded the control period h |
| steps, status, reason | completed periods; "ok" or "failed" and why |
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .run import Run

__all__ = ["metrics", "METRIC_NAMES"]

METRIC_NAMES = (
    "status",
    "reason",
    "steps",
    "tracking_rms_m",
    "tracking_max_m",
    "tracking_final_m",
    "amsi_mean",
    "amsi_min",
    "amsip_mean",
    "amsip_min",
    "omega_mean",
    "omega_min",
    "min_clearance_m",
    "collision_steps",
    "limit_hits",
    "step_time_median_s",
    "step_time_p95_s",
    "step_time_max_s",
    "step_cpu_median_s",
    "cpu_share",
    "deadline_misses",
)


def _stat(x: np.ndarray, fn: Any) -> float:
    return float(fn(x)) if x.size else float("nan")


def metrics(run: Run) -> dict[str, Any]:
    """The scores of ``run`` (see the module docstring); NaN where a run has no steps."""
    err = np.linalg.norm(run["hand"] - run["target"], axis=-1) if run.steps else np.empty(0)
    d = run["distance"]
    ct = run["compute_time"]
    cpu = run.arrays.get("compute_cpu", np.empty(0))  # logs written before it existed have none
    out: dict[str, Any] = {
        "status": run.status,
        "reason": run.reason,
        "steps": run.steps,
        "tracking_rms_m": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
        "tracking_max_m": _stat(err, np.max),
        "tracking_final_m": float(err[-1]) if err.size else float("nan"),
        "amsi_mean": _stat(run["amsi"], np.mean),
        "amsi_min": _stat(run["amsi"], np.min),
        "amsip_mean": _stat(run["amsip"], np.mean),
        "amsip_min": _stat(run["amsip"], np.min),
        "omega_mean": _stat(run["omega"], np.mean),
        "omega_min": _stat(run["omega"], np.min),
        "min_clearance_m": _stat(d, np.min) if d.size else float("nan"),
        "collision_steps": int(np.sum(np.any(d <= 0, axis=-1))) if d.size else 0,
        "limit_hits": int(np.sum(run["limit_hit"])),
        "step_time_median_s": _stat(ct, np.median),
        "step_time_p95_s": _stat(ct, lambda x: np.percentile(x, 95)),
        "step_time_max_s": _stat(ct, np.max),
        "step_cpu_median_s": _stat(cpu, np.median),
        "cpu_share": float(np.sum(cpu) / np.sum(ct)) if cpu.size and np.sum(ct) > 0 else float("nan"),
        "deadline_misses": int(np.sum(ct > run.h)),
    }
    links = np.asarray(run.pair_links)
    for li, name in enumerate(run.link_names):
        sel = links == li
        if np.any(sel):
            out[f"min_clearance_{name}_m"] = float(d[:, sel].min()) if d.size else float("nan")
    return out
