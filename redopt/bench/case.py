"""The records a suite is made of and an executor hands out: a :class:`Case` (one simulation,
everything that determines its numbers, and its stable id) and a :class:`Job` (a case and how its
step times are taken). Both are frozen and travel to worker processes and Dask workers as
themselves (pickled), never flattened to a dict."""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from ..errors import ConfigError, did_you_mean
from ..loop import LoopRule

__all__ = ["Case", "Job", "case_id", "label", "match_label", "CASE_ID", "id64"]

CASE_ID = re.compile(r"[0-9a-f]{16}")
"""What a case id is: 16 hexadecimal digits (:func:`case_id`)."""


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
        """The case as plain data, one entry per field (for records and JSON; executors hand their
        workers the :class:`Job` itself)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Case:
        """The case of a :meth:`to_dict` (entries that are not fields are left out)."""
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
class Job:
    """A case as an executor gives it to a worker: the case, and how its step times are taken
    (``timing``: ``isolated``, ``shared``, ``inline`` or ``dask``; ``workers``: how many ran beside
    it), both recorded in its row."""

    case: Case
    timing: str = "inline"
    workers: int = 1


def id64(case_id: str) -> int:
    """A case id as a 64-bit number: the id's 16 hex digits themselves (so no two ids share one),
    or, for a string that is not such an id, the first 8 bytes of its BLAKE2b hash."""
    if CASE_ID.fullmatch(case_id):
        return int(case_id, 16)
    return int.from_bytes(hashlib.blake2b(case_id.encode(), digest_size=8).digest(), "big")
