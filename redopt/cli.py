"""The ``redopt`` command line (docs/cli.md): one simulation, a benchmark suite and its report,
the paper's reproduction, and the list of scenarios and resolvers."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import json
import os
import shutil
import sys
import textwrap
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ConfigError, RedoptError, ResultsLostError, UnknownNameError, ValueRangeError
from .files import plain

if TYPE_CHECKING:
    from .bench.plan import SuitePlan
    from .resolver import Resolver
    from .scenario import Scenario

__all__ = ["main", "build_parser", "DESCRIPTION"]

DESCRIPTION = (
    "redopt compares redundancy-resolution methods for redundant robot arms: simulate one scenario "
    "with one resolver (run), run a benchmark suite and write its report (bench, report), reproduce "
    "the paper's claims (reproduce), export a qp run's QPs as a qpbenchmark test set (export-qps), see runs "
    "in 3-D in the browser (show), and list what is installed (list)."
)
EPILOG = (
    "Start with `redopt list`, then `redopt run straight --resolver pinv`. Every command has --help; "
    "docs/cli.md describes them all."
)
_RUN_FILES = ("run.npz", "run.json", "metrics.json", "run.png")


def _demo(args: argparse.Namespace) -> int:
    """Print the PA10's hand position, omega and AMSI along a joint-space motion."""
    from . import amsi, omega, pa10

    if not 2 <= args.steps <= 10_000:
        raise ValueRangeError(f"--steps: expected a whole number from 2 to 10000, got {args.steps}")
    robot = pa10()
    deg = np.pi / 180
    q0 = np.array([0, 30, 0, 60, 0, 45, 0]) * deg
    q1 = np.array([45, 45, 30, 90, -30, 45, 0]) * deg
    s = np.linspace(0.0, 1.0, args.steps)
    Q = q0 + s[:, None] * (q1 - q0)
    P, W, A = robot.hand_position(Q), omega(robot, Q), amsi(robot, Q)
    print(
        f"{robot.name}: avoidance points {', '.join(robot.point_names)} "
        f"(structural ranks {', '.join(str(p.rank) for p in robot.points)})"
    )
    print(f"{'s':>5} {'x [m]':>8} {'y [m]':>8} {'z [m]':>8} {'omega':>8} {'AMSI':>10}")
    for si, p, w, a in zip(s, P, W, A, strict=True):
        print(f"{si:5.2f} {p[0]:8.4f} {p[1]:8.4f} {p[2]:8.4f} {w:8.4f} {a:10.3e}")
    return 0


