"""Declared settings: each setting written once, with its type, default, doc, unit and bounds, and
checked by one generic constructor.

A class derived from :class:`Settings` (every resolver is one) declares its settings as annotated
class attributes::

    class Gradient(Resolver):
        gain: float = setting("Step gain k", default=200.0, unit="rad^2/s per unit of AMSIP", low=0, high=1e6)
        gradient: Literal["analytic", "fd"] = setting("How grad AMSIP is computed", default="analytic")

and gets a keyword-only constructor (``Gradient(gain=50.0)``; type checkers see it too, through
``typing.dataclass_transform``) that converts and checks every value and stores it as an attribute of
the same name, then calls :meth:`Settings.check_settings` for rules that tie settings together.
:meth:`Settings.parameters` lists the declarations (what ``redopt list`` prints and what the registry
converts command-line strings with).

What a refused value raises, one exception type per kind of mistake (see ``redopt.errors``):

* a value of the wrong type or form (text for a number, 2.5 for a whole number): ConfigError;
* a number that is NaN, infinite or outside its bounds (bounds set by another setting included):
  ValueRangeError;
* a value not among the allowed ones (a ``Literal`` annotation or ``choices``): UnknownNameError,
  whose message lists the allowed values;
* a sequence of the wrong length: ShapeError.

Every message names the setting, what it expects (range and unit) and the value received.
"""

from __future__ import annotations

import collections.abc
import inspect
import json
import math
import numbers
import re
import sys
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Literal, TypeVar, cast, get_args, get_origin

import numpy as np

from .errors import ConfigError, ShapeError, UnknownNameError, ValueRangeError

__all__ = [
    "Parameter",
    "Settings",
    "setting",
    "type_name",
    "readable_type",
    "command_line_value",
    "show_value",
    "require_less",
]

T = TypeVar("T")
Choices = Iterable[Any] | Callable[[], Iterable[Any]]
_SEQUENCES = (tuple, list, collections.abc.Sequence)
_CLASSVAR = re.compile(r"^(\w+\.)*ClassVar\b")


def show_value(value: Any, limit: int = 80) -> str:
    """repr(value) cut to ``limit`` characters (a 5000-digit int stays one short line)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond the interpreter's digit limit
        text = f"<{type(value).__name__} of more than 4300 digits>"
    return text if len(text) <= limit else text[: limit - 5] + "..." + text[-2:]


def type_name(annotation: Any) -> str:
    """An annotation as users read it (``float``, ``'a' | 'b'``, ``float | None``)."""
    if annotation is Any or annotation is inspect.Parameter.empty:
        return "any"
    if get_origin(annotation) is Literal:
        return " | ".join(repr(a) for a in get_args(annotation))
    if get_origin(annotation) in (typing.Union, types.UnionType):
        return " | ".join(type_name(a) for a in get_args(annotation))
    if annotation is type(None):
        return "None"
    name = getattr(annotation, "__name__", None)
    if isinstance(name, str) and not get_args(annotation):
        return name
    return str(annotation).replace("typing.", "").replace("collections.abc.", "")


def readable_type(annotation: Any) -> str:
    """An annotation in words, as ``redopt list`` shows it: ``number``, ``whole number``,
    ``true/false``, ``text``, ``analytic or fd``, ``list of numbers``, ``table (JSON)``, ``number
    or none``."""
    origin = get_origin(annotation)
    if annotation is Any or annotation is inspect.Parameter.empty:
        return "any value"
    if origin is Literal:
        words = [str(a) for a in get_args(annotation)]
        return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"
    if origin in (typing.Union, types.UnionType):
        words = []
        for a in get_args(annotation):  # the choices of a Literal member one by one, none last
            if a is not type(None):
                words += [str(x) for x in get_args(a)] if get_origin(a) is Literal else [readable_type(a)]
        words += ["none"] if type(None) in get_args(annotation) else []
        return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"
    simple = {type(None): "none", bool: "true/false", int: "whole number", float: "number", str: "text"}
    if annotation in simple:
        return simple[annotation]
    if origin in _SEQUENCES or annotation in _SEQUENCES:
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        if not args or any(a != args[0] for a in args):
            return "list of values"
        item = readable_type(args[0])
        plural = {
            "number": "numbers",
            "whole number": "whole numbers",
            "text": "texts",
            "true/false": "true/false values",
        }
        return f"list of {plural.get(item, item)}"
    if origin in (dict, collections.abc.Mapping) or annotation in (dict, collections.abc.Mapping):
        return "table (JSON)"
    return type_name(annotation)


def command_line_value(value: Any) -> str:
    """``value`` as it is written after ``--param NAME=`` (``none``, ``true``, ``0.5,0.3``, JSON
    for a table, text as it is)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        try:
            return json.dumps(dict(value))
        except TypeError:
            return show_value(value)
    if isinstance(value, list | tuple):
        return ",".join(command_line_value(v) for v in value)
    return value if isinstance(value, str) else show_value(value)


