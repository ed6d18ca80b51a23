"""Reading typed fields out of parsed TOML tables, with errors that name the file, the field and
what is allowed (shared by scenario and suite files).

Files are untrusted: :func:`read_toml` accepts only a regular, readable, UTF-8 file of at most
``MAX_FILE_BYTES`` whose tables and arrays nest at most ``MAX_DEPTH`` deep, and :class:`Table`
refuses numbers that do not fit a float or a 64-bit integer; every refusal is one ConfigError
line naming the file (and the field). An unknown choice or key is a ``ConfigNameError`` and a
number out of range a ``ConfigRangeError`` (both ConfigErrors; see ``redopt.errors``).
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from .errors import ConfigError, ConfigNameError, ConfigRangeError, UnknownNameError, ValueRangeError

__all__ = ["Table", "read_toml", "file_error", "MAX_FILE_BYTES", "MAX_DEPTH", "INT_MIN", "INT_MAX"]

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest scenario or suite file read [bytes] (the shipped ones are about 1 kB)."""
MAX_DEPTH = 16
"""Deepest nesting of tables and arrays in a file (a scenario needs 3)."""
INT_MIN, INT_MAX = -(2**63), 2**63 - 1
"""Whole numbers must fit a signed 64-bit integer (they are stored in result tables)."""


def file_error(message: str, cause: BaseException | None = None) -> ConfigError:
    """A ConfigError with ``message`` (which names the file and field) of the kind of ``cause``:
    a ConfigNameError for an unknown name, a ConfigRangeError for a number out of range."""
    if isinstance(cause, UnknownNameError):
        return ConfigNameError(message)
    if isinstance(cause, ValueRangeError):
        return ConfigRangeError(message)
    return ConfigError(message)


def read_toml(path: Path | str) -> dict[str, Any]:
    """Parse a TOML file; ConfigError with the file name and the reason on any failure (missing,
    a directory or other non-regular file, unreadable, too large, not UTF-8, malformed, nested
    deeper than ``MAX_DEPTH``)."""
    return parse_toml(read_text(path), str(path))


