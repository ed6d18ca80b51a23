"""The QPs of a logged ``qp`` run as a qpbenchmark test set (``redopt export-qps RUN_DIR OUT``).

A run log holds no QPs. :func:`captured_problems` re-simulates the run from its ``run.json``
(``redopt.replay``), keeps a copy of ``QP.problem(obs)`` at every period, and refuses the result
unless the re-simulation reproduced the logged q and q_dot bit for bit. :func:`export_qps` writes
them into OUT: one ``.npz`` per period (P, q, G, h, A, b, lb, ub as ``Problem.to_qpsolvers`` gives
them: the resolver's own scaling, the active collision rows only), ``manifest.json`` (the run and
each period), the test-set module ``redopt_ik.py`` (class ``RedoptIk``, numpy and qpbenchmark
only) and a ``README.md``. Bad input is a ConfigError and nothing is written.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from redopt import __version__, registry
from redopt.errors import ConfigError, RedoptError
from redopt.files import atomic_path, read_bytes, remove
from redopt.replay import check_reproduced, replay
from redopt.resolver import Resolver
from redopt.run import Run
from solvers.qp.joint_dampers import SLACK_BOUND
from solvers.qp.problem import Problem
from solvers.qp.resolver import QP

__all__ = ["captured_problems", "export_qps", "TEST_SET", "MANIFEST"]

TEST_SET = "redopt_ik.py"
"""The test-set module's file name (qpbenchmark loads class ``RedoptIk`` from it)."""
MANIFEST = "manifest.json"
_README = "README.md"
_TEMPLATE = Path(__file__).with_name(TEST_SET)
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")
_PROBLEM_FILE = re.compile(r"([A-Za-z0-9_-]+)_p([0-9]+)\.npz")
"""The name of an exported problem's file (:func:`_name`)."""


def captured_problems(run: Run, source: str | Path | None = None) -> list[Problem]:
    """The QP of every period of ``run`` (a run of the QP resolver), from a re-simulation that
    reproduced the log bit for bit (ConfigError otherwise). ``source``: the scenario file, if not
    the one the run records."""
    captured: list[Problem] = []

    def capture(resolver: Resolver) -> None:
        if not isinstance(resolver, QP):
            raise ConfigError(f"resolver {run.resolver!r} is not the QP resolver")
        build = resolver.problem

        def problem(obs: Any) -> Problem:
            p = build(obs)
            captured.append(p.copy())  # the resolver's buffers are overwritten next period
            return p

        resolver.problem = problem  # type: ignore[method-assign]

    again = replay(run, source, capture)
    check_reproduced(run, again)
    return captured[: run.steps]


def _is_qp_run(run: Run) -> bool:
    try:
        cls = registry.get(run.resolver)
    except RedoptError:
        return False
    return isinstance(cls, type) and issubclass(cls, QP)


def _load_run(run_dir: Path) -> Run:
    if (run_dir / "results.parquet").exists() or (run_dir / "results.jsonl").exists():
        raise ConfigError(f"{run_dir}: a results directory, not a run directory; give one of its runs/ folders")
    run = Run.load(run_dir)
    if not _is_qp_run(run):
        raise ConfigError(
            f"{run_dir}: a run of resolver {run.resolver!r}; only a run of the QP resolver (qp) has QPs to export"
        )
    if run.steps == 0:
        raise ConfigError(f"{run_dir}: the run has no completed period, so no QP to export")
    return run


def _exported(out: Path) -> set[str]:
    """The files of the export in ``out`` by its manifest: the manifest, README, test set and the
    problems it lists, if the list is one an export writes (``STEM_pNNNN.npz`` for N = 0, 1, ...
    of one stem, numbered with the same width); none if there is no such manifest (the folder is
    then not an export, and ``--force`` deletes nothing of it)."""
    try:  # the manifest is data of whoever wrote the folder
        manifest = json.loads(read_bytes(MANIFEST, out, 1 << 26, "export manifest"))
        files = [str(p["file"]) for p in manifest["problems"]]
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return set()
    matches = [_PROBLEM_FILE.fullmatch(f) for f in files]
    if not files or not all(matches):
        return set()
    stems = {m.group(1) for m in matches if m}
    numbers = [m.group(2) for m in matches if m]
    width = max(4, len(str(len(files) - 1)))
    if len(stems) != 1 or numbers != [f"{k:0{width}d}" for k in range(len(files))]:
        return set()
    return {MANIFEST, _README, TEST_SET, *files}


