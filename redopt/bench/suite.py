"""Benchmark suites: a TOML file of scenarios x resolvers (with parameter grids) x seeds x plants,
expanded into :class:`Case` objects with stable ids. Everything is validated at load time, before
anything runs. See docs/benchmarks.md for the format."""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import resolvers
from ..config import Table, read_toml
from ..errors import ConfigError, RedoptError
from ..plant import PLANT_KEYS, read_plant_table
from ..scenario import load_scenario

__all__ = ["Case", "ResolverSpec", "Suite", "load_suite", "suite_from_dict", "case_id"]

_TOP = (
    "name",
    "title",
    "description",
    "scenarios",
    "seeds",
    "plants",
    "time_limit",
    "resolvers",
    "all_resolvers",
)


@dataclass(frozen=True)
class Case:
    """One simulation of a suite: everything that determines its numbers, and its stable id."""

    scenario: str
    scenario_hash: str
    resolver: str
    params: dict[str, Any]
    seed: int
    plant: dict[str, Any]
    time_limit: float
    scenario_ref: str = ""
    """Where to load the scenario from (a path resolved against the suite file); not in the id."""

    @property
    def case_id(self) -> str:
        return case_id(self.identity())

    def identity(self) -> dict[str, Any]:
        """The configuration the id hashes (the time limit is not part of it)."""
        return {
            "scenario": self.scenario,
            "scenario_hash": self.scenario_hash,
            "resolver": self.resolver,
            "params": self.params,
            "seed": self.seed,
            "plant": self.plant,
        }

    @property
    def label(self) -> str:
        """Resolver name plus the parameters set in the suite, e.g. ``gradient(gain=50)``."""
        if not self.params:
            return self.resolver
        return f"{self.resolver}({', '.join(f'{k}={_short(v)}' for k, v in sorted(self.params.items()))})"

    @property
    def plant_label(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in sorted(self.plant.items()) if k != "type")
        return f"{self.plant['type']}({extra})" if extra else str(self.plant["type"])

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.identity(),
            "time_limit": self.time_limit,
            "scenario_ref": self.scenario_ref or self.scenario,
        }


