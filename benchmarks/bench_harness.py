"""The harness's own cost per case, and its memory, as a sweep grows: N cases of ``pinv`` on a
10-step copy of ``straight`` (``duration = 0.3``; the seeds jitter the start angles, so every case is
distinct while one warm-up covers them all), run with the serial executor into a temporary
directory, then ``write_report`` on it.

Run: ``python benchmarks/bench_harness.py`` (sizes 100, 1000, 10000: about 11 minutes on a 2-core
VM; ``--sizes 100 1000`` for a quick look). Each size runs in a fresh process, so that its peak
memory (``ru_maxrss``) is its own. Per size it prints the total time of ``run_suite``, the summed
time of the cases themselves (each row's ``wall_time_s``, measured in the worker), the harness's
own cost per case (the difference over N: expanding the suite, starting the worker, the warm-up,
sending cases and results through the pipe, saving run logs and rows), the part of it spent writing
the run logs (``Run.save``) and the rows (the results store), the resident memory of the harness
process over its memory before the suite was expanded (the largest while the cases ran; the
largest through the compaction of the table at the end; the peak with the table ``run_suite``
returns, and that table's own size), and the time and peak memory of the report.

Then it fits the harness's cost h(N) = c + a N + b N^2 (least squares over the sizes) and the total
t(N) = a N + b N^2, and extrapolates both to 100,000 cases, beside the goals: the harness's cost per
case under 5 ms at 100,000 cases, memory flat in the number of cases.

Memory is flat when the harness holds a bounded number of bytes a case, so few that 100,000 cases
add little. The criterion: what the harness holds per case, times 100,000, under 16 MB, as the sum of
three slopes, each measured where it is exact or nearly so (the resident memory of one process
varies by a few MB with the allocators' arenas, so a slope fitted to the largest resident memory
of a few sizes cannot resolve 160 bytes a case):

* the suite and the plan: the bytes the loaded suite (its seeds), its lazy expansion and the plan of
  the run (positions, ids, the cases to run, the warm-up's) hold, traced (tracemalloc) at N and N/2
  cases, after the timed run;
* the sweep: the resident memory of the harness a quarter, a half and three quarters of the way
  between two parts (every ``PART_ROWS`` = 1,000 results, from the second part on), its slope over
  the cases done (Theil-Sen: the median of the slopes between two samples, which a step of the
  allocators' moves little) within the largest run of at least 4,000 cases: what finishing a case
  leaves behind;
* the compaction: by how many bytes per row the largest memory of a rewrite of the table grows
  (traced; the rows' ids it decides on, and the whole rewrite, which peaks with one batch), on the
  run's table and its first half, for a run of at least 8,000 cases.

The largest resident memory per size is printed beside (the first part written costs about 12 MB
once: the allocators keep what it used). The table ``run_suite`` returns holds every row, so it is
O(N) by its nature: it is printed, not part of the criterion (nor is the report, which reads the
whole table).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

GOAL_MS = 5.0  # the harness's own cost per case at 100,000 cases [ms]
GOAL_FLAT_MB = 16.0  # memory flat: the fitted slope times 100,000 cases under this [MB]
AT = 100_000
SCENE_STEPS = 10


def _scene(folder: Path) -> Path:
    """A 10-step copy of the shipped ``straight`` (h = 0.03 s, duration 0.3 s)."""
    import tomllib

    from redopt.scenario import scenario_file

    data = tomllib.loads(Path(scenario_file("straight")).read_text())
    text = Path(scenario_file("straight")).read_text()
    duration = data["path"]["duration"]
    assert f"duration = {duration}" in text
    path = folder / "tiny_straight.toml"
    path.write_text(
        text.replace('name = "straight"', 'name = "tiny_straight"').replace(
            f"duration = {duration}", f"duration = {SCENE_STEPS * data['h']:g}"
        )
    )
    return path


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def _rss_mb() -> float:
    """This process's resident memory now [MB]."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


class _Sampler(threading.Thread):
    """The largest resident memory of this process, sampled every 50 ms until ``stop``."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak, self._done = _rss_mb(), threading.Event()
        self.start()

    def run(self) -> None:
        while not self._done.wait(0.05):
            self.peak = max(self.peak, _rss_mb())

    def stop(self) -> float:
        self._done.set()
        self.join()
        return max(self.peak, _rss_mb())


def _cpu_s() -> float:
    """CPU time of this process (the harness; not its worker processes) [s]."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _timed(obj: Any, name: str, spent: dict[str, float], key: str) -> None:
    """Wrap ``obj.name`` (if it has one) so that its calls' time adds up in ``spent[key]``."""
    original = getattr(obj, name, None)
    if original is None:
        return

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0

    setattr(obj, name, wrapper)


