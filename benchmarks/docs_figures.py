"""Regenerate every figure under docs/figures/ from the current code, and docs/figures/figures.json,
the numbers behind them (the test suite recomputes some of them to tell when the committed figures
no longer show what the code does).

    python benchmarks/docs_figures.py               # about 4 min on 2 cores: both suites below, then the figures
    python benchmarks/docs_figures.py --default-results results/default --paper-results results/paper
    python benchmarks/docs_figures.py --duration 1 --seeds 1 --out /tmp/figures   # a quick check of the script

What it runs, with the shipped scenarios and fixed seeds (every run is deterministic in its seed):

- ``benchmarks/default.toml`` (every resolver, 3 seeds): ``report_quality_cost.png`` and
  ``report_timeseries_cluttered.png`` are the report's ``quality_cost.png`` and
  ``timeseries_cluttered.png`` (``redopt.bench.write_report``);
- ``benchmarks/paper.toml`` with its ideal plant only (the figures draw that one): the nine figures
  of ``redopt.paper.paper_figures`` (docs/reproduction.md embeds them).

``figures.json`` lists, for each figure, the runs it draws, and for each run its case (scenario,
resolver, settings, seed, plant, perturbation) and :func:`run_numbers`. The quality numbers depend
on the case only. The step times on the x axis of ``report_quality_cost.png`` depend on the
machine, so that figure never comes out exactly the same twice; figures.json leaves them out.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SUITE = ROOT / "benchmarks" / "default.toml"
PAPER_SUITE = ROOT / "benchmarks" / "paper.toml"
OUT = ROOT / "docs" / "figures"
REPORT_FIGURES = {
    "report_quality_cost.png": "quality_cost.png",
    "report_timeseries_cluttered.png": "timeseries_cluttered.png",
}
"""docs/figures name -> the report's figure it copies."""
NUMBERS = (
    "tracking_max_m",
    "tracking_rms_m",
    "min_clearance_m",
    "collision_steps",
    "amsi_mean",
    "amsip_mean",
    "omega_mean",
)
"""The metrics of each drawn run that figures.json records (``redopt.metrics`` names)."""


def run_numbers(run: Any) -> dict[str, Any]:
    """The numbers of one drawn run that figures.json records: :data:`NUMBERS`, the largest joint
    speed of joints 1 and 2 [deg/s] (the velocity figure) and the final joint angles [deg]."""
    import redopt

    scores = redopt.metrics(run)
    out: dict[str, Any] = {k: scores[k] for k in NUMBERS}
    out["qdot_max_deg_s"] = [float(v) for v in np.rad2deg(np.abs(run["qdot"][:, :2]).max(axis=0))]
    out["q_final_deg"] = [float(v) for v in np.rad2deg(run["q"][-1])]
    return out


def _suite(path: Path, duration: float | None, seeds: int | None, ideal_only: bool) -> Any:
    """The suite file, cut to ``seeds`` seeds, its first (ideal) plant and ``duration`` seconds."""
    from redopt.bench import load_suite

    s = load_suite(path)
    changes: dict[str, Any] = {}
    if ideal_only:
        if s.plants[0].get("type", "ideal") != "ideal":
            raise SystemExit(f"{path}: expected the ideal plant first, got {s.plants[0]}")
        changes["plants"] = s.plants[:1]
    if seeds is not None:
        changes["seeds"] = {k: v[:seeds] for k, v in s.seeds.items()}
    if duration is not None:  # a top-level duration cuts the simulated time, the path stays as it is
        texts = {k: f"duration = {duration}\n" + v for k, v in s.scenario_texts.items()}
        changes["scenario_texts"] = texts
        changes["scenario_hashes"] = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in texts.items()}
    return dataclasses.replace(s, **changes)


def _run(path: Path, out: Path, args: argparse.Namespace, ideal_only: bool) -> Path:
    from redopt.bench import run_suite

    suite = _suite(path, args.duration, args.seeds, ideal_only)
    print(f"running {path.name} ({len(suite.cases())} cases) into {out} ...", flush=True)
    run_suite(suite, out, executor=args.executor, progress=False)
    return out


def _entry(results: Any, row: Any, suite: str) -> tuple[str, dict[str, Any]]:
    from redopt.bench import load_run

    key = f"{suite}:{row['scenario']}/{row['label']}/{row['seed']}"
    run = load_run(results, str(row["case_id"]))
    return key, {
        "scenario": str(row["scenario"]),
        "resolver": str(row["resolver"]),
        "params": json.loads(row["params"]),
        "seed": int(row["seed"]),
        "plant": str(row["plant"]),
        "perturb": json.loads(row["perturb"]) if row["perturb"] else {},
        "status": str(row["status"]),
        **run_numbers(run),
    }


