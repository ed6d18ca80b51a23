"""The resolver registry: entry-point group ``redopt.resolvers`` plus runtime registrations.

``available()`` lists the names, ``make(name, **params)`` builds one, ``register(cls)`` adds a
class at run time (for notebooks). A third-party package plugs in a resolver by declaring, in its
pyproject.toml::

    [project.entry-points."redopt.resolvers"]
    myname = "mypackage.module:MyResolver"
"""

from __future__ import annotations

import collections.abc
import enum
import inspect
import json
import types
import typing
from importlib import metadata
from typing import Any, Literal, get_args, get_origin

from .errors import ConfigError, UnknownNameError
from .resolver import Parameter, Resolver

__all__ = ["available", "get", "make", "register", "coerce_param", "type_name", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "redopt.resolvers"


class _Registry:
    """Resolver classes registered at run time, by name (entry points are looked up each time)."""

    def __init__(self) -> None:
        self.runtime: dict[str, type[Resolver]] = {}


_REGISTRY = _Registry()


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available() -> tuple[str, ...]:
    """Names of every installed or registered resolver, sorted."""
    return tuple(sorted(set(_entry_points()) | set(_REGISTRY.runtime)))


def register(cls: type[Resolver]) -> type[Resolver]:
    """Register a Resolver subclass under ``cls.name`` (usable as a class decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Resolver)):
        raise TypeError(f"register: expected a Resolver subclass, got {cls!r}")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"register: {cls.__name__} needs a class attribute `name` (a non-empty string)")
    _REGISTRY.runtime[name] = cls
    return cls


def get(name: str) -> type[Resolver]:
    """The resolver class registered as ``name``."""
    if name in _REGISTRY.runtime:
        return _REGISTRY.runtime[name]
    eps = _entry_points()
    if name not in eps:
        raise UnknownNameError(f"resolver: unknown name {name!r}; available: {', '.join(available()) or '(none)'}")
    try:
        cls = eps[name].load()
    except Exception as e:
        raise ConfigError(f"resolver {name!r}: its entry point {eps[name].value!r} failed to load: {e}") from e
    if not (isinstance(cls, type) and issubclass(cls, Resolver)):
        raise ConfigError(f"resolver {name!r}: entry point {eps[name].value!r} is not a Resolver subclass")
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
        return _coerce(ann, value)
    except (TypeError, ValueError) as e:
        raise ConfigError(
            f"resolver {resolver!r}: parameter {spec.name!r} expects {type_name(ann)}, got {value!r}"
        ) from e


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
