"""The optimisation resolvers' clearance on every shipped scene and seed, and on public arms:
``qp`` and the ``mpc`` (IPOPT and real-time iteration) beside ``pinv`` (no obstacle avoidance).

Run: ``python benchmarks/bench_clearance.py [OUT] [--resume] [--only PATTERN]``. It writes the scenes of
``benchmarks/public_arms.py`` (the arms whose packages are installed) and a suite into OUT (default
``runs/clearance``), runs the suite there through the harness (``redopt bench``: resumable, 3 seeds
per scene, perturbed as in the shipped suites) and prints, per scene and resolver, the smallest
logged clearance over the seeds and the collision steps, then each goal beside its measurement:

- ``qp``: clearance >= its safety distance minus 0.5 mm at every logged step, every scene and seed;
- ``mpc`` (rti, the default, and ipopt): 0 collision steps on ``crossing`` and ``panda_emerging``, every seed; never
  deeper into a body than ``pinv`` on any scene and seed.

Takes about an hour on 2 cores from cold caches (the MPC's NLP compiles for each new arm).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import pandas as pd

from redopt.bench import run_suite
from redopt.scenario import shipped_scenarios

SAFETY = 0.005  # qp's and mpc's default d_s [m]
_HERE = Path(__file__).resolve().parent


def _public_arms(out: Path) -> list[Path]:
    spec = importlib.util.spec_from_file_location("public_arms", _HERE / "public_arms.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return list(module.scenes(out / "scenes"))


def _suite(out: Path, public: list[Path]) -> Path:
    scenes = [*shipped_scenarios(), *(p.relative_to(out).as_posix() for p in public)]
    path = out / "clearance.toml"
    path.write_text(
        'name = "clearance"\n'
        'title = "The optimisation resolvers: clearance on the shipped scenes and on public arms"\n'
        f"scenarios = {json.dumps(scenes)}\n"
        "seeds = 3\ntime_limit = 1800\n"
        '\n[[resolvers]]\nname = "pinv"\n\n[[resolvers]]\nname = "qp"\n\n[[resolvers]]\nname = "mpc"\n'
        '\n[[resolvers]]\nname = "mpc"\nparams = { solver = "ipopt" }\n'
        "\n[perturb]\nq0_deg = 2.0\nbodies_m = 0.01\n"
    )
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", type=Path, default=Path("runs/clearance"))
    ap.add_argument("--resume", action="store_true", help="keep the cases already run")
    ap.add_argument("--only", help="run only the cases matching this glob (as redopt bench --only)")
    args = ap.parse_args()
    out: Path = args.out
    if out.exists() and any(out.iterdir()) and not args.resume:
        ap.error(f"{out} is not empty: give --resume, or a new folder")
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results"
    suite = _suite(out, _public_arms(out))
    table = run_suite(suite, results, resume=args.resume and results.exists(), only=args.only)
    report(table)


def report(table: pd.DataFrame) -> None:
    """The per-scene table and the goals of the module docstring."""
    ok = table[table["status"] == "ok"]
    by = ok.groupby(["scenario", "label"]).agg(
        clearance_mm=("min_clearance_m", lambda x: 1e3 * x.min()),
        collision_steps=("collision_steps", "sum"),
        seeds=("seed", "count"),
        slack_steps=("slack_steps", "sum"),
    )
    print(by.unstack("label").round(2).to_string())
    failed = table[table["status"] != "ok"]
    for _, row in failed.iterrows():
        print(f"failed: {row['scenario']} / {row['label']} / seed {row['seed']}: {row['reason']}")
    qp = ok[ok["label"] == "qp"]
    worst = qp["min_clearance_m"].min()
    print(
        f"goal: qp clearance >= {SAFETY * 1e3:g} - 0.5 mm at every logged step: {1e3 * worst:.2f} mm at worst "
        f"({qp.loc[qp['min_clearance_m'].idxmin(), 'scenario']}), {'met' if worst >= SAFETY - 5e-4 else 'MISSED'}"
    )
    pinv = ok[ok["label"] == "pinv"].set_index(["scenario", "seed"])["min_clearance_m"]
    for label in sorted(ok["label"].unique()):
        if not label.startswith("mpc"):
            continue
        m = ok[ok["label"] == label].set_index(["scenario", "seed"])
        dyn = m.loc[m.index.get_level_values(0).isin(["crossing", "panda_emerging"]), "collision_steps"].sum()
        deeper = m["min_clearance_m"] < pinv.reindex(m.index) - 1e-6
        inside = deeper & (m["min_clearance_m"] < 0)
        print(
            f"goal: {label}: 0 collision steps on crossing and panda_emerging: {int(dyn)}, "
            f"{'met' if dyn == 0 else 'MISSED'}; never deeper than pinv: {int(inside.sum())} cases deeper "
            f"{sorted(set(m.index[inside].get_level_values(0)))}, {'met' if not inside.any() else 'MISSED'}"
        )


if __name__ == "__main__":
    main()