def run_one(n: int, folder: Path) -> dict[str, Any]:
    """Expand and run N cases into ``folder/out`` (in this process); the measurements."""
    import pyarrow.parquet  # noqa: F401  (imported before the memory is measured: what a part's writing imports)
    import tqdm  # noqa: F401

    import redopt.bench as bench
    from redopt import limits
    from redopt.bench import store as results
    from redopt.run import Run

    spent: dict[str, float] = {}
    _timed(Run, "save", spent, "run logs")
    # a case's row and run log (saved by a thread of the harness where the store has one)
    _timed(results.ResultsStore, "_save" if hasattr(results.ResultsStore, "_save") else "add", spent, "rows")
    _timed(results.ResultsStore, "close", spent, "close")  # the table written at the end
    samplers: list[_Sampler] = []  # the memory while the cases run, then through the compaction
    running: list[float] = []
    compacting: list[float] = []
    close = results.ResultsStore.close

    def closing(self: Any) -> None:  # the memory of the run itself, before the table is compacted, then with it
        running.append(samplers[-1].stop())
        samplers.append(_Sampler())
        close(self)
        compacting.append(samplers[-1].stop())

    results.ResultsStore.close = closing  # type: ignore[method-assign]
    # when each case's result reached the harness: written into memory taken before the measurement
    # starts (a list of floats would add 32 bytes a case to what is measured)
    arrivals = np.full(n, np.nan)
    arrived = [0]
    add = results.ResultsStore.add

    first: list[float] = []  # the memory at the first result: the suite, the plan, the worker, the warm-up
    between: list[tuple[int, float]] = []  # (cases done, memory) between two parts, from the second on
    quarters = {results.PART_ROWS // 4, results.PART_ROWS // 2, 3 * results.PART_ROWS // 4}

    def adding(self: Any, row: Any, run: Any) -> None:
        arrivals[arrived[0]] = time.perf_counter()
        arrived[0] += 1
        k = arrived[0]
        if k == 1:
            first.append(_rss_mb())
        elif k > results.PART_ROWS and k % results.PART_ROWS in quarters:  # away from a part being written
            between.append((k, _rss_mb()))
        add(self, row, run)

    results.ResultsStore.add = adding  # type: ignore[method-assign]
    scene = _scene(folder)
    data = {
        "name": "harness",
        "scenarios": [str(scene)],
        "seeds": n,
        "time_limit": 60,
        "perturb": {"q0_deg": 0.5},
        "resolvers": [{"name": "pinv"}],
    }
    rss0, cpu0 = _rss_mb(), _cpu_s()
    samplers.append(_Sampler())
    t0 = time.perf_counter()
    with limits.raised(max_cases=max(n, limits.current().max_cases)):
        suite = bench.suite_from_dict(data, str(folder / "harness.toml"))
        expand = time.perf_counter() - t0
        df = bench.run_suite(suite, folder / "out", executor="serial", progress=False, messages=False)
    total = time.perf_counter() - t0
    assert len(df) == n and (df["status"] == "ok").all(), df["reason"].dropna().unique()[:3]
    cases = float(df["wall_time_s"].sum())
    # between two results, what the next case did not spend inside its own wall time: the harness's
    # cost of one case, at the start of the sweep and at its end (a cost that grows shows here)
    wall = df["wall_time_s"].to_numpy(float)
    gaps = np.diff(arrivals) - wall[1:]
    tenth = max(1, len(gaps) // 10)
    peak = _maxrss_mb() - rss0  # before what is measured below
    table_mb = float(df.memory_usage(deep=True).sum()) / 2**20
    del df
    plan_b = _plan_per_case(data, folder, n)
    compact_b = _rewrite_per_case(folder / "out", folder / "scratch", n)
    return {
        "before_s": arrivals[0] - t0 - wall[0],  # expanding, starting the worker, the warm-up, the first send
        "between_ms": float(gaps.mean() * 1e3),
        "gap_first_ms": float(gaps[:tenth].mean() * 1e3),
        "gap_last_ms": float(gaps[-tenth:].mean() * 1e3),
        "after_s": t0 + total - arrivals[-1],  # saving the last case, compacting the table, the worker's end
        "n": n,
        "total_s": total,
        "expand_s": expand,
        "cases_s": cases,
        "harness_s": total - cases,
        "harness_cpu_s": _cpu_s() - cpu0,
        "run_logs_s": spent.get("run logs", 0.0),
        "store_s": spent.get("rows", 0.0) - spent.get("run logs", 0.0) + spent.get("close", 0.0),
        "first_mb": first[0] - rss0,  # at the first result
        "between": [(k, mb - rss0) for k, mb in between],  # a quarter, half, three quarters between two parts
        "plan_b": plan_b,  # bytes per case the suite and the plan hold (traced)
        "compact_b": compact_b,  # bytes per row a rewrite of the table allocates (traced; None: too small)
        "rss_mb": running[0] - rss0,  # while the cases ran
        "compact_mb": max(running[0], compacting[0]) - rss0,  # through the compaction of the table at the end
        "peak_mb": peak,  # with the table run_suite returns
        "table_mb": table_mb,  # that table itself
    }


def _traced(work: Any) -> tuple[float, float]:
    """What the Python and numpy objects made by ``work()`` take [bytes] (tracemalloc): held when it
    returns (what it returns kept alive until then), and the largest at any moment."""
    import tracemalloc

    tracemalloc.start()
    try:
        kept = work()
        held, peak = tracemalloc.get_traced_memory()
        del kept
        return float(held), float(peak)
    finally:
        tracemalloc.stop()


def _plan_per_case(data: dict[str, Any], folder: Path, n: int) -> float:
    """Bytes per case that the suite and the plan of its run hold (the suite with its seeds, its lazy
    expansion, the chosen cases' positions and ids, the cases to run, the warm-up's positions),
    traced at N and N/2 cases, after the timed run: exact, where the resident memory is noisy."""
    import numpy as np

    import redopt.bench as bench
    from redopt import limits
    from redopt.bench.executors import Picked, warm_positions
    from redopt.bench.runner import select

    def plan(size: int) -> Any:
        def work() -> Any:
            suite = bench.suite_from_dict({**data, "seeds": size}, str(folder / "harness.toml"))
            cases = suite.expand()
            chosen = select(cases, None)
            todo = chosen.index[~np.isin(chosen.ids, np.zeros(0, np.uint64))]
            return suite, cases, chosen, todo, warm_positions(Picked(cases, todo))

        return work

    with limits.raised(max_cases=max(n, limits.current().max_cases)):
        half = n // 2
        _traced(plan(half))  # what a first planning leaves (caches, free lists), not counted below
        return (_traced(plan(n))[0] - _traced(plan(half))[0]) / (n - half)


def _rewrite_per_case(out: Path, scratch: Path, n: int) -> float | None:
    """Bytes per row by which the largest memory of a rewrite of the table (the compaction's code)
    grows: traced (Python and numpy objects; Arrow's buffers are one batch's), on copies of the run's
    table, whole and its first half, after the timed run; the larger of its deciding which rows to
    keep (the rows' ids) and the whole rewrite (which peaks with a batch). None when the half is less
    than two batches (below that a batch is the table)."""
    import shutil

    from redopt.bench import results, store

    half = n // 2
    if half < 2 * results.CHUNK:
        return None
    table = results.load(out)
    drop = results.ids64(table["case_id"].iloc[:1])

    def rewrite(rows: int) -> tuple[float, float]:
        shutil.rmtree(scratch, ignore_errors=True)
        scratch.mkdir()
        table.iloc[:rows].to_parquet(scratch / results.RESULTS_FILE, index=False)
        kept_store = store.ResultsStore(scratch)
        deciding = _traced(lambda: store.rows_kept(scratch, drop))[1]
        whole = _traced(lambda: kept_store.drop(drop))[1]  # written again without its first row: as a compaction
        return deciding, whole

    try:
        (d1, w1), (d2, w2) = rewrite(half), rewrite(n)
        return max(d2 - d1, w2 - w1) / (n - half)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def report_one(folder: Path) -> dict[str, Any]:
    from redopt.bench import write_report

    rss0 = _maxrss_mb()
    t0 = time.perf_counter()
    write_report(folder / "out")
    return {"report_s": time.perf_counter() - t0, "report_rss_mb": _maxrss_mb() - rss0}


def _child(args: list[str]) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        sys.exit(f"{' '.join(args)} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def fit(ns: np.ndarray, ts: np.ndarray, constant: bool) -> np.ndarray:
    """Least-squares [c,] a, b of t(N) = [c +] a N + b N^2, weighted so that every size counts alike;
    b is kept >= 0 (a fit with b < 0 is refitted with b = 0)."""
    cols = ([np.ones_like(ns)] if constant else []) + [ns, ns**2]
    A = np.stack(cols, axis=1) / ts[:, None]
    coef = np.linalg.lstsq(A, np.ones_like(ts), rcond=None)[0]
    if coef[-1] < 0:
        coef = np.append(np.linalg.lstsq(A[:, :-1], np.ones_like(ts), rcond=None)[0], 0.0)
    return coef


def theil_sen(x: np.ndarray, mb: np.ndarray) -> float:
    """The slope of ``mb`` [MB] over ``x`` [bytes per unit of x]: the median of the slopes between
    every two samples (Theil-Sen), which a step of the allocator's (its 4 MiB segments) moves less
    than it moves a least-squares line."""
    i, j = np.triu_indices(len(x), 1)
    return float(np.median((mb[j] - mb[i]) / (x[j] - x[i])) * 2**20)


def memory_goal(rows: list[dict[str, Any]]) -> str:
    """The line of the memory goal: what the harness holds per case (the plan and the compaction
    traced, the sweep's resident memory over its cases), its extrapolation to 100,000 cases, the
    verdict; beside it the largest resident memory per size (noisy: the allocators)."""
    from redopt.bench.results import CHUNK
    from redopt.bench.store import PART_ROWS

    last = rows[-1]
    plan = last["plan_b"]
    swept = [r for r in rows if len(r["between"]) >= 9]
    if swept:
        k, mb = np.array(swept[-1]["between"], float).T
        sweep, sweep_on = theil_sen(k, mb), f"over the cases done of the {int(swept[-1]['n']):,}-case run"
    else:
        sweep, sweep_on = 0.0, f"not measured: no size of {4 * PART_ROWS:,} cases or more"
    compacted = [r for r in rows if r["compact_b"] is not None]
    if compacted:
        compact, compact_on = compacted[-1]["compact_b"], f"the {int(compacted[-1]['n']):,}-row table and its half"
    else:
        compact, compact_on = 0.0, f"not measured: no size of {4 * CHUNK:,} cases or more"
    held = plan + max(sweep, 0.0) + max(compact, 0.0)
    at = held * AT / 2**20
    first = rows[0]
    return (
        f"goal: memory flat in the number of cases (criterion: what the harness holds per case, times {AT:,}, under "
        f"{GOAL_FLAT_MB:g} MB) | measured: the suite and the plan {plan:.0f} B per case (held, traced at "
        f"{int(last['n']):,} and half as many cases) + the sweep {sweep:.0f} B (the resident memory between two "
        f"parts, Theil-Sen {sweep_on}) + the compaction {compact:.0f} B (traced, {compact_on}) = {held:.0f} B per "
        f"case -> {at:.1f} MB at {AT:,}: " + ("met" if at < GOAL_FLAT_MB else "NOT met") + "\n"
        f"  largest resident memory (noisy by a few MB: the allocators' arenas; the first part costs about 12 MB): "
        f"while the cases ran {first['rss_mb']:.1f} MB at {int(first['n']):,} cases, {last['rss_mb']:.1f} MB at "
        f"{int(last['n']):,}; through the compaction {first['compact_mb']:.1f} and {last['compact_mb']:.1f} MB; the "
        f"table run_suite returns holds every row: {last['table_mb']:.1f} MB at {int(last['n']):,} cases (peak "
        f"{last['peak_mb']:.0f} MB with it)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--no-report", action="store_true", help="time the runs only")
    parser.add_argument("--run", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--report", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--dir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.run is not None:
        print(json.dumps(run_one(args.run, args.dir)))
        return
    if args.report is not None:
        print(json.dumps(report_one(args.report)))
        return

    import redopt

    print(
        f"redopt {redopt.__version__}, Python {platform.python_version()}, {platform.machine()}, "
        f"{time.strftime('%Y-%m-%d')}; pinv on a {SCENE_STEPS}-step straight, serial executor"
    )
    print(
        "harness: run_suite's time less the cases' own, per case, made of: before the first result (expanding the"
        " suite, starting the worker,\nthe warm-up), between two results (mean over the sweep, over its first and its"
        " last tenth) and after the last one (compacting the table);\nCPU: the harness process's CPU time per case;"
        " logs, rows: saving run logs and rows, per case (a thread of the harness does, beside the next case);\n"
        "memory: the harness process's resident memory over its memory before the suite was expanded: at the first"
        " result (first), the largest while the cases ran,\nthe largest through the compaction of the table at the"
        " end, and the peak with the table run_suite returns (table: that table's own size, every row)"
    )
    print(
        f"{'cases':>6} | {'total':>6} {'cases':>6} | {'harness':>7} {'before':>6} {'between':>7} {'first':>5} "
        f"{'last':>5} {'after':>5} | {'CPU':>5} {'logs':>5} {'rows':>5} | {'first':>5} {'memory':>6} {'compact':>7} "
        f"{'peak':>5} {'table':>5} | {'report':>6} {'memory':>6}"
    )
    print(
        f"{'':>6} | {'[s]':>6} {'[s]':>6} | {'[ms]':>7} {'[s]':>6} {'[ms]':>7} {'[ms]':>5} {'[ms]':>5} {'[s]':>5} | "
        f"{'[ms]':>5} {'[ms]':>5} {'[ms]':>5} | {'[MB]':>5} {'[MB]':>6} {'[MB]':>7} {'[MB]':>5} {'[MB]':>5} | "
        f"{'[s]':>6} {'[MB]':>6}"
    )
    rows = []
    for n in args.sizes:
        with tempfile.TemporaryDirectory(prefix="bench_harness_") as tmp:
            r = _child(["--run", str(n), "--dir", tmp])
            if not args.no_report:
                r |= _child(["--report", tmp])
        rows.append(r)
        rep = f"{r['report_s']:6.1f} {r['report_rss_mb']:6.0f}" if "report_s" in r else f"{'-':>6} {'-':>6}"
        ms = {k: r[k] / n * 1e3 for k in ("harness_s", "harness_cpu_s", "run_logs_s", "store_s")}
        print(
            f"{n:6d} | {r['total_s']:6.1f} {r['cases_s']:6.1f} | {ms['harness_s']:7.2f} {r['before_s']:6.2f} "
            f"{r['between_ms']:7.2f} {r['gap_first_ms']:5.2f} {r['gap_last_ms']:5.2f} {r['after_s']:5.2f} | "
            f"{ms['harness_cpu_s']:5.2f} {ms['run_logs_s']:5.2f} {ms['store_s']:5.2f} | {r['first_mb']:5.1f} "
            f"{r['rss_mb']:6.1f} {r['compact_mb']:7.1f} {r['peak_mb']:5.0f} {r['table_mb']:5.1f} | {rep}",
            flush=True,
        )
    if len(rows) < 2:
        return
    ns = np.array([r["n"] for r in rows], float)
    t = np.array([r["total_s"] for r in rows])
    ta, tb = fit(ns, t, constant=False)
    print(f"fit of the total: t(N) = {ta:.3g} N + {tb:.3g} N^2 s -> {ta * AT + tb * AT**2:,.0f} s at {AT:,} cases")
    # the harness at 100,000: before and after the cases (expanding the suite, compacting the table: linear
    # in N, as the sizes show) fitted as c + a N, and between two results as measured over the last tenth
    # of the largest sweep (a cost that grew with the cases done would show there)
    ends_s = np.array([r["before_s"] + r["after_s"] for r in rows])
    a1, c1 = np.polyfit(ns, ends_s, 1, w=1 / ends_s)
    last = rows[-1]
    ends = (c1 + a1 * AT) / AT * 1e3
    per_case = ends + last["gap_last_ms"]
    print(
        f"fit of the harness's cost before and after the cases: {c1:.3g} + {a1:.3g} N s -> {ends:.2f} ms per case "
        f"at {AT:,}"
    )
    print(
        f"goal: harness cost per case < {GOAL_MS:g} ms at {AT:,} cases | measured: {per_case:.2f} ms extrapolated "
        f"({ends:.2f} ms before and after the cases, {last['gap_last_ms']:.2f} ms between two results over the last "
        f"tenth of {int(ns[-1]):,}, {last['gap_first_ms']:.2f} ms over the first): "
        + ("met" if per_case < GOAL_MS else "NOT met")
    )
    print(memory_goal(rows))
    if "report_s" in rows[-1]:
        report_s = np.array([r["report_s"] for r in rows])
        ra, rb = fit(ns, report_s, constant=False)
        rm = np.array([r["report_rss_mb"] for r in rows])
        print(
            f"report: t(N) = {ra:.3g} N + {rb:.3g} N^2 s -> {ra * AT + rb * AT**2:,.0f} s at {AT:,}; memory "
            f"{rm[0]:.0f} MB at {int(ns[0]):,}, {rm[-1]:.0f} MB at {int(ns[-1]):,} (it reads every run log once, for "
            "the figures)"
        )


if __name__ == "__main__":
    main()