@dataclass(frozen=True)
class Parameter:
    """One setting: name, type annotation, default, doc line, unit, bounds and allowed values.

    Attributes:
        name: The keyword (and attribute) name.
        annotation: The type (resolved, e.g. ``float | None``).
        default: The value when none is given.
        doc: What the setting means, without its unit.
        unit: The unit of a number (or of each number of a sequence), e.g. "1/s"; "" if none.
        low, high: Bounds of a number (or of each number of a sequence); None: unbounded.
        low_open, high_open: Whether a bound itself is excluded.
        choices: Allowed values (besides a ``Literal`` annotation's), or a function returning them
            when asked (e.g. the backends installed here).
        hint: Added to the message of a value not among the choices (e.g. how to install more).
        declared: False for a keyword of a hand-written ``__init__`` (type conversion only).
    """

    name: str
    annotation: Any
    default: Any
    doc: str = ""
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: Choices | None = None
    hint: str = ""
    declared: bool = True

    # -- what the setting accepts ---------------------------------------------------------------
    def allowed(self, annotation: Any = None) -> tuple[Any, ...] | None:
        """The allowed values of the setting's ``Literal`` annotation or its ``choices`` (None: any)."""
        ann = self.annotation if annotation is None else annotation
        for member in _members(ann):
            if get_origin(member) is Literal:
                return get_args(member)
        if self.choices is None:
            return None
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def bounds(self, whole: bool = False) -> str:
        """The bounds as text: ``[0, 1000]``, ``(0, 10]``, ``>= 0``; "" if unbounded."""

        def fmt(x: float) -> str:
            return str(int(x)) if whole and float(x).is_integer() else f"{x:g}"

        low, high = self.low, self.high
        if low is None and high is None:
            return ""
        if high is None:
            return f"{'>' if self.low_open else '>='} {fmt(cast(float, low))}"
        if low is None:
            return f"{'<' if self.high_open else '<='} {fmt(high)}"
        return f"{'(' if self.low_open else '['}{fmt(low)}, {fmt(high)}{')' if self.high_open else ']'}"

    def expected(self, annotation: Any = None) -> str:
        """What the setting accepts, in words: ``a finite number in [0, 1000] 1/s or none``."""
        ann = self.annotation if annotation is None else annotation
        if get_origin(ann) in (typing.Union, types.UnionType):
            return " or ".join(self.expected(m) for m in get_args(ann))
        if ann is type(None):
            return "none"
        if ann is float or ann is int:
            kind = "a finite number" if ann is float else "a whole number"
            return f"{kind} {self.describe(ann)}".rstrip()
        if ann is bool:
            return "true or false"
        allowed = self.allowed(ann) if get_origin(ann) is Literal or ann is str else None
        if allowed is not None:
            return "one of " + ", ".join(repr(a) for a in allowed)
        if ann is str:
            return "text"
        if get_origin(ann) in _SEQUENCES or ann in _SEQUENCES:
            args = [a for a in get_args(ann) if a is not Ellipsis]
            items = self.expected(args[0]) if args else "values"
            items = items.replace("a finite number", "finite numbers").replace("a whole number", "whole numbers")
            return f"a list of {items}"
        if get_origin(ann) in (dict, collections.abc.Mapping) or ann in (dict, collections.abc.Mapping):
            return "a table"
        return type_name(ann)

    def describe(self, annotation: Any = None) -> str:
        """Range, unit and choices as text, e.g. ``in (0, 10] s``, ``>= 0 rad``, ``[m]``, ``one of a, b``."""
        ann = self.annotation if annotation is None else annotation
        bounds = self.bounds(whole=int in _members(ann))
        parts = [f"in {bounds}" if bounds.startswith(("[", "(")) else bounds] if bounds else []
        if self.unit:
            parts.append(self.unit if bounds else f"[{self.unit}]")
        if self.choices is not None and annotation is None:
            try:
                parts.append("one of " + ", ".join(str(a) for a in self.allowed() or ()))
            except Exception:  # a choices function that fails: listed, not fatal
                parts.append("(its choices failed to load)")
        return " ".join(parts)

    # -- checking and converting ---------------------------------------------------------------
    def check(self, value: Any) -> Any:
        """``value`` converted to the setting's type (an int to a float, a list to a tuple) if it is
        allowed, else ConfigError (wrong type), ValueRangeError (NaN, infinite, out of bounds),
        UnknownNameError (not an allowed value) or ShapeError (wrong length)."""
        return self._check(self.annotation, value, dynamic=True)

    def parse(self, value: Any) -> Any:
        """``value`` from a command line or a file (``"0.5"``, ``"none"``, ``"a,b,c"``, ``"true"``,
        JSON text for a table) converted to the annotated type, unchecked; ValueError or TypeError if
        it cannot be read as that type."""
        return _parse(self.annotation, value)

    def _fail(self, kind: type[Exception], value: Any, annotation: Any = None) -> Exception:
        return kind(f"{self.name}: expected {self.expected(annotation)}, got {show_value(value)}")

    def _check(self, ann: Any, value: Any, dynamic: bool) -> Any:
        origin = get_origin(ann)
        if ann is Any or ann is inspect.Parameter.empty:
            return value
        if origin in (typing.Union, types.UnionType):
            return self._check_union(ann, value, dynamic)
        if ann is type(None):
            if value is None:
                return None
            raise self._fail(ConfigError, value, ann)
        if origin is Literal or ann is str:
            return self._check_choice(ann, value, dynamic)
        if ann is bool:
            if isinstance(value, bool | np.bool_):
                return bool(value)
            raise self._fail(ConfigError, value, ann)
        if ann is float or ann is int:
            return self._check_number(ann, value)
        if origin in _SEQUENCES or ann in _SEQUENCES:
            return self._check_sequence(ann, value, dynamic)
        if origin in (dict, collections.abc.Mapping) or ann in (dict, collections.abc.Mapping):
            if isinstance(value, Mapping):
                return dict(value)
            raise self._fail(ConfigError, value, ann)
        if not self.declared:  # a hand-written __init__'s own annotation: its class checks it
            return value
        raise TypeError(f"{self.name}: unsupported setting type {type_name(ann)}")

    def _check_union(self, ann: Any, value: Any, dynamic: bool) -> Any:
        members = get_args(ann)
        if value is None and type(None) in members:
            return None
        for member in members:
            if member is type(None):
                continue
            try:
                return self._check(member, value, dynamic)
            except ConfigError:  # not this member's type: try the next
                continue
            except UnknownNameError as e:
                others = [self.expected(m) for m in members if m is not member]
                if others:
                    raise UnknownNameError(f"{e}, or {' or '.join(others)}") from None
                raise
        raise self._fail(ConfigError, value)

    def _check_choice(self, ann: Any, value: Any, dynamic: bool) -> Any:
        allowed = None if (callable(self.choices) and not dynamic) else self.allowed(ann)
        if (allowed is None or all(isinstance(a, str) for a in allowed)) and not isinstance(value, str):
            raise self._fail(ConfigError, value, ann)
        if allowed is None:
            return value
        for a in allowed:
            if a == value and type(a) is type(value):
                return a
        hint = f". {self.hint}" if self.hint else ""
        raise UnknownNameError(
            f"{self.name}: unknown value {show_value(value)}; allowed: {', '.join(repr(a) for a in allowed)}{hint}"
        )

    def _check_number(self, ann: Any, value: Any) -> float | int:
        if not isinstance(value, numbers.Real) or isinstance(value, bool | np.bool_):
            raise self._fail(ConfigError, value, ann)
        try:
            v: float | int = int(value) if isinstance(value, numbers.Integral) else float(value)
        except OverflowError:
            raise self._fail(ValueRangeError, value, ann) from None
        if isinstance(v, float) and not math.isfinite(v):
            raise self._fail(ValueRangeError, value, ann)
        if ann is int and isinstance(v, float):
            if not v.is_integer():
                raise self._fail(ConfigError, value, ann)
            v = int(v)
        elif ann is float:
            try:
                v = float(v)
            except OverflowError:  # an int beyond the float range
                raise self._fail(ValueRangeError, value, ann) from None
        low, high = self.low, self.high
        if low is not None and (v <= low if self.low_open else v < low):
            raise self._fail(ValueRangeError, value, ann)
        if high is not None and (v >= high if self.high_open else v > high):
            raise self._fail(ValueRangeError, value, ann)
        if self.choices is not None:
            allowed = self.allowed(ann) or ()
            if v not in allowed:
                raise UnknownNameError(
                    f"{self.name}: unknown value {show_value(value)}; allowed: {', '.join(map(str, allowed))}"
                )
        return v

    def _check_sequence(self, ann: Any, value: Any, dynamic: bool) -> Any:
        if isinstance(value, str | bytes | Mapping) or not isinstance(value, Iterable):
            raise self._fail(ConfigError, value, ann)
        items = list(np.asarray(value).tolist() if isinstance(value, np.ndarray) else value)
        args = get_args(ann)
        if len(args) <= 1 or (len(args) == 2 and args[1] is Ellipsis):
            elements = [args[0] if args else Any] * len(items)
        elif len(items) != len(args):  # tuple[X, Y]: a fixed length
            raise ShapeError(f"{self.name}: expected {len(args)} values, got {len(items)}: {show_value(value)}")
        else:
            elements = list(args)
        out = [
            replace(self, name=f"{self.name}[{i}]")._check(e, x, dynamic)
            for i, (e, x) in enumerate(zip(elements, items, strict=True))
        ]
        return out if (get_origin(ann) or ann) is list else tuple(out)


