"""Suite files: a TOML file (or the same tables as Python data) read into a checked
:class:`~redopt.bench.suite.Suite`. Everything is validated at load time, before anything runs.
See docs/benchmarks.md for the format, docs/cookbook.md for suites built in Python.

``load_suite(path)`` reads a file; ``suite_from_dict(data, source)`` takes the same tables as Python
data and goes through the same checks (``load_suite`` is ``suite_from_dict`` of the parsed file).
Both accept ``resolvers=[MyResolver, ...]``: resolver classes the suite may name without their
being registered or installed; such a suite runs on the inline executor only.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from .. import limits, registry
from ..compiled import note
from ..config import Table, file_error, read_text, read_toml
from ..errors import ConfigError, ConfigRangeError, RedoptError, did_you_mean
from ..fingerprint import code_fingerprint
from ..interrupt import is_real
from ..limits import check_name
from ..loop import LOOP_FIELDS, read_loop
from ..perturb import Perturbation, read_perturbation
from ..plant import PLANT_KEYS, read_plant_table
from ..resolver import Resolver
from ..scenario import load_instance, scenario_file
from .case import label, match_label
from .suite import ResolverSpec, Suite, canonical, effective_params

__all__ = ["load_suite", "suite_from_dict"]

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
            texts = [json.dumps(canonical(x), sort_keys=True) for x in out[k]]
            dup = next((x for x in texts if texts.count(x) > 1), None)
            if dup is not None:
                raise t.error(f"{key}.{k}", f"the value {dup} appears twice")
    overlap = sorted(set(out) & set(t.data.get("params" if grid else "grid", {}) or {}))
    if overlap:
        raise t.error(key, f"parameter(s) {overlap} given both in params and grid")
    return out
