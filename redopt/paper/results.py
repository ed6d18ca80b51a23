"""Results directories of the paper's suites, loaded together: the rows with each case's preview
interval and *reading* (the choices the paper leaves open: Eq. 8's mask, what a preview past the
path's end counts for, the tool, the gain Kv, the plant), and the run logs and scenarios, loaded as
they are asked for.

A scenario counts for the paper's scene its name starts with: ``straight-tool150`` is ``straight``
under another reading (the reading itself is read from the scenario, not from the name).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..bench.results import load
from ..bench.run_folders import load_run
from ..errors import ConfigError, RedoptError
from ..robot import Robot
from ..run import Run
from ..scenario import Scenario, load_scenario

__all__ = ["PaperResults", "load_paper", "INTERVALS", "Reading", "DEFAULT_BUNDLE", "MOST_LIKELY", "READING_FIELDS"]

INTERVALS = (1.2, 0.6, 0.3, 0.15)
CONTROLLERS = ("multipreview", "predictive")
"""The paper's two controllers, the resolvers whose runs have a :class:`Reading`."""
"""The paper's preview intervals t~ [s]."""


@dataclass(frozen=True, order=True)
class Reading:
    """One reading of what the paper leaves open (docs/method.md, Readings).

    Attributes:
        joints: Eq. (8)'s mask: "printed" (joints 1..n-m), "all", or a joint count.
        preview_end: What a preview past the path's end counts for: "hold", "drop", "renormalise".
        tool_length: Tool on the flange [m].
        kv: Null-space gain Kv [1/s].
        plant: The plant's label (e.g. "ideal", "servo_lag(order=1,tau=0.1)").
        duration: The hand path's duration [s] (the paper gives none; claim 3's event sits at
            its end minus t~).
    """

    joints: str
    preview_end: str
    tool_length: float
    kv: float
    plant: str
    duration: float = 10.0

    def differs(self, other: Reading) -> list[str]:
        """Names of the fields in which this reading differs from ``other``."""
        return [f.name for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)]

    def text(self) -> str:
        """e.g. "mask printed, preview_end hold, tool 0 m, Kv 0.3, plant ideal"."""
        return (
            f"mask {self.joints}, preview_end {self.preview_end}, tool {self.tool_length:g} m, "
            f"Kv {self.kv:g}, plant {self.plant}" + (f", path {self.duration:g} s" if self.duration != 10.0 else "")
        )


DEFAULT_BUNDLE = Reading(joints="printed", preview_end="hold", tool_length=0.0, kv=0.3, plant="ideal", duration=10.0)
"""The default bundle: the project's default for each open choice (Eq. 8's mask as printed,
previews past the end held, no tool, Kv = 0.3 1/s, ideal plant, a 10 s path), the reading of
``benchmarks/paper.toml``; not a reading the paper prints as a whole."""

MOST_LIKELY = replace(DEFAULT_BUNDLE, preview_end="renormalise")
"""The reading the paper most likely used (docs/reproduction.md): the default bundle with the
previews past the path's end dropped and the others renormalised (the camera sees only the path)."""

READING_FIELDS = tuple(f.name for f in fields(Reading))


def _joints(effective: str) -> str:
    """Eq. (8)'s mask of a row's effective parameters ("all" for runs made when None meant all)."""
    try:
        value = json.loads(effective).get("joints")
    except (TypeError, ValueError, AttributeError):
        return "all"
    return "all" if value is None else str(value)


def _kv(effective: str) -> float:
    try:
        return float(json.loads(effective).get("kv", np.nan))
    except (TypeError, ValueError, AttributeError):
        return float("nan")


