"""Does a step time depend on the executor or on outside load? Runs benchmarks/timing.toml (pinv,
qp, mpc, predictive on `straight`) with `redopt bench` on the default executor from a cold compile
cache and then with `--executor serial`, back to back, first on a quiet machine and then with a CPU
hog (one busy process) beside it, and prints the ratio of the step-time medians (goal: within 30 %).

Each pair is repeated (``--repeats``, default 3) and the median ratio is judged; the spread of
serial against the previous serial run of the same condition is printed too: it is the noise floor
of the machine, which no executor can go below.

    python benchmarks/timing_check.py [--repeats 3] [--no-hog]

Run it on an otherwise idle machine: it measures what outside load does by adding its own.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
SUITE = HERE / "timing.toml"


def bench(out: Path, executor: str | None, cache: Path) -> pd.Series:
    cmd = [sys.executable, "-m", "redopt.cli", "bench", str(SUITE), "--out", str(out)]
    if executor:
        cmd += ["--executor", executor]
    env = {**os.environ, "REDOPT_CACHE": str(cache)}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    from redopt.bench import load

    df = load(out).set_index("label")
    if (df["compile_s"] > 0).any():
        print(f"note: {out.name}: a timed run compiled", file=sys.stderr)
    return df["step_time_median_s"]


def measure(tmp: Path, tag: str, repeats: int) -> pd.DataFrame:
    ratios, floors, defaults, serials = [], [], [], []
    previous = None
    for r in range(repeats):
        cache = tmp / f"cache-{tag}-{r}"  # cold: nothing compiled yet
        default = bench(tmp / f"default-{tag}-{r}", None, cache)
        serial = bench(tmp / f"serial-{tag}-{r}", "serial", cache)
        ratios.append(default / serial)
        defaults.append(default)
        serials.append(serial)
        if previous is not None:
            floors.append(serial / previous)
        previous = serial
    ratio = pd.concat(ratios, axis=1)
    table = pd.DataFrame(
        {
            "machine": tag,
            "default median [us]": pd.concat(defaults, axis=1).median(axis=1) * 1e6,
            "serial median [us]": pd.concat(serials, axis=1).median(axis=1) * 1e6,
            "ratio (median)": ratio.median(axis=1),
            "ratio min": ratio.min(axis=1),
            "ratio max": ratio.max(axis=1),
        }
    )
    if floors:
        floor = pd.concat(floors, axis=1)
        table["serial/serial max dev"] = (floor - 1).abs().max(axis=1)
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="back-to-back pairs per condition (3)")
    parser.add_argument("--no-hog", action="store_true", help="only the quiet machine")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        rows.append(measure(tmp, "quiet", args.repeats))
        if not args.no_hog:
            hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                rows.append(measure(tmp, "hog", args.repeats))
            finally:
                hog.kill()
    table = pd.concat(rows)
    with pd.option_context("display.width", 200, "display.float_format", "{:.3g}".format):
        print(table.to_string())
    worst = float(np.max(np.abs(table["ratio (median)"] - 1)))
    print(f"largest deviation of the median ratio from 1: {worst:.1%} (goal: within 30 %)")
    return 0 if worst <= 0.3 else 1


if __name__ == "__main__":
    sys.exit(main())
