"""The resolver registry: entry-point group ``redopt.resolvers`` plus runtime registrations.

``available()`` lists the names, ``make(name, **params)`` builds one, ``register(cls)`` adds a
class at run time (for notebooks). A third-party package plugs in a resolver by declaring, in its
pyproject.toml::

    [project.entry-points."redopt.resolvers"]
    myname = "mypackage.module:MyResolver"

Names must pass ``redopt.limits.check_name`` (they become parts of output paths). A name provided by
two installed distributions (e.g. a plug-in that also declares ``qp``) is an error, not a silent
choice of one of them: ``available()`` still lists it, ``clashes()`` explains it, and ``get`` /
``make`` raise ConfigError naming both distributions. ``register`` refuses a name an installed
distribution provides. ``using(*classes)`` registers classes for the length of a ``with`` block
only (what a suite built with ``resolvers=[...]`` does while it loads and runs).

The installed entry points are read once per process and import path (``sys.path``): a package
installed while a process runs is seen by the next process, or by this one after a change of
``sys.path``.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, NamedTuple

from .errors import ConfigError, RedoptError, UnknownNameError, did_you_mean, same_kind
from .limits import check_name
from .resolver import Parameter, Resolver
from .settings import type_name

if TYPE_CHECKING:
    from importlib import metadata

__all__ = [
    "registered",
    "unregister",
    "available",
    "clashes",
    "get",
    "make",
    "register",
    "using",
    "coerce_param",
    "type_name",
    "ENTRY_POINT_GROUP",
]

ENTRY_POINT_GROUP = "redopt.resolvers"


class _Registry:
    """Resolver classes registered at run time, by name (entry points are looked up each time)."""

    def __init__(self) -> None:
        self.runtime: dict[str, type[Resolver]] = {}


_REGISTRY = _Registry()


class _Provider(NamedTuple):
    """An entry point of the group and the name of the distribution that declares it."""

    ep: metadata.EntryPoint
    dist: str

    @property
    def value(self) -> str:
        return self.ep.value


def _distribution(ep: metadata.EntryPoint) -> str:
    """The name of the distribution that declares ``ep`` ("<unknown>" if not known)."""
    dist = getattr(ep, "dist", None)
    name = dist.metadata["Name"] if dist is not None else None
    return str(name) if name else "<unknown>"


@functools.lru_cache(maxsize=4)
def _scan(path: tuple[str, ...]) -> dict[str, list[_Provider]]:
    """Entry points of the group on import path ``path``, by name; one per distinct (distribution, target)."""
    from importlib import metadata  # on first lookup: it loads the email package (about 60 ms)

    out: dict[str, list[_Provider]] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        p = _Provider(ep, _distribution(ep))
        if p not in out.get(ep.name, []):
            out.setdefault(ep.name, []).append(p)
    return out


def _providers() -> dict[str, list[_Provider]]:
    """The installed entry points of the group by name (read once per ``sys.path``)."""
    return _scan(tuple(sys.path))


def _clash_message(name: str, eps: list[_Provider]) -> str:
    who = " and ".join(f"{e.dist} ({e.value})" for e in sorted(eps, key=lambda e: (e.dist, e.value)))
    return (
        f"resolver {name!r}: provided by {len(eps)} installed distributions: {who}; the name is ambiguous, "
        "uninstall one of them or rename its entry point"
    )


def clashes() -> dict[str, str]:
    """Resolver names that cannot be used, with the reason: provided by two or more distributions
    (pointing at different classes), or not a valid name (``redopt.limits.check_name``)."""
    out: dict[str, str] = {}
    for name, eps in _providers().items():
        bad = check_name(name)
        if bad is not None:
            out[name] = f"resolver entry point of {eps[0].dist}: {bad}"
        elif len({e.value for e in eps}) > 1:
            out[name] = _clash_message(name, eps)
    return out


def available() -> tuple[str, ...]:
    """Names of every installed or registered resolver, sorted (a name two distributions provide is
    listed; using it raises ConfigError, see ``clashes()``; invalid names are left out)."""
    names = {n for n in _providers() if check_name(n) is None} | set(_REGISTRY.runtime)
    return tuple(sorted(names))


def register(cls: type[Resolver]) -> type[Resolver]:
    """Register a Resolver subclass under ``cls.name`` (usable as a class decorator). Registering a
    name again replaces the earlier runtime registration (re-running a notebook cell); a name an
    installed distribution provides is refused (ConfigError)."""
    if not (isinstance(cls, type) and issubclass(cls, Resolver)):
        raise TypeError(f"register: expected a Resolver subclass, got {cls!r}")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"register: {cls.__name__} needs a class attribute `name` (a non-empty string)")
    bad = check_name(name)
    if bad is not None:
        raise ConfigError(f"register: {cls.__name__}.name: {bad}")
    eps = _providers().get(name)
    if eps:
        raise ConfigError(
            f"register: resolver name {name!r} is already provided by {eps[0].dist} ({eps[0].value}); "
            "choose another name"
        )
    _REGISTRY.runtime[name] = cls
    return cls


@contextlib.contextmanager
def using(*classes: type[Resolver]) -> Iterator[None]:
    """Register ``classes`` (Resolver subclasses, by their ``name``; the checks of ``register``)
    for the length of a ``with`` block; afterwards each name is as it was before (unregistered, or
    registered to the class it had). Two classes of one name are a ConfigError."""
    names = [getattr(cls, "name", None) for cls in classes]
    twice = sorted({str(n) for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"using: two classes named {twice[0]!r}; a resolver name stands for one class")
    saved = {n: _REGISTRY.runtime[n] for n in names if isinstance(n, str) and n in _REGISTRY.runtime}
    added: list[str] = []
    try:
        for cls in classes:
            register(cls)
            added.append(cls.name)
        yield
    finally:
        for n in added:
            if n in saved:
                _REGISTRY.runtime[n] = saved[n]
            else:
                _REGISTRY.runtime.pop(n, None)


def registered() -> dict[str, type[Resolver]]:
    """The resolvers registered at run time (``register``), by name (a copy)."""
    return dict(_REGISTRY.runtime)


def unregister(name: str) -> None:
    """Forget the runtime registration ``name`` (UnknownNameError if there is none; installed
    resolvers cannot be unregistered)."""
    if name not in _REGISTRY.runtime:
        known = ", ".join(sorted(_REGISTRY.runtime)) or "(none)"
        raise UnknownNameError(f"unregister: no resolver {name[:80]!r} registered at run time; registered: {known}")
    del _REGISTRY.runtime[name]


def get(name: str) -> type[Resolver]:
    """The resolver class registered as ``name``."""
    if name in _REGISTRY.runtime:
        return _REGISTRY.runtime[name]
    providers = _providers()
    if name not in providers:
        names = available()
        raise UnknownNameError(
            f"resolver: unknown name {name[:80]!r}; available: {', '.join(names) or '(none)'}"
            + did_you_mean(name, names)
        )
    problem = clashes().get(name)
    if problem is not None:
        raise ConfigError(problem)
    ep = providers[name][0].ep
    try:
        cls = ep.load()
    except Exception as e:
        raise ConfigError(f"resolver {name!r}: its entry point {ep.value!r} failed to load: {e}") from e
    if not (isinstance(cls, type) and issubclass(cls, Resolver)):
        raise ConfigError(f"resolver {name!r}: entry point {ep.value!r} is not a Resolver subclass")
    return cls


def make(name: str, **params: Any) -> Resolver:
    """Build resolver ``name`` with keyword ``params``; strings (a command line's) are converted to
    each setting's type and every value is checked against its declaration (see ``coerce_param``)."""
    cls = get(name)
    spec = cls.parameters()
    unknown = sorted(set(params) - set(spec))
    if unknown:
        listing = ", ".join(f"{p.name}: {type_name(p.annotation)} = {p.default!r}" for p in spec.values()) or "(none)"
        raise UnknownNameError(
            f"resolver {name!r}: unknown parameter(s) {unknown}; valid parameters: {listing}"
            + did_you_mean(unknown, list(spec))
        )
    kwargs = {k: coerce_param(name, spec[k], v) for k, v in params.items()}
    return cls(**kwargs)


def coerce_param(resolver: str, spec: Parameter, value: Any) -> Any:
    """``value`` (e.g. a command-line string: ``"0.5"``, ``"none"``, ``"a,b,c"``, ``"true"``, JSON
    for a table) converted to the setting's type and checked against its declaration, or the
    error of that kind (``redopt.settings``), its message prefixed with the resolver's name."""
    try:
        parsed = spec.parse(value)
    except (TypeError, ValueError, OverflowError):
        parsed = value  # unreadable as the type: the check says what is wrong with it
    try:
        return spec.check(parsed)
    except RedoptError as e:
        raise same_kind(e, f"resolver {resolver!r}: {e}") from e