def _members(annotation: Any) -> tuple[Any, ...]:
    """The members of a union annotation, or the annotation itself."""
    if get_origin(annotation) in (typing.Union, types.UnionType):
        return get_args(annotation)
    return (annotation,)


def _parse(ann: Any, value: Any) -> Any:
    """Command-line text (or file data) as the annotated type; ValueError/TypeError if unreadable."""
    origin = get_origin(ann)
    if ann is Any or ann is inspect.Parameter.empty:
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(ann)
        if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
            if type(None) in options:
                return None
        has_seq = any(get_origin(o) in _SEQUENCES for o in options)
        for opt in options:
            if opt is type(None):
                continue
            if opt is str and isinstance(value, str) and "," in value and has_seq:
                continue  # "1,2,3" on a command line means the sequence
            try:
                return _parse(opt, value)
            except (TypeError, ValueError):
                continue
        raise ValueError(value)
    if origin is Literal:
        for a in get_args(ann):
            if value == a or (isinstance(value, str) and str(a) == value.strip()):
                return a
        raise ValueError(value)
    if origin in _SEQUENCES or ann in _SEQUENCES:
        args = [a for a in get_args(ann) if a is not Ellipsis]
        if isinstance(value, str):
            items: list[Any] = [x.strip() for x in value.split(",")] if value.strip() else []
        elif isinstance(value, Iterable) and not isinstance(value, bytes | Mapping):
            items = list(value)
        else:
            raise TypeError(value)
        kinds = args if len(args) == len(items) else [args[0] if args else Any] * len(items)
        conv = [_parse(k, x) for k, x in zip(kinds, items, strict=True)]
        return conv if (origin or ann) is list else tuple(conv)
    if ann is bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in ("true", "1", "yes", "false", "0", "no"):
            return value.strip().lower() in ("true", "1", "yes")
        raise ValueError(value)
    if ann is int:
        if isinstance(value, bool):
            raise TypeError(value)
        if isinstance(value, str):
            number = float(value)  # "3", "3.0", "1e3"; "nan" and "inf" are refused by the check, as numbers
            if math.isfinite(number) and not number.is_integer():
                raise ValueError(value)
            return int(number) if math.isfinite(number) else number
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(value)
        return int(value)
    if ann is float:
        if isinstance(value, bool):
            raise TypeError(value)
        if isinstance(value, str) and value.strip().lower() in ("nan", "+nan", "-nan"):
            return math.nan  # refused by the check, as NaN
        return float(value)
    if ann is str:
        if not isinstance(value, str):
            raise TypeError(value)
        return value
    if origin in (dict, collections.abc.Mapping) or ann in (dict, collections.abc.Mapping):
        table = json.loads(value) if isinstance(value, str) else value  # JSON text on a command line
        if not isinstance(table, Mapping):
            raise TypeError(value)
        return dict(table)
    return value


