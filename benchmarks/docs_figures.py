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
  of ``redopt.paper.paper_figures`` (docs/reproduction.md embeds them);
- ``viewer/viewer.png`` (the README's and docs/viewer.md's picture): ``redopt show`` of the default
  suite's ``cluttered`` / ``multipreview`` seed 0 run at t = :data:`VIEWER_TIME`, in headless
  Chromium; its record adds the period shown and the link, body and distance of the closest pair
  there (what the caption says). Without the ``viewer`` extra or Chromium the picture and its record
  are kept as they were, with a line that says so.

It also writes the "By scene" table of docs/metrics.md (between its two marker lines) from the
default suite's results: :func:`scene_ranges`.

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
VIEWER = "viewer/viewer.png"
VIEWER_RUN = ("cluttered", "multipreview", 0)
"""The viewer picture's run: scenario, label, seed of the default suite."""
VIEWER_TIME = 5.9
"""[s] The time the viewer picture shows."""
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


METRICS_PAGE = ROOT / "docs" / "metrics.md"
RANGES_BEGIN = "<!-- the By scene table: written by benchmarks/docs_figures.py -->"
RANGES_END = "<!-- end of the By scene table -->"
RANGE_COLUMNS = (
    ("tracking_rms_m", "um", 1e6),
    ("tracking_max_m", "um", 1e6),
    ("tracking_final_m", "um", 1e6),
    ("amsi_mean", "m^2", 1.0),
    ("amsi_min", "m^2", 1.0),
    ("amsip_mean", "m^2", 1.0),
    ("amsip_min", "m^2", 1.0),
    ("omega_mean", "m^3", 1.0),
    ("omega_min", "m^3", 1.0),
    ("min_clearance_m", "mm", 1e3),
    ("collision_steps", "periods", 1.0),
    ("limit_hits", "periods", 1.0),
    ("deadline_misses", "samples", 1.0),
    ("cpu_share", "ratio", 1.0),
)
"""The rows of the By scene table: column, unit shown, scale from the column's SI unit."""


def range_cell(values: Any, scale: float = 1.0) -> str:
    """min / median / max of ``values`` times ``scale``, each to 3 significant digits."""
    v = np.asarray(values, float) * scale
    return " / ".join(f"{x:.3g}" for x in (np.min(v), np.median(v), np.max(v)))


def scene_ranges(df: Any, commit: str) -> str:
    """docs/metrics.md's By scene table (with its marker lines) from a default-suite results table."""
    scenes = sorted(df["scenario"].unique(), key=["straight", "curve", "cluttered"].index)
    per = {sc: df[df["scenario"] == sc] for sc in scenes}
    sizes = {len(x) for x in per.values()}
    lines = [
        RANGES_BEGIN,
        "",
        f"min / median / max over the {'/'.join(map(str, sorted(sizes)))} rows of each scene "
        f"({df['label'].nunique()} resolvers x {df['seed'].nunique()} seeds; commit {commit}):",
        "",
        "| column | unit | " + " | ".join(scenes) + " |",
        "| --- | --- | " + " | ".join("---" for _ in scenes) + " |",
    ]
    for column, unit, scale in RANGE_COLUMNS:
        cells = " | ".join(range_cell(per[sc][column], scale) for sc in scenes)
        lines.append(f"| `{column}` | {unit} | {cells} |")
    return "\n".join([*lines, "", RANGES_END])


def write_scene_ranges(default_results: Path, page: Path = METRICS_PAGE) -> None:
    """Replace the By scene table of ``page`` with the one of ``default_results``."""
    from redopt.bench import load
    from redopt.bench.provenance import read_segments

    text = page.read_text()
    start, end = text.index(RANGES_BEGIN), text.index(RANGES_END) + len(RANGES_END)
    commits = sorted({str(s.get("git_commit"))[:7] for s in read_segments(default_results)})
    page.write_text(text[:start] + scene_ranges(load(default_results), ", ".join(commits)) + text[end:])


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
    """The rows a paper figure draws (``redopt.paper.figures``: the first predictive run per t~,
    every run of both controllers for the index and difference figures, the first Multi-Preview
    run of the longest t~ for a scene)."""
    from redopt.paper import INTERVALS

    scenario = "curve" if "curve" in name else "straight"
    if name.startswith("scene_"):
        first = next(sel for tt in INTERVALS if len(sel := res.select(scenario, "multipreview", "ideal", tt)))
        return [first.iloc[0]]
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
    viewer = _viewer_figure(default_results, df, out, runs)
    if viewer is not None:
        figures[VIEWER] = viewer
    elif (out / "figures.json").is_file():  # kept: the picture and its record as they were
        old = json.loads((out / "figures.json").read_text())
        if VIEWER in old.get("figures", {}):
            figures[VIEWER] = old["figures"][VIEWER]
            runs.update({k: old["runs"][k] for k in old["figures"][VIEWER]["runs"]})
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


def _viewer_figure(results: Path, df: Any, out: Path, runs: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """Draw :data:`VIEWER` with ``redopt show`` and return its figures.json entry (its run added to
    ``runs``), or None (with a line) when the viewer or Chromium is missing."""
    from redopt.bench import load_run
    from redopt.cli import main as redopt_main
    from redopt.viewer import viser_missing
    from redopt.viewer.browser import find_chromium

    if viser_missing() or find_chromium() is None:
        print(f"{VIEWER}: not redrawn (needs the viewer extra and Chromium); kept as it was")
        return None
    scenario, label, seed = VIEWER_RUN
    (row,) = (r for _, r in df.iterrows() if (r["scenario"], r["label"], r["seed"]) == VIEWER_RUN)
    key, entry = _entry(results, row, "default")
    run = load_run(results, str(row["case_id"]))
    k = int(np.searchsorted(run["t"], VIEWER_TIME, side="right")) - 1
    pair = int(np.argmin(run["distance"][k]))
    link, body = run.pair_names[pair].split("/", 1)
    entry["viewer"] = {
        "time_s": VIEWER_TIME,
        "step": k,
        "closest_link": link,
        "closest_body": body,
        "closest_distance_m": float(run["distance"][k, pair]),
    }
    runs[key] = entry
    (out / VIEWER).parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        run.save(Path(tmp) / "run")
        code = redopt_main(
            ["show", str(Path(tmp) / "run"), "--time", str(VIEWER_TIME), "--screenshot", str(out / VIEWER)]
        )
    if code:
        raise SystemExit(f"{VIEWER}: redopt show exited with status {code}")
    return {"from": f"benchmarks/default.toml, redopt show at t = {VIEWER_TIME} s", "runs": [key]}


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
        if args.out.resolve() == OUT.resolve():
            write_scene_ranges(default)
    print(f"wrote {len(record['figures'])} figures and figures.json into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
