"""A resolver's code fingerprint: what makes a case id change when the code behind it does.

The fingerprint hashes the source files of the modules that define the resolver class and its
bases, plus the modules of the same top-level package that those modules use (for the built-in
resolvers: ``solvers.ga`` behind ``multipreview``; for a plug-in: its own helper modules). It
reads the files on disk, so an editable plug-in that was edited counts. redopt's own version goes
into the case id separately.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
import types
from pathlib import Path

from .resolver import Resolver

__all__ = ["code_fingerprint", "source_files"]


def _module_file(module: types.ModuleType) -> Path | None:
    try:
        name = inspect.getsourcefile(module)
    except TypeError:  # built-in or namespace module
        return None
    return Path(name) if name else None


def source_files(cls: type[Resolver]) -> list[Path]:
    """The files whose content the fingerprint of ``cls`` covers, sorted."""
    modules: dict[str, types.ModuleType] = {}
    for klass in cls.__mro__:
        if klass in (Resolver, object) or klass.__module__ in ("abc", "builtins"):
            continue
        module = sys.modules.get(klass.__module__)
        if module is not None:
            modules[module.__name__] = module
    for module in list(modules.values()):
        package = module.__name__.split(".")[0]
        if package == "redopt":
            continue
        for value in vars(module).values():
            used = value if isinstance(value, types.ModuleType) else sys.modules.get(getattr(value, "__module__", ""))
            if isinstance(used, types.ModuleType) and used.__name__.split(".")[0] == package:
                modules.setdefault(used.__name__, used)
    files = {f for f in (_module_file(m) for m in modules.values()) if f is not None and f.is_file()}
    return sorted(files)


def code_fingerprint(cls: type[Resolver]) -> str:
    """First 16 hex digits of the SHA-256 over the source files of ``cls`` (see the module doc);
    ``"unknown"`` when no source is found (e.g. a class defined in a notebook cell)."""
    files = source_files(cls)
    if not files:
        return "unknown"
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]
