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
distribution provides.
"""

from __future__ import annotations

import collections.abc
import enum
import inspect
import json
import math
import types
import typing
from importlib import metadata
from typing import Any, Literal, get_args, get_origin

from .errors import ConfigError, UnknownNameError
from .limits import check_name
from .resolver import Parameter, Resolver

__all__ = ["available", "clashes", "get", "make", "register", "coerce_param", "type_name", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "redopt.resolvers"


class _Registry:
    """Resolver classes registered at run time, by name (entry points are looked up each time)."""

    def __init__(self) -> None:
        self.runtime: dict[str, type[Resolver]] = {}


_REGISTRY = _Registry()


def _distribution(ep: metadata.EntryPoint) -> str:
    """The name of the distribution that declares ``ep`` ("<unknown>" if not known)."""
    dist = getattr(ep, "dist", None)
    name = dist.metadata["Name"] if dist is not None else None
    return str(name) if name else "<unknown>"


def _providers() -> dict[str, list[metadata.EntryPoint]]:
    """Entry points of the group by name; one entry per distinct (distribution, target)."""
    out: dict[str, list[metadata.EntryPoint]] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        same = [e for e in out.get(ep.name, []) if e.value == ep.value and _distribution(e) == _distribution(ep)]
        if not same:
            out.setdefault(ep.name, []).append(ep)
    return out


def _clash_message(name: str, eps: list[metadata.EntryPoint]) -> str:
    who = " and ".join(
        f"{_distribution(e)} ({e.value})" for e in sorted(eps, key=lambda e: (_distribution(e), e.value))
    )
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
            out[name] = f"resolver entry point of {_distribution(eps[0])}: {bad}"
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
            f"register: resolver name {name!r} is already provided by {_distribution(eps[0])} ({eps[0].value}); "
            "choose another name"
        )
    _REGISTRY.runtime[name] = cls
    return cls


def get(name: str) -> type[Resolver]:
    """The resolver class registered as ``name``."""
    if name in _REGISTRY.runtime:
        return _REGISTRY.runtime[name]
    providers = _providers()
    if name not in providers:
        raise UnknownNameError(f"resolver: unknown name {name[:80]!r}; available: {', '.join(available()) or '(none)'}")
    problem = clashes().get(name)
    if problem is not None:
        raise ConfigError(problem)
    ep = providers[name][0]
    try:
        cls = ep.load()
    except Exception as e:
        raise ConfigError(f"resolver {name!r}: its entry point {ep.value!r} failed to load: {e}") from e
    if not (isinstance(cls, type) and issubclass(cls, Resolver)):
        raise ConfigError(f"resolver {name!r}: entry point {ep.value!r} is not a Resolver subclass")
    return cls


def make(name: str, **params: Any) -> Resolver:
    """Build resolver ``name`` with keyword ``params`` (strings are converted to the parameter's type)."""
    cls = get(name)
    spec = cls.parameters()
    unknown = sorted(set(params) - set(spec))
    if unknown:
        listing = ", ".join(f"{p.name}: {type_name(p.annotation)} = {p.default!r}" for p in spec.values()) or "(none)"
        raise UnknownNameError(f"resolver {name!r}: unknown parameter(s) {unknown}; valid parameters: {listing}")
    kwargs = {k: coerce_param(name, spec[k], v) for k, v in params.items()}
    return cls(**kwargs)


def type_name(annotation: Any) -> str:
    """A parameter's annotation as users read it (``float``, ``'a' | 'b'``, ``float | None``)."""
    if annotation is Any or annotation is inspect.Parameter.empty:
        return "any"
    if get_origin(annotation) is Literal:
        return " | ".join(repr(a) for a in get_args(annotation))
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def coerce_param(resolver: str, spec: Parameter, value: Any) -> Any:
    """Convert ``value`` (e.g. a command-line string) to the parameter's annotated type, or raise
    ConfigError naming the resolver, parameter, value and expected type."""
    ann = spec.annotation
    try:
        out = _coerce(ann, value)
    except (TypeError, ValueError, OverflowError) as e:
        raise ConfigError(
            f"resolver {resolver!r}: parameter {spec.name!r} expects {type_name(ann)}, got {_short(value)}"
        ) from e
    if _has_nan(out):
        raise ConfigError(f"resolver {resolver!r}: parameter {spec.name!r}: NaN is not allowed, got {_short(value)}")
    return out


def _short(value: Any) -> str:
    """repr of a parameter value, cut to 80 characters."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond the interpreter's digit limit
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:75] + "...]"


def _has_nan(value: Any) -> bool:
    """True if ``value`` is NaN or a list, tuple or dict holding NaN (one level)."""
    if isinstance(value, float):
        return math.isnan(value)
    if isinstance(value, list | tuple):
        return any(isinstance(x, float) and math.isnan(x) for x in value)
    if isinstance(value, dict):
        return any(isinstance(x, float) and math.isnan(x) for x in value.values())
    return False


def _coerce(ann: Any, value: Any) -> Any:
    origin = get_origin(ann)
    if ann is Any or ann is inspect.Parameter.empty:
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(ann)
        if value is None and type(None) in options:
            return None
        if isinstance(value, str) and value.lower() == "none" and type(None) in options:
            return None
        has_seq = any(get_origin(o) in (tuple, list, collections.abc.Sequence) for o in options)
        for opt in options:
            if opt is type(None):
                continue
            if opt is str and isinstance(value, str) and "," in value and has_seq:
                continue  # "1,2,3" on a command line means the sequence
            try:
                return _coerce(opt, value)
            except (TypeError, ValueError):
                continue
        raise ValueError(value)
    if origin is Literal:
        allowed = get_args(ann)
        for a in allowed:
            if value == a or (isinstance(value, str) and str(a) == value):
                return a
        raise ValueError(value)
    if origin in (tuple, list, collections.abc.Sequence):
        args = get_args(ann)
        items = value.split(",") if isinstance(value, str) else list(value)
        elem = args[0] if args else Any
        conv = [_coerce(elem, x.strip() if isinstance(x, str) else x) for x in items]
        return conv if origin is list else tuple(conv)
    if ann is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "false", "0", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ValueError(value)
    if ann is int:
        if isinstance(value, bool):
            raise TypeError(value)
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(value)
        return int(value)
    if ann is float:
        if isinstance(value, bool):
            raise TypeError(value)
        if isinstance(value, str) and value.strip().lower() in ("nan", "+nan", "-nan"):
            return math.nan  # reported as NaN by coerce_param
        return float(value)
    if ann is str:
        if not isinstance(value, str):
            raise TypeError(value)
        return value
    if origin is dict or ann is dict:  # a table: a mapping, or JSON text on a command line
        table = json.loads(value) if isinstance(value, str) else value
        if not isinstance(table, dict):
            raise TypeError(value)
        return dict(table)
    if isinstance(ann, type) and issubclass(ann, enum.Enum):
        return ann(value)
    return value
