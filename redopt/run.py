"""The record of one simulation: per-step arrays plus what produced them; saved as ``run.npz``
(arrays) and ``run.json`` (everything else) in a directory.

The schema is declared once: :data:`STEP_ARRAYS` lists the per-step arrays (the simulator logs
exactly these, in this order), and the fields of :class:`Run` other than ``arrays`` and
``q_final`` are the keys of ``run.json``, in their order.
"""

from __future__ import annotations

import json
import os
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError
from .files import atomic_path, make_dirs, open_read, read_bytes
from .geometry.pairs import per_link_min
from .loop import LATE_POLICIES, SAMPLINGS, check_latency
from .perturb import read_perturbation

__all__ = ["Run", "StepArray", "STEP_ARRAYS", "STEP_ARRAY_NAMES", "MAX_RUN_BYTES"]

MAX_RUN_BYTES = 1 << 31
"""[B] The most a run's arrays may take once read (run.npz uncompressed), and the largest
run.json read: a log of 100,000 steps on 30 pairs takes about 50 MB."""


@dataclass(frozen=True)
class StepArray:
    """One per-step array of a run: shape (K,) when ``width`` is None, else (K, width) with
    ``width`` a number or ``"dof"`` (joints) or ``"pairs"`` (link-body pairs)."""

    name: str
    doc: str
    width: int | str | None = None

    def empty(self, dof: int, pairs: int) -> NDArray[np.float64]:
        """The array of a run without steps."""
        if self.width is None:
            return np.empty((0,))
        width = {"dof": dof, "pairs": pairs}.get(str(self.width), self.width)
        return np.empty((0, int(width)))


STEP_ARRAYS: tuple[StepArray, ...] = (
    StepArray("t", "time at the start of the period [s]"),
    StepArray("q", "joint angles q(t) [rad]", "dof"),
    StepArray(
        "qdot",
        "commanded joint velocity after clipping [rad/s]: the command's value at its sample (t, q(t)), of the "
        'command that acts at the period\'s end (latency "none": the one computed at t)',
        "dof",
    ),
    StepArray("hand", "hand position [m]", 3),
    StepArray("target", "hand target r_d(t) [m]", 3),
    StepArray(
        "orientation_error",
        "a pose task's hand orientation error at t: the norm of the task's angular rows of the rotation vector "
        "of R_d R^T, the angle between hand and target rotation [rad]; 0 for a position task",
    ),
    StepArray(
        "compute_time",
        "wall time of step() plus one evaluation of its law [s]; NaN in a period without a sample (the "
        "controller was still computing a late command)",
    ),
    StepArray("compute_cpu", "CPU time of the same, of the thread that ran it [s]"),
    StepArray(
        "latency",
        "the time from this period's sample to its command's effect [s] (0 under latency \"none\"; a dropped "
        "command's too); NaN in a period without a sample",
    ),
    StepArray("amsi", "AMSI at q(t)"),
    StepArray("amsip", "AMSIP at q(t)"),
    StepArray("omega", "hand manipulability at q(t)"),
    StepArray("distance", "signed distance of every link-body pair [m]", "pairs"),
    StepArray("limit_hit", "whether a joint position or speed limit acted during the period"),
    StepArray(
        "joint_limit_hit",
        "whether a joint's position was clipped into its limits at the period's end (the command would have "
        "carried it past them)",
    ),
)
"""The per-step arrays of every run, in the order they are saved."""
STEP_ARRAY_NAMES = tuple(a.name for a in STEP_ARRAYS)

_NOT_META = ("arrays", "q_final")  # the fields saved in run.npz, not run.json