@dataclass
class PaperResults:
    """The rows of one or more results directories (columns ``scene``, ``interval`` [s] and the
    :class:`Reading` fields added), and caches of run logs and scenarios."""

    table: pd.DataFrame
    directories: tuple[Path, ...] = ()
    _runs: dict[str, Run] = field(default_factory=dict, init=False, repr=False)
    _scenarios: dict[str, Scenario] = field(default_factory=dict, init=False, repr=False)

    @property
    def directory(self) -> Path:
        """The first directory."""
        return self.directories[0]

    def run(self, case_id: str) -> Run:
        """The per-step log of one case."""
        if case_id not in self._runs:
            rows = self.table.loc[self.table["case_id"] == case_id, "directory"]
            where = Path(rows.iloc[0]) if len(rows) else self.directory
            self._runs[case_id] = load_run(where, case_id)
        return self._runs[case_id]

    def scenario(self, run: Run) -> Scenario:
        """The scenario of ``run``: its file (``run.scenario_source``), else the shipped scenario of
        its name; loaded once per scenario."""
        ref = run.scenario_source or run.scenario
        if ref not in self._scenarios:
            try:
                self._scenarios[ref] = load_scenario(ref)
            except RedoptError as e:
                raise ConfigError(
                    f"{self.directory}: the scenario of the {run.scenario}/{run.resolver} runs ({ref!r}) "
                    f"does not load, so their robot is unknown: {e}"
                ) from e
        return self._scenarios[ref]

    def robot(self, run: Run) -> Robot:
        """The arm of ``run``'s scenario."""
        return self.scenario(run).robot

    def select(
        self, scene: str, resolver: str, plant: str | None = None, interval: float | None = None, **reading: object
    ) -> pd.DataFrame:
        """The ``ok`` rows of one scene and resolver (and plant, t~ and reading fields, if given), by seed."""
        t = self.table
        sel = (t["scene"] == scene) & (t["resolver"] == resolver) & (t["status"] == "ok")
        if plant is not None:
            sel &= t["plant"] == plant
        if interval is not None:
            sel &= np.isclose(t["interval"], interval)
        for key, value in reading.items():
            sel &= np.isclose(t[key], float(value)) if key in ("kv", "tool_length", "duration") else t[key] == value  # type: ignore[arg-type]
        return t[sel].sort_values("seed")

    def readings(self, scene: str | None = None) -> list[Reading]:
        """The readings with rows of the paper's controllers (of ``scene``; a baseline such as
        ``pinv`` has no reading), the default bundle first, then by how many fields differ from it."""
        t = self.table[(self.table["status"] == "ok") & self.table["resolver"].isin(CONTROLLERS)]
        if scene is not None:
            t = t[t["scene"] == scene]
        found = {
            Reading(str(j), str(p), float(tl), float(kv), str(pl), float(du))
            for j, p, tl, kv, pl, du in t[list(READING_FIELDS)].drop_duplicates().itertuples(index=False)
        }
        return sorted(found, key=lambda r: (len(r.differs(DEFAULT_BUNDLE)), r))

    def main_reading(self, plant: str = "ideal") -> Reading | None:
        """The reading the figures and the prediction tables use: the default bundle on ``plant`` if
        there are rows of it, else the nearest one."""
        candidates = [r for r in self.readings() if r.plant == plant] or self.readings()
        if not candidates:
            return None
        return min(candidates, key=lambda r: len(replace(r, plant=DEFAULT_BUNDLE.plant).differs(DEFAULT_BUNDLE)))

    def only(self, reading: Reading | None, every_plant: bool = True) -> PaperResults:
        """These results restricted to ``reading`` (all plants of it by default), sharing the caches."""
        if reading is None:
            return self
        t = self.table
        keep = (t["joints"] == reading.joints) & (t["preview_end"] == reading.preview_end)
        keep &= np.isclose(t["tool_length"], reading.tool_length) & np.isclose(t["kv"], reading.kv)
        keep &= np.isclose(t["duration"], reading.duration)
        if not every_plant:
            keep &= t["plant"] == reading.plant
        out = PaperResults(t[keep].reset_index(drop=True), self.directories)
        out._runs, out._scenarios = self._runs, self._scenarios
        return out


def load_paper(*directories: str | Path) -> PaperResults:
    """Load one or more results directories of the paper's suites. A case in several (the same
    scenario, resolver label, mask and Kv, seed, plant and perturbation, whatever the code
    version): the last directory's row counts."""
    if not directories:
        raise ConfigError("load_paper: expected at least one results directory")
    frames = []
    res = PaperResults(pd.DataFrame(), tuple(Path(d) for d in directories))
    for d in res.directories:
        df = load(d)
        df["directory"] = str(d)
        df["interval"] = [json.loads(p).get("interval", np.nan) for p in df["params"]]
        df["joints"] = [_joints(e) for e in df["effective_params"]]
        df["kv"] = [_kv(e) for e in df["effective_params"]]
        df["scene"] = [str(s).split("-", 1)[0] for s in df["scenario"]]
        preview_end, tool, duration = {}, {}, {}
        for name, rows in df.groupby("scenario"):
            ok = rows[rows["status"] == "ok"]
            if not len(ok):
                preview_end[name], tool[name], duration[name] = "hold", 0.0, 10.0
                continue
            run = load_run(d, str(ok["case_id"].iloc[0]))
            scn = res.scenario(run)
            preview_end[name], tool[name] = scn.preview_end, scn.tool_length
            duration[name] = scn.trajectory.duration
        df["preview_end"] = df["scenario"].map(preview_end).astype(object)
        df["tool_length"] = df["scenario"].map(tool).astype(float)
        df["duration"] = df["scenario"].map(duration).astype(float)
        frames.append(df)
    # the same case in several directories (also under another code version, so another id): the last counts
    same = ["scenario", "scenario_hash", "label", "joints", "kv", "seed", "plant", "perturb"]
    table = pd.concat(frames, ignore_index=True).drop_duplicates("case_id", keep="last")
    table = table.drop_duplicates([c for c in same if c in table.columns], keep="last").reset_index(drop=True)
    res.table = table
    return res
