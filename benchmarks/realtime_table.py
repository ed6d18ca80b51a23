"""The real-time suite under three loops, and which verdicts change between them.

Runs ``benchmarks/realtime.toml`` (every resolver and the peers on the robot and dynamic scenes)
three times, each into a results directory of its own: "continuous" (sampling continuous, no
latency: the default suite's loop), "held" (held, no latency) and "measured" (held, measured
latency: the suite as written). Then prints, per scene and resolver, success, collision steps,
tracking RMS, smallest clearance and deadline misses under each loop, and the verdicts that change:
a resolver that collides under one loop and not another, a success that flips, the best tracking
among the clean resolvers. docs/realtime.md has the table of 2026-12-22.

Run: ``python benchmarks/realtime_table.py [OUT]`` (default OUT ``results/realtime``; an
interrupted run resumes; the measured latencies depend on the machine: run it on a quiet one).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from redopt.bench import run_suite, suite_from_dict
from redopt.config import read_toml

SUITE = Path(__file__).parent / "realtime.toml"
LOOPS = {
    "continuous": {"sampling": "continuous", "latency": "none"},
    "held": {"sampling": "held", "latency": "none"},
    "measured": {"sampling": "held", "latency": "measured"},
}


def run(out: Path) -> dict[str, pd.DataFrame]:
    data = read_toml(SUITE)
    tables = {}
    for name, loop in LOOPS.items():
        suite = suite_from_dict({**data, **loop, "name": f"realtime_{name}"}, str(SUITE))
        folder = out / name
        resume = (folder / "results.parquet").exists() or (folder / "provenance.json").exists()
        print(f"{name}: {suite.count()} cases into {folder}", file=sys.stderr)
        tables[name] = run_suite(suite, folder, resume=resume)
    return tables


def summary(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    rows = []
    for name, df in tables.items():
        for (scn, label), g in df.groupby(["scenario", "label"]):
            ok = g["status"] == "ok"
            rows.append(
                {
                    "scene": scn,
                    "resolver": label,
                    "loop": name,
                    "success": f"{int(g['success'].fillna(0).sum())}/{len(g)}",
                    "collide": float(g["collision_steps"].mean()),
                    "track_um": float(g.loc[ok, "tracking_rms_m"].mean() * 1e6),
                    "clear_mm": float(g["min_clearance_m"].min() * 1e3),
                    "misses": float(g["deadline_misses"].mean()),
                    "clean": bool(ok.all() and (g["collision_steps"] == 0).all()),
                }
            )
    return pd.DataFrame(rows)


def changes(s: pd.DataFrame) -> list[str]:
    out = []
    for (scn, label), g in s.groupby(["scene", "resolver"]):
        by = g.set_index("loop")
        if by["clean"].nunique() > 1:
            out.append(f"{scn} / {label}: collision-free under {', '.join(by.index[by['clean']])} only")
        if by["success"].nunique() > 1:
            out.append(f"{scn} / {label}: success " + ", ".join(f"{k} {v}" for k, v in by["success"].items()))
    for scn, g in s.groupby("scene"):
        best = {}
        for loop, h in g.groupby("loop"):
            clean = h[h["clean"]]
            best[loop] = clean.loc[clean["track_um"].idxmin(), "resolver"] if len(clean) else "none"
        if len(set(best.values())) > 1:
            out.append(f"{scn}: best clean tracking " + ", ".join(f"{k} {v}" for k, v in best.items()))
    return out


def markdown(s: pd.DataFrame) -> str:
    loops = list(LOOPS)
    head = ["scene", "resolver"] + [f"{c} ({loop})" for loop in loops for c in ("success", "track [um]", "collide")]
    head += ["misses (measured)"]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    for (scn, label), g in s.groupby(["scene", "resolver"], sort=True):
        by = g.set_index("loop")
        cells = [scn, f"`{label}`"]
        for loop in loops:
            r = by.loc[loop]
            cells += [r["success"], f"{r['track_um']:.3g}", f"{r['collide']:.1f}"]
        cells.append(f"{by.loc['measured', 'misses']:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results/realtime")
    s = summary(run(out))
    print(markdown(s))
    print()
    for line in changes(s):
        print("- " + line)


if __name__ == "__main__":
    main()
