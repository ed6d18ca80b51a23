"""The record of one simulation: per-step arrays plus what produced them; saved as ``run.npz``
(arrays) and ``run.json`` (everything else) in a directory."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError

__all__ = ["Run", "STEP_ARRAYS"]

STEP_ARRAYS = {
    "t": "time at the start of the period [s], (K,)",
    "q": "joint angles q(t) [rad], (K, dof)",
    "qdot": "commanded joint velocity at t after clipping [rad/s], (K, dof)",
    "hand": "hand position [m], (K, 3)",
    "target": "hand target r_d(t) [m], (K, 3)",
    "compute_time": "wall time of step() plus one evaluation of its law [s], (K,)",
    "compute_cpu": "CPU time of the same, of the thread that ran it [s], (K,)",
    "amsi": "AMSI at q(t), (K,)",
    "amsip": "AMSIP at q(t), (K,)",
    "omega": "hand manipulability at q(t), (K,)",
    "distance": "signed distance of every link-body pair [m], (K, pairs)",
    "limit_hit": "whether a joint position or speed limit acted during the period, (K,)",
}


@dataclass
class Run:
    """One simulation's log. ``arrays`` holds the STEP_ARRAYS and ``info/<name>`` entries (one row per
    step, from ``Command.info``); ``q_final`` is q at the end of the last completed period."""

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
    """The scenario's file (``redopt.load_scenario(run.scenario_source)`` gives it back)."""

    @property
    def steps(self) -> int:
        """Completed control periods."""
        return int(len(self.arrays.get("t", ())))

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.arrays[key]

    @property
    def info(self) -> dict[str, NDArray[Any]]:
        """The resolver's logged arrays, by name."""
        return {k[5:]: v for k, v in self.arrays.items() if k.startswith("info/")}

    def meta(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "resolver": self.resolver,
            "params": self.params,
            "seed": self.seed,
            "plant": self.plant,
            "h": self.h,
            "pair_names": list(self.pair_names),
            "link_names": list(self.link_names),
            "pair_links": list(self.pair_links),
            "status": self.status,
            "reason": self.reason,
            "scenario_source": self.scenario_source,
        }

    def save(self, directory: str | Path) -> Path:
        """Write run.npz and run.json into ``directory`` (created), each atomically."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        arrays = dict(self.arrays)
        if self.q_final is not None:
            arrays["q_final"] = self.q_final
        _atomic(d / "run.npz", lambda f: np.savez_compressed(f, **arrays), binary=True)  # type: ignore[arg-type]
        _atomic(d / "run.json", lambda f: f.write(json.dumps(self.meta(), indent=2, default=_jsonable)))
        return d

    @classmethod
    def load(cls, directory: str | Path) -> Run:
        """Read a run written by :meth:`save`."""
        d = Path(directory)
        try:
            meta = json.loads((d / "run.json").read_text())
            with np.load(d / "run.npz") as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError as e:
            raise ConfigError(f"{d}: not a run directory (needs run.json and run.npz)") from e
        q_final = arrays.pop("q_final", None)
        meta["pair_names"] = tuple(meta["pair_names"])
        meta["link_names"] = tuple(meta["link_names"])
        meta["pair_links"] = tuple(meta["pair_links"])
        meta.setdefault("scenario_source", "")
        return cls(**meta, arrays=arrays, q_final=q_final)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _atomic(path: Path, write: Any, binary: bool = False) -> None:
    """Write through a temporary file in the same directory, then rename over ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