@dataclass
class Run:
    """One simulation's log. ``arrays`` holds the :data:`STEP_ARRAYS` and ``info/<name>`` entries
    (one row per step, from ``Command.info``); ``q_final`` is q at the end of the last completed
    period."""

    scenario: str
    resolver: str
    params: dict[str, Any]
    seed: int
    plant: str
    h: float
    pair_names: tuple[str, ...]
    link_names: tuple[str, ...]
    pair_links: tuple[int, ...]
    status: str = "ok"
    reason: str = ""
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    q_final: NDArray[np.float64] | None = None
    scenario_source: str = ""
    """The scenario's file, an absolute path where it was one (a URDF it names is found from there)."""
    scenario_text: str = ""
    """The scenario file's text as it ran (``redopt.replay.rebuild_scenario`` loads it, so a run
    opens from any folder and after its file changed; "" in logs of an earlier redopt)."""
    files: dict[str, str] = field(default_factory=dict)
    """The robot's files as they ran (``Robot.files``: a URDF and its meshes, absolute path to
    SHA-256, 16 hex digits); a replay names each that has changed since. Empty for a preset."""
    geometry: str = ""
    """The distance backend the resolver optimised on (``Resolver.geometry``: "sdf", "kernel",
    "fcl"; "" for none)."""
    sampling: str = "continuous"
    """How each command acted over its period (``Scenario.sampling``): "continuous" or "held"."""
    latency: str | float = "none"
    """When each command took effect (``redopt.loop``): "none", "measured", seconds, or "replay"
    (the latencies of another run's log)."""
    late: str = "apply"
    """What happened to a command later than the period: "apply" or "drop"."""
    perturb: dict[str, float] | None = None
    """The perturbation the scene instance was drawn with at ``seed`` (a bench case's: the suite's
    ``[perturb]`` or the file's); None: the scenario file's own (``redopt run``)."""

    @property
    def steps(self) -> int:
        """Completed control periods."""
        return int(len(self.arrays.get("t", ())))

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.arrays[key]

    def link_clearance(self) -> dict[str, NDArray[np.float64]]:
        """Per link with at least one pair (ascending), its smallest pair distance at each step
        (steps,) [m], by link name."""
        d = self.arrays.get("distance", np.empty((0, len(self.pair_names))))
        links = sorted(set(self.pair_links))
        per_link = per_link_min(d, self.pair_links)
        return {self.link_names[li]: per_link[:, i] for i, li in enumerate(links)}

    @property
    def info(self) -> dict[str, NDArray[Any]]:
        """The resolver's logged arrays, by name."""
        return {k[5:]: v for k, v in self.arrays.items() if k.startswith("info/")}

    def meta(self) -> dict[str, Any]:
        """What ``run.json`` holds: every field but the arrays, in field order (tuples as lists)."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in fields(self)
            if f.name not in _NOT_META
        }

    def save(self, directory: str | Path, root: str | Path | None = None) -> Path:
        """Write run.npz and run.json into ``directory`` (created), each atomically and through no
        link there (:func:`redopt.files.atomic_path`); with ``root`` (a results directory),
        ``directory`` is relative to it and every folder on the way is opened without following a
        link, so a run folder swapped for one meanwhile is not written through."""
        base = Path(directory) if root is None else Path(root)
        rel = Path(".") if root is None else Path(directory)
        d = make_dirs(rel, base)
        arrays = dict(self.arrays)
        if self.q_final is not None:
            arrays["q_final"] = self.q_final
        _atomic(rel / "run.npz", base, lambda f: np.savez_compressed(f, **arrays), binary=True)  # type: ignore[arg-type]
        _atomic(rel / "run.json", base, lambda f: f.write(json.dumps(self.meta(), indent=2, default=_jsonable)))
        return d

    @classmethod
    def load(cls, directory: str | Path, root: str | Path | None = None) -> Run:
        """Read a run written by :meth:`save` (ConfigError naming the file and field if malformed;
        links and files that are not regular or too large, :data:`MAX_RUN_BYTES`, refused); with
        ``root``, ``directory`` is under it and checked as well."""
        d = Path(directory)
        base = d if root is None else Path(root)
        try:
            text = read_bytes(os.path.abspath(d / "run.json"), base, MAX_RUN_BYTES, "run.json").decode("utf-8")
            with open_read(os.path.abspath(d / "run.npz"), base, MAX_RUN_BYTES, "run.npz") as npz, np.load(npz) as z:
                if not hasattr(z, "zip"):
                    raise ConfigError(f"{d / 'run.npz'}: not an .npz archive of arrays")
                size = _npz_bytes(z)
                if size > MAX_RUN_BYTES:
                    raise ConfigError(
                        f"{d / 'run.npz'}: its arrays would take {size} bytes, more than a run may ({MAX_RUN_BYTES})"
                    )
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError as e:
            raise ConfigError(f"{d}: not a run directory (needs run.json and run.npz)") from e
        except (OSError, ValueError, UnicodeDecodeError, TypeError, MemoryError, EOFError) as e:
            if isinstance(e, ConfigError):
                raise
            raise ConfigError(f"{d}: run.json or run.npz unreadable ({type(e).__name__}: {str(e)[:120]})") from e
        try:
            meta = json.loads(text)
        except RecursionError as e:
            raise ConfigError(f"{d / 'run.json'}: nested too deeply to be a run's record") from e
        except ValueError as e:  # JSONDecodeError, and an integer of thousands of digits
            raise ConfigError(f"{d / 'run.json'}: not JSON a run can hold ({str(e)[:120]})") from e
        if not isinstance(meta, dict):
            raise ConfigError(f"{d / 'run.json'}: expected a JSON object, got {type(meta).__name__}")
        known = [f for f in fields(cls) if f.name not in _NOT_META]
        unknown = sorted(set(meta) - {f.name for f in known})
        if unknown:
            raise ConfigError(f"{d / 'run.json'}: unknown field(s) {unknown}; a run has {[f.name for f in known]}")
        missing = [f.name for f in known if f.name not in meta and _required(f)]
        if missing:
            raise ConfigError(f"{d / 'run.json'}: {missing[0]}: required field is missing")
        for f in known:
            if f.name in meta and str(f.type).startswith("tuple"):
                if not isinstance(meta[f.name], list):
                    raise ConfigError(f"{d / 'run.json'}: {f.name}: expected a list, got {type(meta[f.name]).__name__}")
                meta[f.name] = tuple(meta[f.name])
        _check_meta(meta, d / "run.json")
        run = cls(**meta, arrays=arrays, q_final=arrays.pop("q_final", None))
        _check_arrays(run, d / "run.npz")
        return run


_META_TYPES: dict[str, type | tuple[type, ...]] = {
    "scenario": str,
    "resolver": str,
    "params": dict,
    "seed": int,
    "plant": str,
    "h": (int, float),
    "status": str,
    "reason": str,
    "scenario_source": str,
    "scenario_text": str,
    "files": dict,
    "geometry": str,
    "sampling": str,
    "latency": (str, int, float),
    "late": str,
}


def _check_meta(meta: dict[str, Any], where: Path) -> None:
    """ConfigError naming the field unless run.json's values have the types a run has."""
    for key, kind in _META_TYPES.items():
        if key in meta and (not isinstance(meta[key], kind) or isinstance(meta[key], bool)):
            raise ConfigError(f"{where}: {key}: expected {_kind_name(kind)}, got {type(meta[key]).__name__}")
    if not (isinstance(meta.get("h"), int | float) and 0 < float(meta["h"]) < 1e3):
        raise ConfigError(f"{where}: h: expected a control period > 0 [s], got {meta.get('h')!r:.40}")
    for key, item in (("pair_names", str), ("link_names", str), ("pair_links", int)):
        values = meta.get(key, ())
        if not all(isinstance(v, item) and not isinstance(v, bool) for v in values):
            raise ConfigError(f"{where}: {key}: expected a list of {item.__name__} values")
    links = len(meta.get("link_names", ()))
    if len(meta.get("pair_links", ())) != len(meta.get("pair_names", ())) or any(
        not 0 <= i < links for i in meta.get("pair_links", ())
    ):
        raise ConfigError(f"{where}: pair_links: expected one link index in [0, {links}) per pair name")
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in meta.get("files", {}).items()):
        raise ConfigError(f"{where}: files: expected a table of file paths to hash texts")
    if meta.get("perturb") is not None:  # the suite's own check of a [perturb] table
        if not isinstance(meta["perturb"], dict):
            raise ConfigError(f"{where}: perturb: expected a table of numbers or null")
        read_perturbation(meta["perturb"], str(where))
    if isinstance(meta.get("seed"), int) and not 0 <= meta["seed"] <= 2**63 - 1:
        raise ConfigError(f"{where}: seed: expected a whole number from 0 to 2^63 - 1")
    if "sampling" in meta and meta["sampling"] not in SAMPLINGS:
        raise ConfigError(f"{where}: sampling: expected one of {', '.join(SAMPLINGS)}, got {meta['sampling'][:40]!r}")
    if "late" in meta and meta["late"] not in LATE_POLICIES:
        raise ConfigError(f"{where}: late: expected one of {', '.join(LATE_POLICIES)}, got {meta['late'][:40]!r}")
    if "latency" in meta and meta["latency"] != "replay":
        check_latency(meta["latency"], f"{where}: latency")


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(
        {"str": "text", "dict": "a table", "int": "a whole number", "float": "a number"}[k.__name__] for k in kinds
    )