def _own_entries(out: Path) -> list[Path]:
    """What an earlier export wrote in ``out`` (what ``force`` deletes); ConfigError naming the
    rest if it holds anything else."""
    listed = _exported(out)
    own, other = [], []
    for entry in sorted(out.iterdir()):
        name, link = entry.name, entry.is_symlink()
        if not link and entry.is_file() and name in listed:
            own.append(entry)
        elif not link and entry.is_dir() and name == "__pycache__":  # qpbenchmark's import of the module
            own.append(entry)
        else:
            other.append(entry)
    if other:
        shown = ", ".join(p.name for p in other[:5]) + (f" and {len(other) - 5} more" if len(other) > 5 else "")
        raise ConfigError(
            f"--force {out}: holds files an export did not write ({shown}); --force deletes only an export's own "
            "files: move them away or choose another OUT"
        )
    return own


def _check_out(out: Path, run_dir: Path, force: bool) -> list[Path]:
    """What to delete in ``out`` before writing (ConfigError when the export must not go there)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"OUT {out}: exists and is not a directory")
    if out.is_symlink():
        raise ConfigError(f"OUT {out}: is a symbolic link; give the folder it points to")
    here, run = out.resolve(), run_dir.resolve()
    if here == run or run in here.parents:
        raise ConfigError(f"OUT {out}: inside the run directory {run_dir}; choose a folder outside it")
    entries = sorted(out.iterdir()) if out.is_dir() else []
    if not entries:
        return []
    if not force:
        raise ConfigError(f"OUT {out}: exists and is not empty; pass --force to replace an earlier export there")
    return _own_entries(out)


def _name(run: Run, k: int, width: int) -> str:
    stem = _UNSAFE.sub("_", f"{run.scenario}_{run.resolver}_s{run.seed}").strip("_") or "redopt"
    return f"{stem}_p{k:0{width}d}"


def _arrays(p: Problem) -> dict[str, np.ndarray]:
    """P, q, G, h, A, b, lb, ub, as ``p.to_qpsolvers()`` has them (the active collision rows
    only), but G (0, n + m) and h (0,) when no row is active."""
    return {"P": p.P, "q": p.c, "G": p.G[p.active], "h": p.h[p.active], "A": p.A, "b": p.b, "lb": p.lb, "ub": p.ub}


def export_qps(run_dir: str | Path, out: str | Path, force: bool = False, source: str | Path | None = None) -> Path:
    """Write the QPs of the ``qp`` run in ``run_dir`` into ``out`` as the qpbenchmark test set
    ``out/redopt_ik.py`` (see the module docstring); return that path. ``out`` must be new or
    empty; ``force`` replaces an earlier export there (and refuses any other file). ``source``:
    the scenario file, if not the one the run records. ConfigError, before anything is written,
    for a run directory that is not one, not of ``qp`` or not reproduced, or an ``out`` refused."""
    run_dir, out = Path(run_dir), Path(out)
    run = _load_run(run_dir)
    doomed = _check_out(out, run_dir, force)
    problems = captured_problems(run, source)
    status = run.info.get("qp_status", np.zeros(run.steps, dtype=int))
    width = max(4, len(str(run.steps - 1)))
    entries, files = [], {}
    for k, p in enumerate(problems):
        name = _name(run, k, width)
        files[f"{name}.npz"] = _arrays(p)
        entries.append(
            {
                "file": f"{name}.npz",
                "period": k,
                "t": float(run["t"][k]),
                "collision_rows": int(p.active.sum()),
                "resolver_status": int(status[k]),
            }
        )
    first = problems[0]
    manifest = {
        "test_set": "redopt IK",
        "title": f"{run.scenario} / {run.resolver} seed {run.seed}, {run.steps} periods of h = {run.h:g} s",
        "description": _description(run, first),
        "redopt_version": __version__,
        "reproduced": "the re-simulation gave the logged q and qdot bit for bit",
        "variables": {"n": first.n, "m": first.m, "x": "(q_dot [rad/s], delta [m/s])"},
        "run": {
            "directory": str(run_dir),
            **{k: getattr(run, k) for k in ("scenario", "resolver", "params", "seed", "plant", "perturb", "h")},
            "scenario_source": str(source) if source is not None else run.scenario_source,
            "steps": run.steps,
            "status": run.status,
        },
        "problems": entries,
    }
    out.mkdir(parents=True, exist_ok=True)
    for entry in doomed:
        remove(entry.name, out)
    written: list[Path] = []
    try:
        for file, arrays in files.items():
            _write(out / file, out, lambda f, a=arrays: np.savez_compressed(f, **a), binary=True)
            written.append(out / file)
        for file, write in (
            (MANIFEST, lambda f: f.write(json.dumps(manifest, indent=2) + "\n")),
            (_README, lambda f: f.write(_readme(run, first, len(problems)))),
            (TEST_SET, lambda f: f.write(_TEMPLATE.read_text())),
        ):
            _write(out / file, out, write)
            written.append(out / file)
    except BaseException:
        for path in written:
            remove(path.name, out)
        raise
    return out / TEST_SET


def _write(path: Path, root: Path, write: Any, binary: bool = False) -> None:
    """Write through a temporary file in ``path``'s folder, renamed over ``path`` (under ``root``,
    through no link: :func:`redopt.files.inside`)."""
    with atomic_path(os.path.abspath(path), root) as tmp, open(tmp, "wb" if binary else "w") as f:
        write(f)


def _description(run: Run, p: Problem) -> str:
    return (
        f"The QP that redopt's QP resolver solved at each control period of {run.scenario!r} "
        f"(resolver {run.resolver}, seed {run.seed}, plant {run.plant}): {p.n} joint velocities and {p.m} task "
        "slacks; the hand task as equalities with a slack weighted by w_s, joint speed limits and joint-limit "
        "dampers as bounds, collision velocity dampers as inequalities."
    )


def _readme(run: Run, p: Problem, count: int) -> str:
    w_q, w_s = float(run.params["velocity_weight"]), float(run.params["slack_weight"])
    pull = {
        "amsip": "the capped gradient of AMSIP, the avoidance manipulability index",
        "omega": "the capped gradient of omega, the hand manipulability",
    }.get(str(run.params.get("objective")), "none: l = 0")
    if run.params.get("posture_gain"):
        pull += ", plus a pull toward the start posture"
    K3 = len(p.h)
    return f"""# redopt IK test set: {run.scenario} / {run.resolver} seed {run.seed}