def _short(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def case_id(identity: dict[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of the canonical JSON of a case's identity."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ResolverSpec:
    """A resolver of a suite: fixed ``params`` and a ``grid`` of values to sweep (cartesian)."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)

    def combinations(self) -> list[dict[str, Any]]:
        keys = sorted(self.grid)
        return [
            {**self.params, **dict(zip(keys, values, strict=True))}
            for values in itertools.product(*(self.grid[k] for k in keys))
        ]


@dataclass(frozen=True)
class Suite:
    """A parsed suite file."""

    name: str
    title: str
    description: str
    scenarios: tuple[str, ...]
    scenario_hashes: dict[str, str]
    scenario_refs: dict[str, str]
    resolvers: tuple[ResolverSpec, ...]
    seeds: dict[str, tuple[int, ...]]
    """Seeds per scenario."""
    plants: tuple[dict[str, Any], ...]
    time_limit: float
    source: str
    source_hash: str

    def cases(self, only: str | None = None) -> list[Case]:
        """Every case, in a stable order; ``only`` keeps those whose id or
        ``scenario/label/seed`` matches the glob pattern."""
        out = []
        for scn in self.scenarios:
            for spec in self.resolvers:
                for params in spec.combinations():
                    for plant in self.plants:
                        for seed in self.seeds[scn]:
                            out.append(
                                Case(
                                    scn,
                                    self.scenario_hashes[scn],
                                    spec.name,
                                    params,
                                    seed,
                                    plant,
                                    self.time_limit,
                                    self.scenario_refs[scn],
                                )
                            )
        if only:
            out = [
                c
                for c in out
                if fnmatch.fnmatch(c.case_id, only) or fnmatch.fnmatch(f"{c.scenario}/{c.label}/{c.seed}", only)
            ]
        return out


def load_suite(path: str | Path) -> Suite:
    """Parse and validate a suite file (ConfigError naming file, field and allowed values)."""
    p = Path(path)
    raw = p.read_bytes() if p.exists() else b""
    return suite_from_dict(read_toml(p), str(p), hashlib.sha256(raw).hexdigest())


def suite_from_dict(data: dict[str, Any], source: str = "<suite>", source_hash: str = "") -> Suite:
    top = Table(data, source, "", _TOP)
    name = top.string("name", Path(source).stem)
    title = top.string("title", name)
    description = top.string("description", "")
    entries = top.strings("scenarios")
    if not entries:
        raise top.error("scenarios", "expected at least one scenario")
    scenarios: list[str] = []
    hashes: dict[str, str] = {}
    refs: dict[str, str] = {}
    for entry in entries:
        ref = _resolve(entry, source)
        try:
            sc = load_scenario(ref)
        except RedoptError as e:
            raise ConfigError(f"{source}: scenarios: {entry!r}: {e}") from e
        if sc.name in refs:
            raise top.error("scenarios", f"two entries name the scenario {sc.name!r} ({refs[sc.name]!r} and {entry!r})")
        scenarios.append(sc.name)
        refs[sc.name] = ref
        hashes[sc.name] = hashlib.sha256(Path(sc.source).read_bytes()).hexdigest()[:16]
    seeds = _seeds(top, scenarios, [str(e) for e in entries])
    plants = _plants(top)
    time_limit = top.number("time_limit", 600.0, positive=True)
    specs = _resolvers(top, source)
    top.done()
    return Suite(
        name,
        title,
        description,
        tuple(scenarios),
        hashes,
        refs,
        tuple(specs),
        seeds,
        plants,
        time_limit,
        source,
        source_hash,
    )


def _resolve(scenario: str, source: str) -> str:
    """A scenario path in a suite is relative to the suite file."""
    if scenario.endswith(".toml") and not Path(scenario).is_absolute():
        candidate = Path(source).parent / scenario
        if candidate.exists():
            return str(candidate)
    return scenario


def _seeds(top: Table, scenarios: list[str], entries: list[str]) -> dict[str, tuple[int, ...]]:
    """``seeds``: a count, a list, or a table of either per scenario (keyed by name or entry)."""
    v = top.raw("seeds", [0])
    if isinstance(v, dict):
        keys = dict(zip(entries, scenarios, strict=True)) | {s: s for s in scenarios}
        unknown = sorted(set(v) - set(keys))
        if unknown:
            raise top.error("seeds", f"unknown scenario(s) {unknown}; the suite's scenarios: {', '.join(scenarios)}")
        per = {keys[k]: _seed_list(top, f"seeds.{k}", x) for k, x in v.items()}
        missing = sorted(set(scenarios) - set(per))
        if missing:
            raise top.error("seeds", f"no seeds for scenario(s) {missing}")
        return per
    seeds = _seed_list(top, "seeds", v)
    return {s: seeds for s in scenarios}


def _seed_list(top: Table, field: str, v: Any) -> tuple[int, ...]:
    if isinstance(v, int) and not isinstance(v, bool):
        if v < 1:
            raise top.error(field, f"expected a count >= 1 or a list of seeds, got {v}")
        return tuple(range(v))
    if not isinstance(v, list) or not v or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in v):
        raise top.error(field, f"expected a count >= 1 or a non-empty list of whole numbers >= 0, got {v!r}")
    if len(set(v)) != len(v):
        raise top.error(field, f"duplicate seeds in {v}")
    return tuple(v)


def _plants(top: Table) -> tuple[dict[str, Any], ...]:
    v = top.raw("plants", ["ideal"])
    if not isinstance(v, list) or not v:
        raise top.error("plants", f"expected a non-empty list of plant names or tables, got {v!r}")
    out = []
    for i, item in enumerate(v):
        if isinstance(item, str):
            item = {"type": item}
        plant = read_plant_table(Table(item, top.source, f"plants[{i}]", PLANT_KEYS))
        out.append(plant)
    return tuple(out)


def _resolvers(top: Table, source: str) -> list[ResolverSpec]:
    entries = top.raw("resolvers", [])
    all_resolvers = top.raw("all_resolvers", False)
    if not isinstance(all_resolvers, bool):
        raise top.error("all_resolvers", f"expected true or false, got {all_resolvers!r}")
    if not isinstance(entries, list):
        raise top.error("resolvers", "expected an array of tables [[resolvers]]")
    specs = []
    for i, entry in enumerate(entries):
        t = Table(entry, source, f"resolvers[{i}]", ("name", "params", "grid"))
        name = t.string("name")
        try:
            cls = resolvers.get(name)
        except RedoptError as e:
            raise t.error("name", str(e)) from e
        spec = cls.parameters()
        params = _check_params(t, "params", name, spec, grid=False)
        grid = _check_params(t, "grid", name, spec, grid=True)
        t.done()
        specs.append(ResolverSpec(name, params, grid))
    if all_resolvers:
        listed = {s.name for s in specs}
        specs += [ResolverSpec(n) for n in resolvers.available() if n not in listed]
    if not specs:
        raise top.error("resolvers", "expected at least one [[resolvers]] entry or all_resolvers = true")
    return specs


def _check_params(t: Table, key: str, name: str, spec: dict[str, Any], grid: bool) -> dict[str, Any]:
    raw = t.raw(key, {})
    if not isinstance(raw, dict):
        raise t.error(key, f"expected a table of parameter = {'[values]' if grid else 'value'}")
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k not in spec:
            valid = ", ".join(spec) or "(none)"
            raise t.error(f"{key}.{k}", f"resolver {name!r} has no parameter {k!r}; valid parameters: {valid}")
        if grid and (not isinstance(v, list) or not v):
            raise t.error(f"{key}.{k}", f"expected a non-empty list of values, got {v!r}")
        try:
            out[k] = (
                [resolvers.coerce_param(name, spec[k], x) for x in v]
                if grid
                else resolvers.coerce_param(name, spec[k], v)
            )
        except ConfigError as e:
            raise t.error(f"{key}.{k}", str(e)) from e
    overlap = sorted(set(out) & set(t.data.get("params" if grid else "grid", {}) or {}))
    if overlap:
        raise t.error(key, f"parameter(s) {overlap} given both in params and grid")
    return out