def _parse_params(pairs: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in pairs:
        if "=" not in item:
            raise ConfigError(f"--param: expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        if key.strip() in out:
            raise ConfigError(f"--param: {key.strip()!r} given twice")
        out[key.strip()] = value.strip()
    return out


def _loop_of(scenario: Any, args: argparse.Namespace) -> dict[str, Any]:
    """The scenario's timing rule with the ``--sampling``, ``--latency`` and ``--late`` given."""
    from .loop import LATE_POLICIES, SAMPLINGS, check_latency

    given: dict[str, Any] = {}
    for key, choices in (("sampling", SAMPLINGS), ("late", LATE_POLICIES)):
        value = getattr(args, key)
        if value is not None:
            if value not in choices:
                raise UnknownNameError(f"--{key}: unknown value {value!r:.40}; allowed: {', '.join(choices)}")
            given[key] = value
    if args.latency is not None:
        try:
            latency: str | float = float(args.latency)
        except ValueError:
            latency = args.latency
        given["latency"] = check_latency(latency, "--latency")
    return scenario.loop.updated(given).as_dict()


def _run(args: argparse.Namespace) -> int:
    """Simulate one scenario with one resolver; print metrics; write run, metrics.json and a figure.

    The run happens in a worker process (``serial`` executor), so the time limit holds even inside
    native code, and the resolver's prints never reach stdout (``--json`` prints one object)."""
    from . import registry
    from .bench.case import Case
    from .bench.suite import effective_params, redopt_version
    from .config import read_text
    from .files import no_links, write_text
    from .fingerprint import code_fingerprint
    from .scenario import load_instance, scenario_file

    if args.seed < 0 or args.seed > 2**63 - 1:
        raise ValueRangeError(f"--seed: expected a whole number from 0 to 2^63 - 1, got {args.seed}")
    if not args.time_limit > 0:
        raise ValueRangeError(f"--time-limit: expected a number of seconds > 0, got {args.time_limit}")
    if args.out is not None and not args.out.strip():
        raise ConfigError("--out: expected a non-empty value")
    file = scenario_file(args.scenario)
    text = read_text(file)
    scenario, perturbation = load_instance(text, str(file), args.seed)
    params = _parse_params(args.param)
    cls = registry.get(args.resolver)
    cls.check_requirements()
    try:
        effective = effective_params(args.resolver, params)
    except RedoptError:
        raise
    except BaseException as e:  # a plug-in's constructor that fails: a configuration error of this run
        raise ConfigError(f"resolver {args.resolver!r} with {params or 'its defaults'}: {type(e).__name__}: {e}") from e
    try:  # the settings against this scene (e.g. a gain the period makes unstable): refused before any run
        registry.make(args.resolver, **params).check_scenario(scenario)
    except RedoptError:
        raise
    except Exception as e:
        raise ConfigError(f"resolver {args.resolver!r}: check_scenario raised {type(e).__name__}: {e}") from e
    case = Case(
        scenario=scenario.name,
        scenario_hash="",
        resolver=args.resolver,
        params={k: registry.coerce_param(args.resolver, cls.parameters()[k], v) for k, v in params.items()},
        effective=effective,
        fingerprint=code_fingerprint(cls),
        version=redopt_version(),
        seed=args.seed,
        plant=_plant_of(scenario),
        time_limit=args.time_limit,
        perturb=perturbation.as_dict(),
        scenario_text=text,
        scenario_source=str(file),
        loop=_loop_of(scenario, args),
    )
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{args.resolver}-s{args.seed}-{case.case_id}"
    from .bench.executors import execute  # loaded once the arguments hold: a refusal does not wait for them
    from .bench.runner import check_out
    from .plot import save_run_figure

    _refuse_nonempty(out, args.force, given=bool(args.out))
    check_out(out)
    no_links(".", out)  # a link among what --force keeps is refused before the run, not at its write
    results: list[tuple[dict[str, object], object]] = []
    if not (args.json or args.quiet):
        print(f"running {scenario.name} / {args.resolver} seed {args.seed} into {out} ...", file=sys.stderr)
    execute([case], lambda job, row, run: results.append((row, run)), "serial")
    row, run = results[0]
    if run is None:
        print(f"redopt: run failed: {row['reason']}", file=sys.stderr)
        if args.json:
            print(json.dumps({"status": "failed", "reason": row["reason"]}))
        return 1
    from .metrics import metrics
    from .run import Run

    if not isinstance(run, Run):
        raise TypeError(f"expected a Run, got {type(run).__name__}")
    scores = metrics(run)
    run.save(out)
    write_text("metrics.json", json.dumps(scores, indent=2) + "\n", out)
    save_run_figure(run, out / "run.png", root=out)
    if args.json:
        print(json.dumps(scores))
    elif args.quiet:
        reason = f" ({run.reason})" if run.reason else ""
        print(f"{scenario.name} / {args.resolver} seed {args.seed}: {run.status}{reason}; wrote {out}/")
    else:
        print(f"{scenario.name} / {args.resolver} {case.params} seed {args.seed}: {run.status} {run.reason}")
        for key, value in scores.items():
            if key in ("status", "reason"):
                continue
            print(f"  {key:28s} {value:.6g}" if isinstance(value, float) else f"  {key:28s} {value}")
        print(f"wrote {out}/{', '.join(_RUN_FILES)}")
    return 0 if run.status == "ok" else 1


def _refuse_nonempty(out: Path, force: bool, given: bool) -> None:
    """ConfigError if ``out`` holds anything and ``force`` is not given (``--force`` overwrites
    the run's own files there and touches nothing else). ``given``: whether --out named it."""
    if out.is_dir() and any(out.iterdir()) and not force:
        what = f"--out {out}" if given else f"{out} (the default folder: this case ran before)"
        raise ConfigError(
            f"{what}: exists and is not empty; pass --force to overwrite its {', '.join(_RUN_FILES)}, "
            "or choose another --out"
        )


def _plant_of(scenario: Scenario) -> dict[str, object]:
    """The scenario's own plant as a plant table (what ``make_plant`` takes)."""
    return {"type": scenario.plant.name, **scenario.plant.params()}


def _data(args: argparse.Namespace) -> int:
    """``redopt data fetch|certify|status mbm``: the MotionBenchMaker problems (docs/problems.md)."""
    from .problems import mbm

    if (args.action == "convert") != (args.dataset == "moveit"):
        raise ConfigError(
            "data: convert takes moveit (redopt data convert moveit --scene S --request R --out F); "
            "mbm takes fetch, certify or status"
        )
    if args.action == "convert":
        return _convert_moveit(args)
    if args.action == "fetch":
        path = mbm.fetch(args.source, progress=not args.no_progress)
        print(f"mbm: the problems are in {path} (sha256 checked); certify them with `redopt data certify mbm`")
        return 0
    if args.action == "certify":
        files, missing = mbm.resolve(args.problems, progress=not args.no_progress)
        print(f"mbm: {len(files)} problems certified, {len(missing)} without a certificate; in {mbm.data_dir()}")
        return 0
    have = (mbm.data_dir() / "problems.tar.bz2").is_file()
    print(f"mbm: data {'in ' + str(mbm.data_dir()) if have else 'not fetched (redopt data fetch mbm)'}")
    for family in mbm.FAMILIES:
        records = mbm.catalogue(family).values()
        done = sum(r.get("status") == "certified" for r in records)
        print(f"  {family}: {len(records)} of {mbm.PROBLEMS} looked at, {done} certified")
    return 0


def _convert_moveit(args: argparse.Namespace) -> int:
    """A MoveIt planning scene and request of the user's as a certified scenario file on the Panda."""
    from . import limits
    from .files import write_text
    from .problems import read_problem
    from .problems.certificate import NoCertificateError
    from .problems.convert import convert, to_toml

    for flag in ("scene", "request", "out"):
        if not getattr(args, flag):
            raise ConfigError(f"data convert moveit: --{flag} is required")
    out = Path(args.out)
    if not out.name.endswith(".toml"):
        raise ConfigError(f"--out {args.out}: expected a new .toml file")
    if out.exists() or out.is_symlink():
        raise ConfigError(f"--out {args.out}: exists; choose a new file")
    name = out.stem if limits.check_name(out.stem) is None else "moveit_problem"
    problem = read_problem(args.scene, args.request, name)
    try:
        made = convert(problem, name, f"MoveIt problem {Path(args.scene).name} / {Path(args.request).name}")
    except NoCertificateError as e:
        raise ConfigError(f"{args.scene}: no certified path: {e.reason}") from e
    write_text(out.name, to_toml(made.scenario, "a MoveIt problem"), out.parent)
    record = made.record
    print(
        f"wrote {out} ({record['planner']}, {record['waypoints']} waypoints, "
        f"{record['clearance_m'] * 1e3:.1f} mm clear)"
    )
    return 0


def _list(args: argparse.Namespace) -> int:
    """List shipped scenarios and registered resolvers with their parameters."""
    from . import registry
    from .presets import PRESETS
    from .scenario import load_scenario, shipped_scenarios
    from .settings import command_line_value, readable_type

    width = max(60, min(shutil.get_terminal_size((100, 24)).columns, 120)) - 1

    def say(text: str, first: str, rest: str) -> None:  # whole lines: wrapped, never cut
        for line in textwrap.wrap(text, width, initial_indent=first, subsequent_indent=rest) or [first.rstrip()]:
            print(line)

    print("scenarios:")
    for name in shipped_scenarios():
        sc = load_scenario(name)
        say(f"{name:12s} {sc.description} ({sc.duration:g} s, h = {sc.h:g} s)", "  ", " " * 15)
    print("robots (redopt.load_robot(NAME), or a URDF file; docs/robots.md):")
    for name, make in PRESETS.items():
        r = make()
        say(
            f"{name:12s} {r.name}, {r.dof} joints, {len(r.links)} capsules, avoidance points "
            f"{', '.join(r.point_names)}",
            "  ",
            " " * 15,
        )
    print("resolvers:")
    for name in registry.available():
        try:
            cls = registry.get(name)
        except Exception as e:  # a broken plug-in is listed with its error, not fatal
            say(f"{name:12s} (failed to load: {e})", "  ", " " * 15)
            continue
        say(f"{name:12s} {_summary(cls.__doc__)}".rstrip(), "  ", " " * 15)
        missing = _missing(cls)
        if missing:
            say(f"(not installed: needs {missing})", " " * 15, " " * 15)
        try:
            params = cls.parameters()
        except Exception as e:  # a plug-in's broken parameters(): listed with its error, not fatal
            say(f"(its parameters() failed: {type(e).__name__}: {e})", " " * 6, " " * 6)
            continue
        for p in params.values():  # name, type, default, range and unit; then the doc, wrapped
            default = "" if p.default is inspect.Parameter.empty else f" = {command_line_value(p.default)}"
            say(f"{p.name} : {readable_type(p.annotation)}{default}  {p.describe()}".rstrip(), " " * 6, " " * 10)
            say(p.doc, " " * 10, " " * 10)
    return 0


def _missing(cls: type[Resolver]) -> str:
    """What a resolver lacks here: its missing modules and install command ("" if none), never fatal."""
    try:
        missing = cls.missing_requirements()
    except Exception as e:  # a plug-in's broken requires
        return f"(its requires failed: {type(e).__name__}: {e})"
    hint = getattr(cls, "install_hint", "")
    return f"{', '.join(missing)}; {hint}" if missing and hint else ", ".join(missing)


def _summary(doc: str | None) -> str:
    """The first paragraph of a docstring, on one line."""
    paragraph = (doc or "").strip().split("\n\n", 1)[0]
    return " ".join(paragraph.split())


def _bench(args: argparse.Namespace) -> int:
    """Run a benchmark suite into a results directory, then write its report."""
    from . import limits
    from .bench.executors import check_executor
    from .bench.suite_file import load_suite  # the suite is read (and refused) before pandas loads

    check_executor(args.executor, args.workers, args.scheduler)
    for flag, value in (("--max-cases", args.max_cases), ("--max-steps", args.max_steps)):
        if value < 1:
            raise ValueRangeError(f"{flag}: expected a whole number >= 1, got {value}")
    for flag, text in (("--out", args.out), ("--only", args.only)):
        if text is not None and not text.strip():
            raise ConfigError(f"{flag}: expected a non-empty value")
    if args.retry_failed and not args.resume:
        raise ConfigError("--retry-failed: only with --resume")
    with limits.raised(max_cases=args.max_cases, max_steps=args.max_steps):
        suite = load_suite(args.suite)
        out = Path(args.out) if args.out else Path("results") / suite.name
        from .bench.plan import plan_suite
        from .bench.report import write_report
        from .bench.runner import run_suite

        if args.dry_run:
            plan = plan_suite(suite, out, args.resume, args.only, args.retry_failed, args.force)
            if not args.quiet:
                _print_plan(plan)
            print(plan.summary())
            return 0
        table = run_suite(
            suite,
            out,
            executor=args.executor,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            only=args.only,
            retry_failed=args.retry_failed,
            progress=not (args.quiet or args.no_progress),
            force=args.force,
            messages=not args.quiet,
        )
    report = write_report(out)
    failed = int((table["status"] != "ok").sum())
    print(f"{len(table)} cases ({failed} failed); report: {report}")
    return 0


def _print_plan(plan: SuitePlan) -> None:
    """One line per case of a ``SuitePlan``: id, scenario, resolver label, seed, plant, action."""
    rows = [("case id", "scenario", "resolver", "seed", "plant", "action")]
    for pc in plan.cases:
        c = pc.case
        action = "run" if pc.why == "new" else f"{pc.action} ({pc.why})"
        rows.append((c.case_id, c.scenario, c.label, str(c.seed), c.plant_label, action))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        print("  ".join(f"{v:{w}s}" for v, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1])


def _report(args: argparse.Namespace) -> int:
    """Write report.md and figures for an existing results directory."""
    from .bench import write_report

    if args.reference is not None and not args.reference.strip():
        raise ConfigError("--reference: expected a non-empty value")
    print(f"report: {write_report(args.directory, reference=args.reference)}")
    return 0


def _export_qps(args: argparse.Namespace) -> int:
    """Write the QPs of a logged qp run as a qpbenchmark test set (solvers.qp.export)."""
    from solvers.qp.export import export_qps

    for flag, text in (("RUN_DIR", args.run_dir), ("OUT", args.out), ("--scenario", args.scenario)):
        if text is not None and not text.strip():
            raise ConfigError(f"{flag}: expected a non-empty value")
    path = export_qps(Path(args.run_dir), Path(args.out), force=args.force, source=args.scenario)
    count = len(json.loads((path.parent / "manifest.json").read_text())["problems"])
    print(
        f"wrote {count} QPs (the run re-simulated, q bit for bit as logged) and the test set {path}; "
        f"run: qpbenchmark {path} --results-path {path.parent / 'results.csv'} run --author NAME"
    )
    return 0


def _carried(files: list[str]) -> str:
    """One line naming the mesh files a recording carries (it embeds them: whoever opens it has them)."""
    if not files:
        return "it carries no mesh file"
    folder = os.path.commonpath([os.path.dirname(f) for f in files])
    names = [os.path.relpath(f, folder) for f in files]
    shown = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return f"it carries {len(files)} mesh file(s) from {folder}: {shown}"


def _show(args: argparse.Namespace) -> int:
    """Serve a 3-D viewer of one run, or of several overlaid, in the browser until Ctrl-C; or write
    its recording or a screenshot and exit (docs/viewer.md)."""
    import time

    from .viewer import viser_missing

    missing = viser_missing()
    if missing:
        print(f"redopt: error: {missing}", file=sys.stderr)
        return 2
    from .viewer import Viewer, load_runs

    if args.influence is not None and not (np.isfinite(args.influence) and args.influence > 0):
        raise ValueRangeError(f"--influence: expected a distance > 0 [m], got {args.influence}")
    if not 0 <= args.port <= 65535:
        raise ValueRangeError(f"--port: expected a port number from 0 to 65535, got {args.port}")
    runs = load_runs(args.runs)
    files_only = bool(args.record or args.screenshot)
    viewer = Viewer(runs, port=0 if files_only else args.port, influence=args.influence, any_mesh=args.any_mesh)
    try:
        viewer.set_time(args.time)
        if args.record:
            print(f"wrote {viewer.record(args.record)} (open it in a browser; docs/viewer.md)")
            print(_carried(viewer.meshes))
        if args.screenshot:
            from .viewer.browser import Browser

            with Browser(size=(1280, 900)) as browser:
                browser.open(viewer.url)
                if not viewer.wait_for_client(30.0):
                    raise ConfigError("--screenshot: Chromium did not connect to the viewer within 30 s")
                browser.settled_screenshot(args.screenshot)
            print(f"wrote {args.screenshot}")
        if files_only:
            return 0
        print(f"viewer of {'; '.join(s.label for s in viewer.scenes)}: {viewer.url} (Ctrl-C to stop)")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("redopt: viewer stopped", file=sys.stderr)
        return 0
    finally:
        viewer.stop()


def _reproduce(args: argparse.Namespace) -> int:
    """Tables and figures of the paper's claims from results directories of the paper's suites."""
    from .paper import write_reproduction

    first, *more = args.directory
    path = write_reproduction(first, args.out, *more)
    if not args.quiet:
        print(path.read_text().split("\n## Figures\n")[0].rstrip() + "\n")
    print(f"reproduction: {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``redopt`` command line: every command and option (docs/cli.md lists them all)."""
    from . import __version__

    parser = argparse.ArgumentParser(prog="redopt", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"redopt {__version__}", help="print the version")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", help="what to do (each has --help):")
    output = argparse.ArgumentParser(add_help=False)  # what run, bench and reproduce print
    output.add_argument(
        "-q", "--quiet", action="store_true", help="print only errors and the final summary line (no bars, no notes)"
    )
    output.add_argument("--no-progress", action="store_true", help="no progress bars (the messages stay)")

    demo = sub.add_parser("demo", help="print hand position, omega and AMSI along a PA10 motion")
    demo.add_argument("--steps", type=int, default=11, help="number of samples along the motion (11)")
    demo.set_defaults(func=_demo)

    run = sub.add_parser("run", parents=[output], help="simulate one scenario with one resolver")
    run.add_argument("scenario", help="a shipped scenario name or a path to a scenario .toml")
    run.add_argument("--resolver", required=True, help="a registered resolver name (see `redopt list`)")
    run.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="resolver parameter (repeatable); a list as 0.5,0.3,0.2, a table as JSON, none, true/false",
    )
    run.add_argument(
        "--seed", type=int, default=0, help="seed: the GA's draws and the scene's perturbation (default 0)"
    )
    run.add_argument(
        "--out", help="output directory (default runs/SCENARIO-RESOLVER-sSEED-CASEID); must be new or empty"
    )
    run.add_argument("--force", action="store_true", help="write into a non-empty --out, overwriting the run's files")
    run.add_argument(
        "--time-limit", type=float, default=600.0, help="seconds before the run is stopped, native code too (600)"
    )
    run.add_argument("--sampling", help="the loop's sampling rule: continuous or held (default: the scenario's)")
    run.add_argument(
        "--latency", help="when a command takes effect: none, measured or seconds (default: the scenario's)"
    )
    run.add_argument("--late", help="a command later than the period: apply or drop (default: the scenario's)")
    run.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    run.set_defaults(func=_run)

    bench = sub.add_parser("bench", parents=[output], help="run a benchmark suite and write its report")
    bench.add_argument("suite", help="suite file (TOML), e.g. benchmarks/default.toml")
    bench.add_argument("--out", help="results directory (default results/SUITE_NAME); must be new or empty")
    bench.add_argument(
        "--executor",
        default="process",
        help="process (default: pinned workers), serial (one worker), inline (this process), dask",
    )
    bench.add_argument("--workers", type=int, help="worker processes (default: the cores less one, at least 1)")
    bench.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (with --executor dask)")
    bench.add_argument("--resume", action="store_true", help="continue: skip cases already in the results directory")
    bench.add_argument("--retry-failed", action="store_true", help="with --resume, run failed cases again")
    bench.add_argument(
        "--force",
        action="store_true",
        help="start over: delete what redopt wrote in --out first (refused if it holds other files)",
    )
    bench.add_argument("--dry-run", action="store_true", help="list the cases it would run and skip, and write nothing")
    bench.add_argument("--only", metavar="PATTERN", help="glob on case id or scenario/label/seed")
    bench.add_argument("--max-cases", type=int, default=5000, metavar="N", help="refuse suites of more cases (5000)")
    bench.add_argument(
        "--max-steps", type=int, default=100_000, metavar="N", help="refuse cases of more control periods (100000)"
    )
    bench.set_defaults(func=_bench)

    report = sub.add_parser("report", help="write report.md and figures for a results directory")
    report.add_argument("directory", help="a results directory of `redopt bench`")
    report.add_argument(
        "--reference",
        metavar="LABEL",
        help="add the column 'step time / LABEL': each step time relative to this resolver's "
        "(default: the suite's reference, if it sets one)",
    )
    report.set_defaults(func=_report)

    export = sub.add_parser(
        "export-qps", help="write the QPs of a logged qp run as a qpbenchmark test set (one problem per period)"
    )
    export.add_argument(
        "run_dir", metavar="RUN_DIR", help="a run directory of the qp resolver (`redopt run ... --out`)"
    )
    export.add_argument("out", metavar="OUT", help="output folder: must be new or empty")
    export.add_argument(
        "--force", action="store_true", help="replace an earlier export in OUT (refused if OUT holds other files)"
    )
    export.add_argument("--scenario", metavar="FILE", help="the run's scenario file, if not where run.json says")
    export.set_defaults(func=_export_qps)

    rep = sub.add_parser(
        "reproduce",
        parents=[output],
        help="tables and figures of the paper's claims from paper-suite results directories",
    )
    rep.add_argument(
        "directory",
        nargs="+",
        help="results of `redopt bench benchmarks/paper.toml` (and of the sensitivity suites paper_*.toml: "
        "their readings are tabled beside it)",
    )
    rep.add_argument("--out", help="output directory (default: the first DIRECTORY/reproduction)")
    rep.set_defaults(func=_reproduce)

    show = sub.add_parser("show", help="a 3-D viewer of runs in the browser: time slider, clearance, metrics")
    show.add_argument(
        "runs",
        nargs="+",
        metavar="RUN",
        help="a run directory (`redopt run --out`), or a results directory then a case id (or a unique "
        "prefix of one); several runs on the same scene are overlaid",
    )
    show.add_argument(
        "--port", type=int, default=8080, help="port on 127.0.0.1 (8080; the next free one if busy; 0: any)"
    )
    show.add_argument(
        "--influence",
        type=float,
        metavar="METRES",
        help="links closer than this to a body show amber (default: the run's influence_distance, else 0.1)",
    )
    show.add_argument("--time", type=float, default=0.0, metavar="SECONDS", help="the time shown first (0)")
    show.add_argument(
        "--record", metavar="FILE", help="write the scene and its playback to FILE (.html or .viser) and exit"
    )
    show.add_argument(
        "--screenshot", metavar="PNG", help="write a screenshot taken in headless Chromium (1280x900) and exit"
    )
    show.add_argument(
        "--any-mesh",
        action="store_true",
        help="draw (and record) visual mesh files outside their URDF's own folders too (default: not drawn)",
    )
    show.set_defaults(func=_show)

    lst = sub.add_parser("list", help="list scenarios and resolvers with their parameters")
    lst.set_defaults(func=_list)

    data = sub.add_parser("data", help="published problem sets: fetch them, certify their problems (docs/problems.md)")
    data.add_argument(
        "action",
        choices=("fetch", "certify", "status", "convert"),
        help="fetch the data; certify problems; say what is here; convert one MoveIt problem (moveit)",
    )
    data.add_argument(
        "dataset", choices=("mbm", "moveit"), help="mbm: MotionBenchMaker's 700 Panda problems; moveit: files of yours"
    )
    data.add_argument("--scene", metavar="YAML", help="convert moveit: the planning scene file")
    data.add_argument("--request", metavar="YAML", help="convert moveit: the motion plan request file")
    data.add_argument("--out", metavar="TOML", help="convert moveit: the scenario file to write (new)")
    data.add_argument("--from", dest="source", metavar="FILE", help="fetch: a local copy of the source distribution")
    data.add_argument(
        "--problems", default="mbm:*/*", metavar="SPEC", help="certify: which (mbm:FAMILY/N, FAMILY/A-B, */*)"
    )
    data.add_argument("--no-progress", action="store_true", help="no progress bars")
    data.set_defaults(func=_data)
    return parser


@contextlib.contextmanager
def _notes(quiet: bool) -> Iterator[None]:
    """With ``--quiet``, drop the notes on compiling (here and in the workers)."""
    from .compiled import notes_to

    if quiet:
        with notes_to(None):
            yield
    else:
        yield


def _one_line_warning(
    message: Warning | str, category: type[Warning], filename: str, lineno: int, line: str | None = None
) -> str:
    """Python's warning line, with the message on that line (a name from a file with a line break
    in it cannot forge a line of its own)."""
    return f"{filename}:{lineno}: {category.__name__}: {plain(str(message))}\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for a usage or configuration error)."""
    from .interrupt import install

    args = build_parser().parse_args(argv)
    install()
    warnings.formatwarning = _one_line_warning
    saved_stderr, sys.stderr = sys.stderr, _Forgiving(sys.stderr)
    try:
        with _notes(getattr(args, "quiet", False)):
            return int(args.func(args))
    except ResultsLostError as e:  # the run itself failed: not a mistake of the command
        print(f"redopt: error: {plain(str(e))}", file=sys.stderr)
        return 1
    except RedoptError as e:
        print(f"redopt: error: {plain(str(e))}", file=sys.stderr)  # a name with a line break stays on the line
        return 2
    except BrokenPipeError:  # the reader went away (`redopt list | head`): not an error
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a file system that refuses (read-only, full, gone): one line, not a traceback
        where = f"{e.filename}: " if e.filename else ""
        print(f"redopt: error: {plain(where + str(e.strerror or e))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("redopt: interrupted; finished cases are saved (continue with --resume)", file=sys.stderr)
        return 130
    finally:
        sys.stderr = saved_stderr


class _Forgiving:
    """stderr that cannot fail the command: progress bars and notes written to a full or closed
    device are lost, the run goes on (its results go to files, its summary to stdout)."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return int(self._stream.write(text))
        except (OSError, ValueError):
            return len(text)

    def flush(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._stream.flush()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


if __name__ == "__main__":
    sys.exit(main())