def read_text(path: Path | str) -> str:
    """The UTF-8 text of a scenario or suite file (ConfigError naming the file if it is missing,
    not a regular file, unreadable, larger than ``MAX_FILE_BYTES`` or not UTF-8)."""
    path = Path(path)
    try:
        info = os.stat(path)  # stat first: opening a FIFO or a device could block or never end
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: no such file") from e
    except OSError as e:
        raise ConfigError(f"{path}: cannot read it: {e.strerror or e}") from e
    if stat.S_ISDIR(info.st_mode):
        raise ConfigError(f"{path}: is a directory, expected a .toml file")
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(f"{path}: not a regular file, expected a .toml file")
    if info.st_size > MAX_FILE_BYTES:
        raise ConfigError(
            f"{path}: {info.st_size} bytes, larger than the {MAX_FILE_BYTES} bytes allowed for a TOML file"
        )
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read it: {e.strerror or e}") from e
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: larger than the {MAX_FILE_BYTES} bytes allowed for a TOML file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {e.start}: {raw[e.start : e.start + 1]!r})") from e


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML ``text`` (ConfigError naming ``source`` if it is malformed or nested deeper than
    ``MAX_DEPTH``)."""
    path = Path(source)
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(f"{source}: larger than the {MAX_FILE_BYTES} bytes allowed for a TOML file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: malformed TOML: {e}") from e
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{source}: malformed TOML: {str(e).split(':')[0]}") from e
    except RecursionError as e:
        raise ConfigError(f"{source}: tables or arrays nested too deeply (at most {MAX_DEPTH} levels)") from e
    _check_depth(data, path)
    return data


def _check_depth(data: Any, path: Path) -> None:
    """ConfigError if tables and arrays nest deeper than MAX_DEPTH (iterative: no recursion)."""
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ConfigError(f"{path}: tables or arrays nested too deeply (at most {MAX_DEPTH} levels)")
        children = node.values() if isinstance(node, dict) else node
        stack.extend((c, depth + 1) for c in children if isinstance(c, dict | list))


def _as_float(v: int | float) -> float:
    """float(v), ValueError for an integer too large for a float (instead of OverflowError)."""
    try:
        return float(v)
    except OverflowError as e:
        raise ValueError(v) from e


def _short(v: Any, limit: int = 60) -> str:
    """repr(v) cut to ``limit`` characters (a 400-digit number or a long string stays one short line)."""
    try:
        text = repr(v)
    except ValueError:  # an int too long for the interpreter's str conversion limit
        text = f"<{type(v).__name__} of more than 4300 digits>"
    return text if len(text) <= limit else f"{text[: limit - 5]}...{text[-2:]}"


class Table:
    """A TOML table being read: every ``get`` removes the key; ``done()`` rejects the leftovers."""

    def __init__(self, data: Any, source: str, where: str, allowed: tuple[str, ...]) -> None:
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: {where or 'top level'}: expected a table, got {type(data).__name__}")
        self.data = dict(data)
        self.source = source
        self.where = where
        self.allowed = allowed

    def field(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, message: str, kind: type[ConfigError] = ConfigError) -> ConfigError:
        """``kind`` (ConfigError, ConfigNameError or ConfigRangeError) naming the file and field."""
        return kind(f"{self.source}: {self.field(key)}: {message}")

    def error_from(self, key: str, cause: BaseException) -> ConfigError:
        """``cause`` (e.g. a constructor's refusal) as an error of field ``key``, of its kind
        (:func:`file_error`)."""
        return file_error(f"{self.source}: {self.field(key)}: {cause}", cause)

    def unknown(self, key: str, message: str) -> ConfigError:
        """An unknown name in field ``key`` (the message lists the valid ones)."""
        return self.error(key, message, ConfigNameError)

    def out_of_range(self, key: str, message: str) -> ConfigError:
        """A number of field ``key`` outside its range (the message gives it)."""
        return self.error(key, message, ConfigRangeError)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise self.error(key, "required field is missing")
            return default
        return self.data.pop(key)

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        unit: str = "",
    ) -> float:
        """A finite float; ``positive`` (> 0), ``nonnegative`` (>= 0), and the closed bounds
        ``minimum``/``maximum`` (``unit`` is shown with them, e.g. "s")."""
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(key, f"expected a number, got {_short(v)}")
        try:
            v = _as_float(v)
        except ValueError as e:
            raise self.out_of_range(
                key, f"expected a finite number, got an integer too large for a float ({_short(v)})"
            ) from e
        if math.isnan(v) or math.isinf(v):
            raise self.out_of_range(key, f"expected a finite number, got {v}")
        u = f" {unit}" if unit else ""
        if positive and v <= 0:
            raise self.out_of_range(key, f"expected a number > 0, got {v}")
        if nonnegative and v < 0:
            raise self.out_of_range(key, f"expected a number >= 0, got {v}")
        lo = "" if minimum is None else f"{minimum:g}"
        hi = "" if maximum is None else f"{maximum:g}"
        if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
            if minimum is not None and maximum is not None:
                allowed = f"in [{lo}, {hi}]{u}"
            elif minimum is not None:
                allowed = f">= {lo}{u}"
            else:
                allowed = f"<= {hi}{u}"
            raise self.out_of_range(key, f"expected a number {allowed}, got {v:g}")
        return v

    def integer(self, key: str, default: Any = ..., minimum: int | None = None, maximum: int | None = None) -> int:
        """A whole number within [minimum, maximum], and always within a signed 64-bit integer."""
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, f"expected a whole number, got {_short(v)}")
        lo = INT_MIN if minimum is None else max(minimum, INT_MIN)
        hi = INT_MAX if maximum is None else min(maximum, INT_MAX)
        if v < lo or v > hi:
            if minimum is None and maximum is None:
                raise self.out_of_range(key, f"expected a whole number that fits 64 bits [{lo}, {hi}], got {_short(v)}")
            if maximum is None:
                raise self.out_of_range(key, f"expected a whole number >= {lo} (and <= {hi}), got {_short(v)}")
            raise self.out_of_range(key, f"expected a whole number in [{lo}, {hi}], got {_short(v)}")
        return v

    def string(
        self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None, max_length: int = 10_000
    ) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {_short(v)}")
        if choices is not None and v not in choices:
            raise self.unknown(key, f"unknown value {_short(v)}; allowed: {', '.join(choices)}")
        if len(v) > max_length:
            raise self.out_of_range(key, f"expected at most {max_length} characters, got {len(v)}")
        return v

    def vector(
        self,
        key: str,
        length: int | None = None,
        default: Any = ...,
        *,
        bound: float | None = None,
        unit: str = "",
    ) -> list[float]:
        """A list of finite floats (``length`` of them if given), each within +-``bound`` if given."""
        v = self.raw(key, default)
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v):
            raise self.error(key, f"expected a list of numbers, got {_short(v)}")
        if length is not None and len(v) != length:
            raise self.error(key, f"expected {length} numbers, got {len(v)}")
        try:
            out = [_as_float(x) for x in v]
        except ValueError as e:
            raise self.out_of_range(key, "expected finite numbers, got an integer too large for a float") from e
        if any(math.isnan(x) or math.isinf(x) for x in out):
            raise self.out_of_range(key, f"expected finite numbers, got {_short(out)}")
        if bound is not None and any(abs(x) > bound for x in out):
            u = f" {unit}" if unit else ""
            raise self.out_of_range(key, f"expected numbers in [-{bound:g}, {bound:g}]{u}, got {_short(out)}")
        return out

    def strings(self, key: str, default: Any = ...) -> list[str]:
        v = self.raw(key, default)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.error(key, f"expected a list of strings, got {_short(v)}")
        return list(v)

    def sub(self, key: str, allowed: tuple[str, ...], default: Any = ...) -> Table:
        return Table(self.raw(key, default), self.source, self.field(key), allowed)

    def done(self) -> None:
        unknown = sorted(self.data)
        if unknown:
            where = f" in {self.where}" if self.where else ""
            shown = [_short(k, 40) for k in unknown[:10]]
            more = f" and {len(unknown) - 10} more" if len(unknown) > 10 else ""
            keys, allowed = ", ".join(shown), ", ".join(self.allowed)
            raise ConfigNameError(f"{self.source}: unknown key(s) [{keys}]{more}{where}; allowed keys: {allowed}")