def _paper_runs(res: Any, name: str) -> list[Any]:
    """The rows a paper figure draws (``redopt.paper.figures``: the first predictive run per t~, or
    every run of both controllers for the index figures)."""
    from redopt.paper import INTERVALS

    scenario = "curve" if "curve" in name else "straight"
    if name.startswith(("amsip_", "amsi_")):
        return [
            r
            for tt in INTERVALS
            for n in ("multipreview", "predictive")
            for _, r in res.select(scenario, n, "ideal", tt).iterrows()
        ]
    intervals = (1.2,) if name.startswith("velocity_") else INTERVALS
    rows = [res.select(scenario, "predictive", "ideal", tt) for tt in intervals]
    return [sel.iloc[0] for sel in rows if len(sel)]


def make_figures(default_results: Path, paper_results: Path, out: Path, settings: dict[str, Any]) -> dict[str, Any]:
    """Draw every figure into ``out`` from the two results directories and write ``figures.json``."""
    from redopt.bench import load, write_report
    from redopt.bench.provenance import read_segments
    from redopt.paper import load_paper, paper_figures

    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[str, Any]] = {}
    figures: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        write_report(default_results, tmp)
        for name, source in REPORT_FIGURES.items():
            shutil.copyfile(Path(tmp) / "figures" / source, out / name)
    df = load(default_results)
    for name in REPORT_FIGURES:
        drawn = df[df["scenario"] == "cluttered"] if "cluttered" in name else df
        keys = []
        for _, row in drawn.sort_values(["scenario", "label", "seed"]).iterrows():
            key, entry = _entry(default_results, row, "default")
            runs[key] = entry
            keys.append(key)
        figures[name] = {"from": "benchmarks/default.toml, the report", "runs": keys}
    res = load_paper(paper_results)
    for path in paper_figures(res, out):
        keys = []
        for row in _paper_runs(res, path.name):
            key, entry = _entry(paper_results, row, "paper")
            runs[key] = entry
            keys.append(key)
        figures[path.name] = {"from": "benchmarks/paper.toml (plant ideal), redopt.paper", "runs": keys}
    commits = sorted({str(s.get("git_commit")) for d in (default_results, paper_results) for s in read_segments(d)})
    record = {
        "about": "the numbers behind each figure of docs/figures, written by benchmarks/docs_figures.py",
        "settings": settings,
        "commits": commits,
        "figures": dict(sorted(figures.items())),
        "runs": dict(sorted(runs.items())),
    }
    (out / "figures.json").write_text(_dumps(record))
    return record


def _dumps(record: dict[str, Any]) -> str:
    """JSON with one line per figure and per run, so that a diff names what changed."""
    parts = []
    for key, value in record.items():
        if isinstance(value, dict) and key in ("figures", "runs"):
            inner = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in value.items())
            parts.append(f" {json.dumps(key)}: {{\n{inner}\n }}")
        else:
            parts.append(f" {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=OUT, help="where the figures go (default docs/figures)")
    p.add_argument("--default-results", type=Path, help="a results directory of benchmarks/default.toml to draw from")
    p.add_argument("--paper-results", type=Path, help="a results directory of benchmarks/paper.toml to draw from")
    p.add_argument("--work", type=Path, help="keep the results it runs here (default: a temporary directory)")
    p.add_argument("--duration", type=float, help="simulated seconds per case (a quick check; not for docs/)")
    p.add_argument("--seeds", type=int, help="seeds per scenario (a quick check; not for docs/)")
    p.add_argument("--executor", default="process", help="redopt bench's executor (default process)")
    args = p.parse_args(argv)
    quick = args.duration is not None or args.seeds is not None
    if quick and args.out.resolve() == OUT.resolve():
        raise SystemExit("--duration and --seeds make figures that are not the docs': pass --out DIR")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        default = args.default_results or _run(DEFAULT_SUITE, work / "default", args, ideal_only=False)
        paper = args.paper_results or _run(PAPER_SUITE, work / "paper", args, ideal_only=True)
        settings = {"duration": args.duration, "seeds": args.seeds}
        record = make_figures(default, paper, args.out, settings)
    print(f"wrote {len(record['figures'])} figures and figures.json into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
