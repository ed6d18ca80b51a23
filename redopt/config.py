"""Reading typed fields out of parsed TOML tables, with errors that name the file, the field and
what is allowed (shared by scenario and suite files)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["Table", "read_toml"]


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; ConfigError with the file name and the parser's message on failure."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: no such file") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: malformed TOML: {e}") from e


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

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.field(key)}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise self.error(key, "required field is missing")
            return default
        return self.data.pop(key)

    def number(self, key: str, default: Any = ..., *, positive: bool = False, nonnegative: bool = False) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(key, f"expected a number, got {v!r}")
        v = float(v)
        if math.isnan(v) or math.isinf(v):
            raise self.error(key, f"expected a finite number, got {v}")
        if positive and v <= 0:
            raise self.error(key, f"expected a number > 0, got {v}")
        if nonnegative and v < 0:
            raise self.error(key, f"expected a number >= 0, got {v}")
        return v

    def integer(self, key: str, default: Any = ..., minimum: int | None = None) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, f"expected a whole number, got {v!r}")
        if minimum is not None and v < minimum:
            raise self.error(key, f"expected a whole number >= {minimum}, got {v}")
        return v

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.error(key, f"unknown value {v!r}; allowed: {', '.join(choices)}")
        return v

    def vector(self, key: str, length: int | None = None, default: Any = ...) -> list[float]:
        v = self.raw(key, default)
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v):
            raise self.error(key, f"expected a list of numbers, got {v!r}")
        if length is not None and len(v) != length:
            raise self.error(key, f"expected {length} numbers, got {len(v)}")
        if any(math.isnan(x) or math.isinf(x) for x in v):
            raise self.error(key, f"expected finite numbers, got {v}")
        return [float(x) for x in v]

    def strings(self, key: str, default: Any = ...) -> list[str]:
        v = self.raw(key, default)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.error(key, f"expected a list of strings, got {v!r}")
        return list(v)

    def sub(self, key: str, allowed: tuple[str, ...], default: Any = ...) -> Table:
        return Table(self.raw(key, default), self.source, self.field(key), allowed)

    def done(self) -> None:
        unknown = sorted(self.data)
        if unknown:
            where = f" in {self.where}" if self.where else ""
            raise ConfigError(
                f"{self.source}: unknown key(s) {unknown}{where}; allowed keys: {', '.join(self.allowed)}"
            )