{count} quadratic programs, one per control period (h = {run.h:g} s) of one run of redopt's QP
resolver (redundancy resolution of a {p.n}-joint arm by constrained differential IK), exported by
`redopt export-qps` from a re-simulation of the run that reproduced its logged joint angles bit for
bit. `manifest.json` records the run (scenario, resolver settings, seed, plant, perturbation) and
each period (file, time t [s], active collision rows, the resolver's status: 0 solved).

## The problem of a period

Variables x = (q_dot, delta): {p.n} joint velocities [rad/s], then {p.m} task slacks [m/s] (rad/s on
a pose task's angular rows).

    min  1/2 x^T P x + q^T x        P = diag(w_q I, w_s I),  q = (-w_q l, 0)
    s.t. A x = b                     the hand task: J q_dot + delta = r_dot_d + Kp (r_d - r)
         G x <= h                    collision velocity dampers: n^T J_p q_dot <= xi (d - d_s) / (d_i - d_s)
         lb <= x <= ub               joint speed limits and joint-limit dampers on q_dot; +-{SLACK_BOUND:g} on delta

- Objective: w_q = {w_q:g}, w_s = {w_s:g} (tracking first: the slack is nearly zero unless a
  constraint forbids the task). l is the joint velocity the null space is pulled toward:
  {pull}.
  The scaling is the resolver's own, as it solved it.
- Equalities: one row per task coordinate, A = [J I].
- Inequalities: of the {K3} damper rows (three witness points per link-body pair), only those
  closer to their body than the influence distance are in G (zero in the slack columns); a
  period with none has G and h with no rows (the test set passes None).
- Bounds: finite everywhere.

Each `.npz` holds P, q, G, h, A, b, lb, ub (qpsolvers' names and layout).

## Running qpbenchmark

`redopt_ik.py` is the test set (class `RedoptIk`; numpy and qpbenchmark only). With OUT this
folder, from anywhere:

    qpbenchmark OUT/redopt_ik.py --results-path OUT/results.csv run --author NAME
    qpbenchmark OUT/redopt_ik.py --results-path OUT/results.csv run --solver daqp --author NAME

`run` solves every problem with every installed solver (or the one of `--solver`) at each of
qpbenchmark's settings groups (`default`, `low_accuracy`, `mid_accuracy`, `high_accuracy`, with
its tolerances), adds the rows to results.csv (problems already there are skipped; `--rerun`) and
writes the report `redopt_ik.md` beside it. `--settings` limits the run to one group, but
qpbenchmark 2.7's report then fails (it expects every group; results.csv is written first).
`list_problems` lists the problems. The `.npz` files also load one by one with
`qpsolvers.Problem.load`.
"""
