"""The MPC resolver's two solve modes side by side, per robot: IPOPT to convergence (early-stopped,
``solver = "ipopt"``) and the real-time iteration (``solver = "rti"``: one SQP step a period on
ProxQP), at N = 10, the NLP compiled to C, closed loop over each whole scene (the harness's own
timing); then a new robot's cold start, and each goal beside its measurement.

Run: ``python benchmarks/bench_mpc.py [--scenes a,b,...] [--no-cold]``. Goals (issue 32):

- Panda, every pair of ``panda_pick``: step median < 5 ms, p95 < 10 ms, 0 failed solves; no deadline
  missed on the Panda scenes; tracking <= 0.1 mm RMS and <= 1 mrad on every robot scene;
- the PA10 kept: ``cluttered`` median < 3 ms, p95 < 10 ms;
- a new robot's first MPC run steps within 60 s of a cold cache (``REDOPT_CACHE`` an empty folder).

The collision goals (``crossing``, ``panda_emerging``, never deeper than ``pinv``) are
``benchmarks/bench_clearance.py``'s. Takes 10-20 minutes on 2 cores from a warm cache (each new
NLP compiles once, 30-90 s). docs/resolvers.md (The MPC resolver) has the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import subprocess
import sys
import tempfile

import numpy as np

import redopt
from redopt import registry
from redopt.simulate import simulate

SCENES = ("cluttered", "panda_pick", "panda_wipe", "panda_shelf", "iiwa_window")
MODES = ("ipopt", "rti")

_COLD = """
import time, numpy as np
t0 = time.perf_counter()
from redopt import registry, load_scenario
from redopt.simulate import observe
sc = load_scenario({scene!r})
r = registry.make("mpc", solver={mode!r})
r.reset(sc, np.random.default_rng(0))
r.step(observe(sc, 0.0, sc.q0, sc.q0))
print(time.perf_counter() - t0)
"""


def run(scene: str, mode: str) -> dict[str, float]:
    """One closed-loop run's figures."""
    sc = redopt.load_scenario(scene)
    with contextlib.redirect_stdout(io.StringIO()):
        result = simulate(sc, registry.make("mpc", solver=mode))
    m = redopt.metrics(result)
    t = result["compute_time"][3:] * 1e3
    return {
        "median": float(np.median(t)),
        "p95": float(np.percentile(t, 95)),
        "failed": int(result.info["mpc_failed"].sum()),
        "iterations": float(np.mean(result.info["mpc_iterations"])),
        "rms": m["tracking_rms_m"] * 1e3,
        "angle": m["orientation_max_rad"] * 1e3,
        "misses": int(np.sum(result["compute_time"] > sc.h)),
        "steps": result.steps,
        "scaled": int(np.sum(result.info["mpc_guard_scale"] < 1)),
    }


def start_times(scene: str, mode: str) -> tuple[float, float]:
    """Seconds from a fresh process to the end of its first step: on an empty compile cache (cold),
    then again on the cache that run filled (warm)."""
    times = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "REDOPT_CACHE": cache}
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", _COLD.format(scene=scene, mode=mode)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            times.append(float(out.stdout.strip().splitlines()[-1]))
    return times[0], times[1]


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-start measurement")
    args = ap.parse_args()
    scenes = [s for s in args.scenes.split(",") if s]
    print(f"redopt {redopt.__version__}, numpy {np.__version__}, {platform.machine()}; N = 10, compiled")
    print(
        f"{'scene':12s} {'mode':6s} | {'median':>7s} {'p95':>7s} [ms] | {'failed':>6s} {'iter':>5s} | "
        f"{'RMS [mm]':>9s} {'max angle [mrad]':>16s} | misses | guard scaled"
    )
    results: dict[tuple[str, str], dict[str, float]] = {}
    for scene in scenes:
        for mode in MODES:
            r = results[scene, mode] = run(scene, mode)
            print(
                f"{scene:12s} {mode:6s} | {r['median']:7.2f} {r['p95']:7.2f}      | {r['failed']:6d} "
                f"{r['iterations']:5.1f} | {r['rms']:9.4f} {r['angle']:16.3f} | {r['misses']:6d} | {r['scaled']}",
                flush=True,
            )
        a, b = results[scene, "rti"], results[scene, "ipopt"]
        print(f"{scene:12s} rti / ipopt: median {a['median'] / b['median']:.2f}, p95 {a['p95'] / b['p95']:.2f}")
    mode = registry.get("mpc")().solver
    print(f"goals, for the default solver ({mode!r}):")
    if "panda_pick" in scenes:
        p = results["panda_pick", mode]
        ok = p["median"] < 5 and p["p95"] < 10 and p["failed"] == 0
        print(f"  panda_pick: median {p['median']:.2f} ms, p95 {p['p95']:.2f} ms, {p['failed']} failed: {verdict(ok)}")
    panda = [s for s in scenes if s.startswith("panda")]
    misses = sum(int(results[s, mode]["misses"]) for s in panda)
    print(f"  no deadline missed on {', '.join(panda)}: {misses} missed: {verdict(misses == 0)}")
    robots = [s for s in scenes if s != "cluttered"]
    worst_rms = max(results[s, mode]["rms"] for s in robots) if robots else float("nan")
    worst_angle = max(results[s, mode]["angle"] for s in robots) if robots else float("nan")
    ok = worst_rms <= 0.1 and worst_angle <= 1.0
    print(f"  tracking on the robot scenes: worst {worst_rms:.4f} mm RMS, {worst_angle:.3f} mrad: {verdict(ok)}")
    if "cluttered" in scenes:
        c = results["cluttered", mode]
        ok = c["median"] < 3 and c["p95"] < 10
        print(f"  PA10 cluttered kept: median {c['median']:.2f} ms, p95 {c['p95']:.2f} ms: {verdict(ok)}")
    if not args.no_cold:
        for m in MODES:
            cold, warm = start_times("panda_pick", m)
            print(
                f"  start, a new robot (panda_pick, {m}): first step {cold:.0f} s after the process started on an "
                f"empty cache, {warm:.1f} s on a warm one: {verdict(cold < 60)}"
            )


if __name__ == "__main__":
    main()