def setting(
    doc: str,
    *,
    default: T,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: Choices | None = None,
    hint: str = "",
) -> T:
    """Declare a setting of a :class:`Settings` class (every resolver is one)::

        kv: float = setting("Null-space gain Kv", default=0.3, unit="1/s", low=0, high=1e3)

    Args:
        doc: What it means (the unit goes in ``unit``).
        default: Its value when none is given (immutable: a tuple, not a list).
        unit: Unit of the number, or of each number of a sequence.
        low, high: Bounds of the number (or of each number of a sequence); None: unbounded.
        low_open, high_open: Exclude the bound itself.
        choices: The allowed values of a text setting (a ``Literal`` annotation gives them too), or
            a function returning them when a value is checked (e.g. the backends installed here).
        hint: Added to the message of a value not among the choices.

    ``default`` is a keyword so that type checkers see it (``typing.dataclass_transform``).
    """
    return cast(
        T,
        Parameter(
            "",
            None,
            default,
            doc,
            unit,
            low,
            high,
            low_open,
            high_open,
            tuple(choices) if choices is not None and not callable(choices) else choices,
            hint,
        ),
    )


@typing.dataclass_transform(kw_only_default=True, field_specifiers=(setting,))
class Settings:
    """Base of classes with declared settings (see the module docstring).

    Subclasses declare ``name: type = setting(doc, default=..., ...)``; every other annotated class
    attribute must be a ``ClassVar``. The constructor takes the settings as keywords, checks them
    (``Parameter.check``), stores them as attributes and calls :meth:`check_settings`. A subclass
    that writes its own ``__init__`` passes the settings on with ``super().__init__(**values)``."""

    _settings: ClassVar[Mapping[str, Parameter]] = types.MappingProxyType({})
    """Every setting of the class, its own first, then its bases' (filled per subclass)."""
    _declared: ClassVar[Mapping[str, Parameter]] = types.MappingProxyType({})
    """The settings the class itself declares."""
    _instance_names: ClassVar[frozenset[str]] = frozenset()
    """Attributes instances set besides their settings (reserved: no setting may take them)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        own = _declarations(cls)
        merged: dict[str, Parameter] = {}
        for klass in cls.__mro__:  # the most derived class first: a subclass's settings lead
            declared = own if klass is cls else vars(klass).get("_declared", {})
            for name, p in declared.items():
                merged.setdefault(name, p)
        cls._declared = types.MappingProxyType(own)
        cls._settings = types.MappingProxyType(merged)
        if merged and cls.__doc__:  # help() shows the settings, with units and bounds
            lines = [
                f"    {p.name}: {p.doc}" + (f" ({p.describe(p.annotation)})" if p.describe(p.annotation) else "")
                for p in merged.values()
            ]
            cls.__doc__ = inspect.cleandoc(cls.__doc__) + "\n\nSettings (keyword arguments):\n" + "\n".join(lines)
        if "__init__" not in vars(cls):
            cls.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
                [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
                + [
                    inspect.Parameter(
                        p.name, inspect.Parameter.KEYWORD_ONLY, default=p.default, annotation=p.annotation
                    )
                    for p in merged.values()
                ]
            )

    def __init__(self, **values: Any) -> None:
        spec = type(self)._settings
        unknown = sorted(set(values) - set(spec))
        if unknown:
            raise UnknownNameError(
                f"{type(self).__name__}: unknown setting(s) {unknown}; valid settings: {', '.join(spec) or '(none)'}"
            )
        for name, p in spec.items():
            setattr(self, name, p.check(values[name] if name in values else p.default))
        self.check_settings()

    def check_settings(self) -> None:
        """Rules that tie settings together (e.g. a safety distance below an influence distance),
        run after every setting has been checked and stored; raise a ``redopt.errors`` class.
        Overrides call ``super().check_settings()``. May also derive what depends on the settings
        alone (precomputed once, not in the control loop)."""

    @classmethod
    def parameters(cls) -> dict[str, Parameter]:
        """The settings: declared ones, or for a class that writes its own ``__init__`` the keyword
        parameters of that ``__init__`` (type and default only; with ``**kwargs`` also the declared
        settings it passes on)."""
        init = cls.__init__
        if init is Settings.__init__:
            return dict(cls._settings)
        sig = inspect.signature(init)
        try:
            hints = typing.get_type_hints(init)
        except Exception:  # unresolved forward references: fall back to the raw annotations
            hints = {}
        out: dict[str, Parameter] = {}
        for p in list(sig.parameters.values())[1:]:
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            out[p.name] = Parameter(p.name, hints.get(p.name, p.annotation), p.default, declared=False)
        if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            out.update({k: v for k, v in cls._settings.items() if k not in out})
        return out

    def get_params(self) -> dict[str, Any]:
        """Current values of the settings (stored as attributes of the same name)."""
        return {k: getattr(self, k) for k in self.parameters()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def _declarations(cls: type[Settings]) -> dict[str, Parameter]:
    """The settings ``cls`` declares itself, named and with resolved annotations; TypeError for a
    declaration that cannot work (no annotation, a default that fails its own check, a reserved name)."""
    annotations = vars(cls).get("__annotations__", {})
    writes_init = "__init__" in vars(cls)
    reserved = set(cls._instance_names)
    for klass in cls.__mro__[1:]:
        reserved |= {n for n in vars(klass) if n not in vars(klass).get("_declared", {})}
    out: dict[str, Parameter] = {}
    where = f"{cls.__module__}.{cls.__qualname__}"
    for name, value in list(vars(cls).items()):
        if not isinstance(value, Parameter):
            continue
        if name not in annotations:
            raise TypeError(f"{where}.{name}: a setting needs a type annotation ({name}: float = setting(...))")
        if name.startswith("_") or name in reserved:
            raise TypeError(f"{where}.{name}: the name is reserved (private, or an attribute of a base class)")
        if not value.doc or not isinstance(value.doc, str):
            raise TypeError(f"{where}.{name}: a setting needs a doc line")
        if isinstance(value.default, list | dict | set | bytearray):
            raise TypeError(
                f"{where}.{name}: the default must be immutable (a tuple, not a list; a MappingProxyType for a table)"
            )
        p = replace(value, name=name, annotation=_resolve(cls, name, annotations[name]))
        _check_declaration(where, p)
        try:
            p = replace(p, default=p._check(p.annotation, p.default, dynamic=False))
        except Exception as e:
            raise TypeError(f"{where}.{name}: the default {p.default!r} fails its own declaration: {e}") from e
        out[name] = p
        setattr(cls, name, p.default)  # the class attribute holds the default, as in a dataclass
    if not writes_init:
        for name, ann in annotations.items():
            classvar = _CLASSVAR.match(ann) if isinstance(ann, str) else get_origin(ann) is ClassVar or ann is ClassVar
            if name not in out and not classvar:
                raise TypeError(
                    f"{where}.{name}: an annotated class attribute is a setting; declare it with "
                    f"setting(doc, default=...), or annotate a class constant as ClassVar"
                )
    return out


def _resolve(cls: type, name: str, annotation: Any) -> Any:
    """The annotation of setting ``name`` as a type (under ``from __future__ import annotations`` it is text)."""
    if not isinstance(annotation, str):
        return annotation
    module = sys.modules.get(cls.__module__)
    holder = types.SimpleNamespace(__annotations__={name: annotation})
    try:
        return typing.get_type_hints(holder, vars(module) if module else {}, dict(vars(cls)))[name]
    except Exception as e:
        raise TypeError(f"{cls.__qualname__}.{name}: cannot resolve the annotation {annotation!r}: {e}") from e


def _check_declaration(where: str, p: Parameter) -> None:
    """TypeError for bounds on a setting that is not a number, or choices given twice."""
    kinds = {get_origin(m) or m for m in _members(p.annotation)} - {type(None)}
    numeric = kinds & {float, int} or any(
        get_origin(m) in _SEQUENCES and set(get_args(m)) & {float, int} for m in _members(p.annotation)
    )
    if (p.low is not None or p.high is not None) and not numeric:
        raise TypeError(f"{where}.{p.name}: bounds are for numbers, the type is {type_name(p.annotation)}")
    if p.choices is not None and Literal in kinds:
        raise TypeError(f"{where}.{p.name}: give the allowed values once, as a Literal or as choices")
    for bound in (p.low, p.high):
        if bound is not None and not (isinstance(bound, numbers.Real) and math.isfinite(bound)):
            raise TypeError(f"{where}.{p.name}: a bound must be a finite number, got {bound!r}")


def require_less(obj: Settings, name: str, other: str) -> None:
    """ValueRangeError unless setting ``name`` is below setting ``other`` (when both are set), for
    :meth:`Settings.check_settings`; the message names both, with the unit."""
    value, bound = getattr(obj, name), getattr(obj, other)
    if value is None or bound is None or value < bound:
        return
    unit = type(obj).parameters()[name].unit
    u = f" {unit}" if unit else ""
    raise ValueRangeError(f"{name}: expected less than {other} ({bound:g}{u}), got {value:g}{u}")