def _check_arrays(run: Run, where: Path) -> None:
    """ConfigError naming the array unless run.npz holds what the run's steps, joints and pairs say:
    every step array and ``info/*`` with one row per step, of a numeric (or text) type and width."""
    arrays = run.arrays
    t = arrays.get("t")
    if t is None or t.ndim != 1 or t.dtype.kind not in "fiu":
        raise ConfigError(f"{where}: t: expected the step times, a 1-D array of numbers")
    steps = t.shape[0]
    h = float(run.h)
    if steps and not np.allclose(t, h * np.arange(steps), rtol=0.0, atol=1e-9 * max(1.0, h * steps)):
        raise ConfigError(f"{where}: t: expected the period starts 0, h, 2 h, ... (h = {h:g} s)")
    q = arrays.get("q")
    dof = q.shape[1] if q is not None and q.ndim == 2 else None
    widths = {"dof": dof, "pairs": len(run.pair_names)}
    for a in STEP_ARRAYS:
        x = arrays.get(a.name)
        if x is None:
            continue  # an array an earlier version did not log
        width = widths.get(str(a.width), a.width) if a.width is not None else None
        shape = (steps,) if a.width is None else (steps, width)
        if x.dtype.kind not in "fiub" or x.shape != shape:
            raise ConfigError(
                f"{where}: {a.name}: expected numbers of shape {shape} ({steps} steps), got {x.dtype} {x.shape}"
            )
    latency = arrays.get("latency")
    if latency is not None and np.any((latency < 0) | (latency > 1e3)):  # NaN: a period without a sample
        raise ConfigError(f"{where}: latency: expected latencies in [0, 1000] s (NaN where no sample was taken)")
    for name, x in arrays.items():
        if name.startswith("info/") and (x.ndim == 0 or x.shape[0] != steps or x.dtype.kind not in "fiubU"):
            raise ConfigError(f"{where}: {name}: expected one row of numbers or text per step ({steps}), got {x.shape}")
    if run.q_final is not None and (
        run.q_final.dtype.kind not in "fiu" or (dof is not None and run.q_final.shape != (dof,))
    ):
        raise ConfigError(f"{where}: q_final: expected {dof} joint values, got {run.q_final.shape}")


def _npz_bytes(z: Any) -> int:
    """What the arrays of the open ``.npz`` ``z`` take once read [B]: each member's size as its own
    header declares it (shape times item size), not what the archive says of the file."""
    total = 0
    members = set(z.zip.namelist())
    for name in z.files:
        if name + ".npy" not in members:
            raise ConfigError(f"run.npz: member {name[:80]!r} is not an array (.npy)")
        with z.zip.open(name + ".npy") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        total += int(np.prod(shape, dtype=object)) * max(1, dtype.itemsize)
    return total


def _required(f: Any) -> bool:
    return f.default is MISSING and f.default_factory is MISSING


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _atomic(path: Path, root: Path, write: Any, binary: bool = False) -> None:
    """Write through a temporary file in the same directory, then rename over ``path``
    (``redopt.files.atomic_path``: the file gets the mode of every other output file)."""
    with atomic_path(path, root) as tmp, open(tmp, "wb" if binary else "w") as f:
        write(f)
