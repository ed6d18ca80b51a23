"""Benchmark suites: a TOML file of scenarios x resolvers (with parameter grids) x seeds x plants,
expanded into :class:`Case` objects with stable ids (``Suite.cases()``, a list; ``Suite.expand()``,
a sequence that makes each case when it is read, for sweeps of any size). Everything is validated
at load time, before anything runs. See docs/benchmarks.md for the format, docs/cookbook.md for suites built in Python.

``load_suite(path)`` reads a file; ``suite_from_dict(data, source)`` takes the same tables as Python
data and goes through the same checks (``load_suite`` is ``suite_from_dict`` of the parsed file).
Both accept ``resolvers=[MyResolver, ...]``: resolver classes the suite may name without their
being registered or installed; such a suite runs on the inline executor only.
"""

from __future__ import annotations

import bisect
import fnmatch
import hashlib
import inspect
import itertools
import json
import math
import operator
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, overload

from .. import limits, registry
from ..compiled import note
from ..config import Table, file_error, read_text, read_toml
from ..errors import ConfigError, ConfigRangeError, RedoptError, did_you_mean
from ..fingerprint import code_fingerprint
from ..interrupt import is_real
from ..limits import check_name
from ..loop import LOOP_FIELDS, LoopRule, read_loop
from ..perturb import Perturbation, read_perturbation
from ..plant import PLANT_KEYS, read_plant_table
from ..resolver import Resolver
from ..scenario import load_instance, scenario_file

__all__ = [
    "Case",
    "ResolverSpec",
    "Suite",
    "SuiteCases",
    "matches",
    "load_suite",
    "suite_from_dict",
    "case_id",
    "effective_params",
    "redopt_version",
    "label",
    "match_label",
]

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
    "perturb",
    "reference",
    *LOOP_FIELDS,
)


@dataclass(frozen=True)
class Case:
    """One simulation of a suite: everything that determines its numbers, and its stable id.

    A case carries what a worker needs and nothing of the client's file system: the scenario's
    text (not its path), the resolver's name and effective parameters, and the fingerprints the
    worker checks against its own installation (see ``redopt.bench.case``)."""

    scenario: str
    scenario_hash: str
    resolver: str
    params: dict[str, Any]
    """The parameters the suite sets (they make the label)."""
    effective: dict[str, Any]
    """Every constructor parameter as the resolver holds it (defaults included)."""
    fingerprint: str
    """The resolver's code fingerprint (``redopt.fingerprint``)."""
    version: str
    """redopt's version on the client."""
    seed: int
    plant: dict[str, Any]
    time_limit: float
    perturb: dict[str, float] = field(default_factory=dict)
    scenario_text: str = ""
    scenario_source: str = ""
    """The scenario's file on the client, for the record only."""
    seeds_represented: int = 1
    """How many of the suite's seeds this case stands for (a deterministic resolver on an
    unperturbed scene runs once for all)."""
    max_steps: int = 0
    family: str = ""
    """The scenario's family (``Scenario.family``), for the record only."""
    loop: dict[str, Any] = field(default_factory=dict)
    """The control loop's timing rule (``redopt.loop.LoopRule.as_dict``): the scenario's own, with
    the suite's ``sampling``, ``latency`` and ``late`` over it; empty: the scenario's own."""

    def _loop_identity(self) -> dict[str, Any]:
        """The rule as part of the id when it is not today's loop (the ids of such cases stay)."""
        return {} if not self.loop or LoopRule(**self.loop).default else {"loop": self.loop}

    @property
    def case_id(self) -> str:
        return case_id(self.identity())

    @property
    def case_key(self) -> str:
        """The id of what the suite asks for (scenario, label, seed, plant), independent of the
        code and defaults behind it: rows of one key and another id are stale."""
        return case_id(
            {
                "scenario": self.scenario,
                "resolver": self.resolver,
                "params": self.params,
                "seed": self.seed,
                "plant": self.plant,
                **self._loop_identity(),
            }
        )

    def identity(self) -> dict[str, Any]:
        """The configuration the id hashes (the time limit is not part of it)."""
        return {
            "scenario": self.scenario,
            "scenario_hash": self.scenario_hash,
            "perturb": self.perturb,
            "resolver": self.resolver,
            "params": self.effective,
            "fingerprint": self.fingerprint,
            "redopt": self.version,
            "seed": self.seed,
            "plant": self.plant,
            **self._loop_identity(),
        }

    @property
    def label(self) -> str:
        """Resolver name plus the parameters set in the suite, e.g. ``gradient(gain=50)``."""
        return label(self.resolver, self.params)

    @property
    def plant_label(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in sorted(self.plant.items()) if k != "type")
        return f"{self.plant['type']}({extra})" if extra else str(self.plant["type"])

    def to_dict(self) -> dict[str, Any]:
        """The case as plain data, one entry per field (what the executors hand their workers)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Case:
        """The case of a :meth:`to_dict`; entries that are not fields (the executor's ``timing``
        and ``workers``) are left out."""
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})


def _short(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def label(resolver: str, params: Mapping[str, Any]) -> str:
    """A resolver setting's label: the name plus the parameters a suite sets, e.g. ``gradient(gain=50)``."""
    if not params:
        return resolver
    return f"{resolver}({', '.join(f'{k}={_short(v)}' for k, v in sorted(params.items()))})"


