"""Does a step time depend on the executor or on outside load? Runs benchmarks/timing.toml (pinv,
qp, mpc, predictive on `straight`) with `redopt bench` on the default executor from a cold compile
cache and then with `--executor serial`, back to back, first on a quiet machine and then with a CPU
hog (one busy process) beside it, and prints the ratio of the step-time medians (goal: within 30 %).

    python benchmarks/timing_check.py [--no-hog]

Run it on an otherwise idle machine: it measures what outside load does by adding its own.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
SUITE = HERE / "timing.toml"


def bench(out: Path, executor: str | None, cache: Path) -> pd.DataFrame:
    cmd = [sys.executable, "-m", "redopt.cli", "bench", str(SUITE), "--out", str(out)]
    if executor:
        cmd += ["--executor", executor]
    env = {**os.environ, "REDOPT_CACHE": str(cache)}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    from redopt.bench import load

    return load(out).set_index("label")


def measure(tmp: Path, tag: str) -> pd.DataFrame:
    cache = tmp / f"cache-{tag}"  # cold: nothing compiled yet
    default = bench(tmp / f"default-{tag}", None, cache)
    serial = bench(tmp / f"serial-{tag}", "serial", cache)
    table = pd.DataFrame(
        {
            "default median [us]": default["step_time_median_s"] * 1e6,
            "serial median [us]": serial["step_time_median_s"] * 1e6,
            "ratio": default["step_time_median_s"] / serial["step_time_median_s"],
            "default cpu_share": default["cpu_share"],
            "serial cpu_share": serial["cpu_share"],
            "compile_s in timed runs": default["compile_s"] + serial["compile_s"],
        }
    )
    table.insert(0, "machine", tag)
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-hog", action="store_true", help="only the quiet machine")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        rows.append(measure(tmp, "quiet"))
        if not args.no_hog:
            hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                rows.append(measure(tmp, "hog"))
            finally:
                hog.kill()
    table = pd.concat(rows)
    with pd.option_context("display.width", 160, "display.float_format", "{:.3g}".format):
        print(table.to_string())
    worst = float((table["ratio"] - 1).abs().max())
    print(f"largest deviation of default from serial: {worst:.1%} (goal: within 30 %)")
    return 0 if worst <= 0.3 else 1


if __name__ == "__main__":
    sys.exit(main())
