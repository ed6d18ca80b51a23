"""Benchmark suites, the model: scenarios x resolvers (with parameter grids) x seeds x plants,
expanded into :class:`~redopt.bench.case.Case` records with stable ids (``Suite.cases()``, a list;
``Suite.expand()``, a sequence that makes each case when it is read, for sweeps of any size).
Suites are read and checked by ``redopt.bench.suite_file`` (``load_suite``, ``suite_from_dict``).
"""

from __future__ import annotations

import bisect
import fnmatch
import inspect
import itertools
import json
import math
import operator
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

from .. import limits, registry
from ..fingerprint import code_fingerprint
from ..perturb import Perturbation
from ..resolver import Resolver
from .case import Case, label

__all__ = [
    "ResolverSpec",
    "Suite",
    "SuiteCases",
    "matches",
    "effective_params",
    "redopt_version",
]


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


def canonical(value: Any) -> Any:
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
    return {str(k): canonical(v) for k, v in values.items()}