def match_label(name: str, labels: Iterable[str], where: str) -> str:
    """The label ``name`` means among ``labels``: itself, or the only label of resolver ``name``;
    ConfigError (starting with ``where``) listing the labels otherwise."""
    labels = sorted(set(labels))
    if name in labels:
        return name
    of_resolver = [x for x in labels if x.split("(", 1)[0] == name]
    if len(of_resolver) == 1:
        return of_resolver[0]
    what = f"resolver {name!r} has {len(of_resolver)} settings, name one" if of_resolver else f"no resolver {name!r}"
    raise ConfigError(f"{where}: {what}; the labels: {', '.join(labels)}" + did_you_mean(name, labels))


def case_id(identity: dict[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of the canonical JSON of a case's identity."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ResolverSpec:
    """A resolver of a suite: fixed ``params`` and a ``grid`` of values to sweep (cartesian).

    ``effective`` (one per combination, in order) and ``fingerprint``/``stochastic`` are filled at
    load time from the constructed resolvers; a spec built by hand leaves them empty and they are
    derived when the cases are made."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    effective: tuple[dict[str, Any], ...] = ()
    fingerprint: str = ""
    stochastic: bool = True

    def combinations(self) -> list[dict[str, Any]]:
        keys = sorted(self.grid)
        return [
            {**self.params, **dict(zip(keys, values, strict=True))}
            for values in itertools.product(*(self.grid[k] for k in keys))
        ]

    def count(self) -> int:
        """Number of combinations (without expanding them)."""
        return math.prod(len(v) for v in self.grid.values())


@dataclass(frozen=True)
class Suite:
    """A checked suite: from a file (:func:`load_suite`) or from data (:func:`suite_from_dict`)."""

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
    scenario_texts: dict[str, str] = field(default_factory=dict)
    perturbations: dict[str, Perturbation] = field(default_factory=dict)
    """Per scenario: the suite's ``[perturb]`` if it has one, else the scenario file's."""
    classes: tuple[type[Resolver], ...] = ()
    """Resolver classes given with ``resolvers=`` (named by their ``name``), known to this suite
    without being registered; ``run_suite`` runs such a suite on the inline executor only."""
    reference: str = ""
    """The label the report divides every step time by (``reference``; "" for none)."""
    families: dict[str, str] = field(default_factory=dict)
    """Each scenario's ``family`` (e.g. a MotionBenchMaker scene family; "" for none)."""
    loops: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Each scenario's timing rule (``Case.loop``): its own, with the suite's fields over it."""

    def labels(self) -> tuple[str, ...]:
        """Every resolver label of the suite, in order."""
        return tuple(label(spec.name, combo) for spec in self.resolvers for combo in spec.combinations())

    def cases(self, only: str | None = None) -> list[Case]:
        """Every case, in a stable order; ``only`` keeps those whose id or
        ``scenario/label/seed`` matches the glob pattern. A deterministic resolver on a scene
        without perturbations gets one case (the first seed) standing for all the seeds.
        :meth:`expand` gives the same cases without holding them all."""
        cases = self.expand()
        if not only:
            return list(cases)
        return [c for c in cases if matches(c, only)]

    def expand(self) -> SuiteCases:
        """Every case, in the order of :meth:`cases`, as a sequence that makes each case when it
        is read (index arithmetic over the grid): its length and any case without a list of them."""
        return SuiteCases(self)

    def count(self) -> int:
        """Number of cases before the deterministic ones are folded (what the load limit bounds)."""
        combos = sum(spec.count() for spec in self.resolvers)
        return sum(len(self.seeds[s]) for s in self.scenarios) * combos * len(self.plants)


def matches(case: Case, only: str, case_id: str | None = None) -> bool:
    """Whether ``case`` is one of ``--only only``: its id or ``scenario/label/seed`` matches the glob
    pattern (``case_id``: the case's id, if it is at hand)."""
    cid = case.case_id if case_id is None else case_id
    return fnmatch.fnmatch(cid, only) or fnmatch.fnmatch(f"{case.scenario}/{case.label}/{case.seed}", only)


@dataclass(frozen=True)
class _Block:
    """The cases of one scenario and one resolver entry: combinations x plants x seeds, in that
    order (the seed varies fastest), starting at position ``start`` of the suite's cases."""

    start: int
    scenario: str
    resolver: str
    combos: list[dict[str, Any]]
    effective: tuple[dict[str, Any], ...]
    fingerprint: str
    seeds: Sequence[int]
    represented: int
    perturb: dict[str, float]
    plants: int

    def __len__(self) -> int:
        return len(self.combos) * self.per_combo

    @property
    def per_combo(self) -> int:
        """Cases of one combination: plants x seeds."""
        return self.plants * len(self.seeds)


class SuiteCases(Sequence[Case]):
    """The cases of a suite (:meth:`Suite.expand`), in the order of :meth:`Suite.cases`, each made
    when it is read: case ``i`` comes from index arithmetic over scenarios x resolver settings x
    plants x seeds. Its memory is that of the suite (a few objects per scenario and resolver entry),
    whatever the number of cases; ``len`` counts them without making them."""

    def __init__(self, suite: Suite) -> None:
        self.suite = suite
        self._version = redopt_version()
        self._max_steps = limits.current().max_steps
        self._blocks: list[_Block] = []
        start = 0
        with registry.using(*suite.classes):
            settings = []
            for spec in suite.resolvers:
                combos = spec.combinations()
                effective = spec.effective or tuple(effective_params(spec.name, c) for c in combos)
                fingerprint = spec.fingerprint or code_fingerprint(registry.get(spec.name))
                settings.append((spec, combos, effective, fingerprint))
        plants = suite.plants
        for scn in suite.scenarios:
            perturbation = suite.perturbations.get(scn, Perturbation())
            perturb = perturbation.as_dict()  # one dict for the scenario's cases, like their params
            for spec, combos, effective, fingerprint in settings:
                seeds: Sequence[int] = suite.seeds[scn]
                represented = 1
                if not spec.stochastic and not perturbation.active:
                    seeds, represented = seeds[:1], len(seeds)
                block = _Block(
                    start, scn, spec.name, combos, effective, fingerprint, seeds, represented, perturb, len(plants)
                )
                self._blocks.append(block)
                start += len(block)
        self._starts = [b.start for b in self._blocks]
        self._n = start

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, i: int) -> Case: ...
    @overload
    def __getitem__(self, i: slice) -> list[Case]: ...
    def __getitem__(self, i: int | slice) -> Case | list[Case]:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        i = operator.index(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"case {i} of {self._n}")
        b = self._blocks[bisect.bisect_right(self._starts, i) - 1]
        combo, rest = divmod(i - b.start, b.per_combo)
        plant, seed = divmod(rest, len(b.seeds))
        return self._case(b, combo, self.suite.plants[plant], b.seeds[seed])

    def __iter__(self) -> Iterator[Case]:
        for b in self._blocks:
            for combo in range(len(b.combos)):
                for plant in self.suite.plants:
                    for seed in b.seeds:
                        yield self._case(b, combo, plant, seed)

    def resolvers(self, positions: Iterable[int] | None = None) -> set[str]:
        """The resolvers of the cases at ``positions`` (of every case: None)."""
        if positions is None:
            return {b.resolver for b in self._blocks if len(b)}
        at = {bisect.bisect_right(self._starts, int(i)) - 1 for i in positions}
        return {self._blocks[k].resolver for k in at}

    def _case(self, b: _Block, combo: int, plant: dict[str, Any], seed: int) -> Case:
        s = self.suite
        return Case(
            scenario=b.scenario,
            scenario_hash=s.scenario_hashes[b.scenario],
            resolver=b.resolver,
            params=b.combos[combo],
            effective=b.effective[combo],
            fingerprint=b.fingerprint,
            version=self._version,
            seed=seed,
            plant=plant,
            time_limit=s.time_limit,
            perturb=b.perturb,
            scenario_text=s.scenario_texts.get(b.scenario, ""),
            scenario_source=s.scenario_refs[b.scenario],
            seeds_represented=b.represented,
            max_steps=self._max_steps,
            family=s.families.get(b.scenario, ""),
            loop=s.loops.get(b.scenario, {}),
        )


def redopt_version() -> str:
    """The installed redopt's version (part of every case id)."""
    from .. import __version__

    return __version__


def _jsonable(value: Any) -> Any:
    """A parameter value as canonical JSON data (tuples as lists, numpy scalars as numbers)."""
    return json.loads(json.dumps(value, sort_keys=True, default=_default))


def _default(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, set | frozenset):
        return sorted(x)
    return str(x)


def effective_params(name: str, params: dict[str, Any]) -> dict[str, Any]:
    """Every parameter of resolver ``name`` built with ``params``, as the instance holds it."""
    instance = registry.make(name, **params)
    try:
        values = instance.get_params()
    except Exception:  # a plug-in without attributes of its parameters' names: defaults + given
        spec = type(instance).parameters()
        values = {k: p.default for k, p in spec.items() if p.default is not inspect.Parameter.empty} | params
    return {str(k): _jsonable(v) for k, v in values.items()}


def load_suite(path: str | Path, resolvers: Iterable[type[Resolver]] = ()) -> Suite:
    """Parse and validate a suite file: a redopt error naming file, field and allowed values
    (ConfigError, or the kind of a refused resolver setting, see ``redopt.errors``). ``resolvers``:
    as for :func:`suite_from_dict`."""
    p = Path(path)
    return suite_from_dict(read_toml(p), str(p), _file_hash(p), resolvers=resolvers)


def _file_hash(p: Path) -> str:
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        return ""


def suite_from_dict(
    data: dict[str, Any],
    source: str = "<suite>",
    source_hash: str = "",
    resolvers: Iterable[type[Resolver]] = (),
) -> Suite:
    """A suite from the tables of a suite file given as Python data (``{"name": ..., "scenarios":
    [...], "resolvers": [{"name": ..., "params": {...}, "grid": {...}}]}``), through exactly the
    checks of :func:`load_suite` (docs/benchmarks.md), the same errors included.

    Args:
        data: The suite's tables (what ``tomllib`` gives for a suite file).
        source: Where it came from, for messages; relative scenario paths are taken from its
            folder (the current directory for the default).
        source_hash: The SHA-256 of the source file, for the provenance ("" for none).
        resolvers: Resolver classes the suite may name (by their ``name``) without their being
            registered or installed: known to this suite only, while it loads, expands and runs.
            Give classes, not instances: every case builds its own resolver from the suite's
            params and grid. Such a suite runs on the inline executor only (``run_suite`` says so
            otherwise); installed as a plug-in, a resolver runs on every executor.
    """
    classes = _local_classes(resolvers)
    with registry.using(*classes):
        return _suite_from_dict(data, source, source_hash, classes)


def _local_classes(resolvers: Iterable[type[Resolver]]) -> tuple[type[Resolver], ...]:
    """The ``resolvers=`` argument as a tuple of Resolver subclasses, or a ConfigError naming the bad entry."""
    if isinstance(resolvers, Mapping | str | type):
        raise ConfigError(
            f"resolvers: expected a list of Resolver classes (named by their `name`), got {resolvers!r:.80}"
        )
    out = tuple(resolvers)
    for i, cls in enumerate(out):
        if isinstance(cls, Resolver):
            raise ConfigError(
                f"resolvers[{i}]: got an instance of {type(cls).__name__}; give the class "
                f"({type(cls).__name__}): every case builds its own resolver from the suite's params and grid"
            )
        if not (isinstance(cls, type) and issubclass(cls, Resolver)):
            raise ConfigError(f"resolvers[{i}]: expected a Resolver subclass, got {cls!r:.80}")
    return out


def _suite_from_dict(data: dict[str, Any], source: str, source_hash: str, classes: tuple[type[Resolver], ...]) -> Suite:
    top = Table(data, source, "", _TOP)
    name = top.string("name", Path(source).stem)
    problem = check_name(name)
    if problem:
        raise top.error("name", problem)
    title = top.string("title", name)
    description = top.string("description", "")
    entries = top.strings("scenarios")
    if not entries:
        raise top.error("scenarios", "expected at least one scenario")
    suite_perturbation = read_perturbation(top.raw("perturb"), source) if top.has("perturb") else None
    loop_fields = read_loop(top)
    loops: dict[str, dict[str, Any]] = {}
    scenarios: list[str] = []
    hashes: dict[str, str] = {}
    refs: dict[str, str] = {}
    texts: dict[str, str] = {}
    perturbations: dict[str, Perturbation] = {}
    families: dict[str, str] = {}
    loaded: dict[str, Any] = {}
    expanded: list[str] = []
    for entry in _expand(entries, source):
        expanded.append(entry)
        ref = _resolve(entry, source)
        try:
            file = scenario_file(ref)
            text = read_text(file)
            sc, own = load_instance(text, str(file), 0)
        except RedoptError as e:
            raise file_error(f"{source}: scenarios: {entry!r}: {e}", e) from e
        if sc.name in refs:
            raise top.error("scenarios", f"two entries name the scenario {sc.name!r} ({refs[sc.name]!r} and {entry!r})")
        scenarios.append(sc.name)
        refs[sc.name] = ref
        texts[sc.name] = text
        hashes[sc.name] = sc.content_hash
        perturbations[sc.name] = suite_perturbation if suite_perturbation is not None else own
        families[sc.name] = sc.family
        loaded[sc.name] = sc
        loops[sc.name] = sc.loop.updated(loop_fields).as_dict()
    seeds = _seeds(top, scenarios, [str(e) for e in expanded])
    plants = _plants(top)
    time_limit = top.number("time_limit", 600.0, positive=True)
    specs = _resolvers(top, source, sum(len(seeds[s]) for s in scenarios) * len(plants))
    _check_scenarios(specs, loaded, source)
    reference = top.string("reference", "")
    top.done()
    suite = Suite(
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
        texts,
        perturbations,
        classes,
    )
    suite = replace(suite, families=families, loops=loops)
    if reference:
        where = f"{source}: reference"
        suite = replace(suite, reference=match_label(reference, suite.labels(), where))
    return suite


def _expand(entries: Sequence[str], source: str) -> Iterator[str]:
    """The suite's scenario entries with each ``mbm:`` entry replaced by the files of the
    MotionBenchMaker problems it names that have a certificate (converted on first use; the others
    named in one note: docs/problems.md)."""
    missing: list[str] = []
    named = 0
    for entry in entries:
        if not entry.startswith("mbm:"):
            yield entry
            continue
        from ..problems import mbm

        try:
            files, left_out = mbm.resolve(entry)
        except RedoptError as e:
            raise file_error(f"{source}: scenarios: {entry!r}: {e}", e) from e
        missing += left_out
        named += len(files) + len(left_out)
        yield from (str(f) for f in files)
    if missing:
        from ..problems import mbm

        note(
            f"{source}: {len(missing)} of the {named} MotionBenchMaker problems named have no certificate and are "
            f"left out (e.g. {missing[0]}); each with its reason in "
            f"{mbm.data_dir() / mbm.CONVERTER}/FAMILY/catalogue.json"
        )


def _resolve(scenario: str, source: str) -> str:
    """A scenario path in a suite is relative to the suite file."""
    if scenario.endswith(".toml") and not Path(scenario).is_absolute():
        candidate = Path(source).parent / scenario
        if candidate.exists():
            return str(candidate)
    return scenario


_MAX_SEED = 2**63 - 1


def _seeds(top: Table, scenarios: list[str], entries: list[str]) -> dict[str, tuple[int, ...]]:
    """``seeds``: a count, a list, or a table of either per scenario (keyed by name or entry)."""
    v = top.raw("seeds", [0])
    if isinstance(v, dict):
        keys = dict(zip(entries, scenarios, strict=True)) | {s: s for s in scenarios}
        unknown = sorted(set(v) - set(keys))
        if unknown:
            hint = did_you_mean(unknown, list(scenarios))
            raise top.unknown(
                "seeds", f"unknown scenario(s) {unknown}; the suite's scenarios: {', '.join(scenarios)}{hint}"
            )
        named = [keys[k] for k in v]
        twice = sorted({n for n in named if named.count(n) > 1})
        if twice:
            given = [k for k in v if keys[k] == twice[0]]
            raise top.error("seeds", f"scenario {twice[0]!r} given twice ({' and '.join(map(repr, given))})")
        per = {keys[k]: _seed_list(top, f"seeds.{k}", x) for k, x in v.items()}
        missing = sorted(set(scenarios) - set(per))
        if missing:
            raise top.error("seeds", f"no seeds for scenario(s) {missing}")
        return per
    seeds = _seed_list(top, "seeds", v)
    return {s: seeds for s in scenarios}


def _seed_list(top: Table, field: str, v: Any) -> tuple[int, ...]:
    bound = limits.current().max_cases
    if isinstance(v, int) and not isinstance(v, bool):
        if v < 1 or v > bound:
            raise top.out_of_range(field, f"expected a count from 1 to {bound} (--max-cases), got {v}")
        return tuple(range(v))
    if not isinstance(v, list) or not v or any(isinstance(s, bool) or not isinstance(s, int) for s in v):
        raise top.error(field, f"expected a count >= 1 or a non-empty list of whole numbers >= 0, got {v!r:.80}")
    bad = [s for s in v if not 0 <= s <= _MAX_SEED]
    if bad:
        raise top.out_of_range(field, f"seeds must be whole numbers from 0 to 2^63 - 1, got {bad[0]}")
    if len(set(v)) != len(v):
        raise top.error(field, f"duplicate seeds in {v}")
    return tuple(v)


def _plants(top: Table) -> tuple[dict[str, Any], ...]:
    v = top.raw("plants", ["ideal"])
    if not isinstance(v, list) or not v:
        raise top.error("plants", f"expected a non-empty list of plant names or tables, got {v!r}")
    out: list[dict[str, Any]] = []
    for i, item in enumerate(v):
        if isinstance(item, str):
            item = {"type": item}
        plant = read_plant_table(Table(item, top.source, f"plants[{i}]", PLANT_KEYS))
        if plant in out:
            raise top.error(f"plants[{i}]", f"the plant {plant} is already plants[{out.index(plant)}]")
        out.append(plant)
    return tuple(out)


def _resolvers(top: Table, source: str, runs: int) -> list[ResolverSpec]:
    """The suite's resolver entries, checked; ``runs``: cases per combination (seeds x plants), so
    that a suite over ``--max-cases`` is refused before its combinations are built and checked."""
    entries = top.raw("resolvers", [])
    all_resolvers = top.raw("all_resolvers", False)
    if not isinstance(all_resolvers, bool):
        raise top.error("all_resolvers", f"expected true or false, got {all_resolvers!r}")
    if not isinstance(entries, list):
        raise top.error("resolvers", "expected an array of tables [[resolvers]]")
    specs: list[ResolverSpec] = []
    where: list[str] = []
    for i, entry in enumerate(entries):
        t = Table(entry, source, f"resolvers[{i}]", ("name", "params", "grid"))
        name = t.string("name")
        try:
            cls = registry.get(name)
        except RedoptError as e:
            raise t.error_from("name", e) from e
        accepted = cls.parameters()
        params = _check_params(t, "params", name, accepted, grid=False)
        grid = _check_params(t, "grid", name, accepted, grid=True)
        t.done()
        problem = cls.requirement_error()
        if problem is not None:
            raise t.error("name", problem)
        specs.append(ResolverSpec(name, params, grid))
        where.append(f"resolvers[{i}]")
    if all_resolvers:
        listed = {s.name for s in specs}
        skipped: list[str] = []
        for n in registry.available():
            if n in listed:
                continue
            cls = registry.get(n)
            if not cls.in_default_suite:  # peers and the like: a suite names them
                continue
            if cls.missing_requirements():
                skipped.append(f"{n} (needs {', '.join(cls.missing_requirements())})")
                continue
            specs.append(ResolverSpec(n))
            where.append(f"all_resolvers ({n})")
        if skipped:
            note(f"{source}: all_resolvers leaves out {', '.join(skipped)}: not installed")
    if not specs:
        raise top.error("resolvers", "expected at least one [[resolvers]] entry or all_resolvers = true")
    combinations, bound = sum(s.count() for s in specs), limits.current().max_cases
    if combinations > bound:
        raise top.out_of_range("resolvers", f"the parameter grids hold more than {bound} combinations")
    cases = combinations * runs  # = Suite.count()
    if cases > bound:
        raise ConfigRangeError(
            f"{source}: the suite expands to {cases} cases, more than the limit of {bound} "
            "(raise it with --max-cases N if you mean it)"
        )
    built: list[ResolverSpec] = []
    seen: dict[str, str] = {}
    for spec, at in zip(specs, where, strict=True):
        effective = []
        for combo in spec.combinations():
            try:
                eff = effective_params(spec.name, combo)
            except BaseException as e:  # a constructor's refusal (or a plug-in's crash) is a load error
                if is_real(e):
                    raise
                raise file_error(f"{source}: {at}: {spec.name} with {combo or 'its defaults'}: {e}", e) from e
            key = spec.name + json.dumps(eff, sort_keys=True)
            if key in seen:
                raise ConfigError(f"{source}: {at}: {spec.name} with {combo or 'its defaults'} repeats {seen[key]}")
            seen[key] = f"{at} ({spec.name} with {combo or 'its defaults'})"
            effective.append(eff)
        cls = registry.get(spec.name)
        built.append(
            replace(
                spec,
                effective=tuple(effective),
                fingerprint=code_fingerprint(cls),
                stochastic=bool(getattr(cls, "stochastic", True)),
            )
        )
    return built


def _check_scenarios(specs: Sequence[ResolverSpec], scenarios: Mapping[str, Any], source: str) -> None:
    """Each resolver setting's ``check_scenario`` on each scenario (seed 0's instance): a
    resolver that cannot run a scene is an error of the file (only classes that check)."""
    for spec in specs:
        cls = registry.get(spec.name)
        if getattr(cls, "check_scenario", Resolver.check_scenario) is Resolver.check_scenario:
            continue
        for combo in spec.combinations():
            resolver = registry.make(spec.name, **combo)
            for name, scenario in scenarios.items():
                try:
                    resolver.check_scenario(scenario)
                except BaseException as e:  # a plug-in's check that crashes is a refusal too
                    if is_real(e):
                        raise
                    where = f"{source}: resolvers: {label(spec.name, combo)} on scenario {name!r}"
                    if isinstance(e, RedoptError):
                        raise file_error(f"{where}: {e}", e) from e
                    raise ConfigError(f"{where}: check_scenario raised {type(e).__name__}: {e}") from e


def _check_params(t: Table, key: str, name: str, spec: dict[str, Any], grid: bool) -> dict[str, Any]:
    raw = t.raw(key, {})
    if not isinstance(raw, dict):
        raise t.error(key, f"expected a table of parameter = {'[values]' if grid else 'value'}")
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k not in spec:
            valid = ", ".join(spec) or "(none)"
            hint = did_you_mean(k, list(spec))
            raise t.unknown(f"{key}.{k}", f"resolver {name!r} has no parameter {k!r}; valid parameters: {valid}{hint}")
        if grid and (not isinstance(v, list) or not v):
            raise t.error(f"{key}.{k}", f"expected a non-empty list of values, got {v!r:.80}")
        if grid and len(v) > limits.current().max_cases:
            raise t.out_of_range(f"{key}.{k}", f"more than {limits.current().max_cases} values (--max-cases)")
        try:
            out[k] = (
                [registry.coerce_param(name, spec[k], x) for x in v]
                if grid
                else registry.coerce_param(name, spec[k], v)
            )
        except RedoptError as e:
            raise t.error_from(f"{key}.{k}", e) from e
        if grid:
            texts = [json.dumps(_jsonable(x), sort_keys=True) for x in out[k]]
            dup = next((x for x in texts if texts.count(x) > 1), None)
            if dup is not None:
                raise t.error(f"{key}.{k}", f"the value {dup} appears twice")
    overlap = sorted(set(out) & set(t.data.get("params" if grid else "grid", {}) or {}))
    if overlap:
        raise t.error(key, f"parameter(s) {overlap} given both in params and grid")
    return out
