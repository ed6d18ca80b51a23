"""The method families beside the others: one Markdown table per results directory (tracking,
collisions, AMSIP, step time per scene and resolver), as docs/resolvers.md (Method families) shows
them.

Run: ``python benchmarks/families_table.py results/default results/robots results/dynamic ...``
(each a directory ``redopt bench`` wrote; a MotionBenchMaker suite's rows are summed per family);
``--every-label`` shows every resolver setting of the directory (e.g. of ``filters.toml``), not only
the baselines and the families.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from redopt.bench import load

SHOWN = ("pinv", "gradient", "multipreview", "predictive", "qp", "mpc", "hqp", "cbf", "mppi")
"""The resolvers of each table, in order: the baselines, then the three families."""
FAMILY_TABLE = ("pinv", "multipreview", "qp", "mpc", "hqp", "cbf", "mppi")
"""The resolvers shown without ``--every-label``."""


def table(directory: Path, every_label: bool = False) -> str:
    """The Markdown table of one results directory (``every_label``: of every resolver setting)."""
    df = load(directory)
    df = df.copy() if every_label else df[df["label"].isin(FAMILY_TABLE)].copy()
    group = df["family"].where(df["family"].fillna("") != "", df["scenario"]) if "family" in df else df["scenario"]
    df["group"] = group.fillna(df["scenario"])
    lines = [
        "| scene | resolver | runs ok | success | track RMS [um] | collision steps / run | min clearance [mm] "
        "| AMSIP mean | step median [us] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    order = {name: i for i, name in enumerate(SHOWN)}

    def key(item: tuple[tuple[str, str], pd.DataFrame]) -> tuple[str, int, str]:
        (grp, label), _ = item
        return grp, order.get(label.split("(", 1)[0], len(order)), label

    for (grp, label), g in sorted(df.groupby(["group", "label"]), key=key):
        ok = g[g["status"] == "ok"]
        success = f"{int(g['success'].fillna(0).sum())}/{len(g)}" if "success" in g else "n/a"
        lines.append(
            f"| {grp} | {label} | {len(ok)}/{len(g)} | {success} | {_num(ok['tracking_rms_m'].mean() * 1e6)} "
            f"| {ok['collision_steps'].mean():.1f} | {ok['min_clearance_m'].min() * 1e3:.1f} "
            f"| {_num(ok['amsip_mean'].mean())} | {ok['step_time_median_s'].median() * 1e6:.0f} |"
        )
    return "\n".join(lines)


def _num(x: float) -> str:
    return "n/a" if pd.isna(x) else f"{x:.3g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", nargs="+", type=Path, help="results directories")
    parser.add_argument("--every-label", action="store_true", help="every resolver setting, not only SHOWN")
    args = parser.parse_args()
    for d in args.results:
        print(f"### {d.name}\n\n{table(d, args.every_label)}\n")


if __name__ == "__main__":
    main()
