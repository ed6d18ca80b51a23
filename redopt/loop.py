"""The control loop's timing rule: how a command acts over its period and when it takes effect.

Three fields, read alike from a scenario file and from a suite (a suite's override every
scenario's, for every resolver):

- ``sampling``: "continuous" (a feedback law re-evaluated at the RK4 stages, the paper's
  simulation) or "held" (every command evaluated once, at the sample (t, q(t)), and held over the
  period: a digital controller's zero-order hold).
- ``latency``: "none" (the command computed from the sample at t acts from t), a number of
  seconds L >= 0 (it acts from t + L), or "measured" (from t + that step's compute (wall) time).
  Until a command takes effect the previous one holds (before the first: rest, q_dot = 0). The
  controller is busy while it computes: a latency longer than the period h is a deadline miss.
- ``late``: what happens to a command that misses its deadline: "apply" (it acts when it arrives;
  the next sample is taken at the first period start after that) or "drop" (it is discarded, the
  previous command holds, and the next sample is taken at the next period start).

A run records the rule it ran under (``Run.sampling``, ``Run.latency``, ``Run.late``) and the
latency each command was applied with (the step array ``latency``), so a measured run replays bit
for bit (``redopt.replay``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .config import Table
from .errors import ConfigNameError, ConfigRangeError

__all__ = [
    "SAMPLINGS",
    "LATENCY_RULES",
    "LATE_POLICIES",
    "MAX_LATENCY",
    "LOOP_FIELDS",
    "LoopRule",
    "read_loop",
    "check_latency",
    "latency_label",
]

SAMPLINGS = ("continuous", "held")
"""How a command acts over its period."""
LATENCY_RULES = ("none", "measured")
"""The named latencies (besides a number of seconds)."""
LATE_POLICIES = ("apply", "drop")
"""What happens to a command whose latency exceeds the period."""
MAX_LATENCY = 10.0
"""[s] The longest fixed latency a file may give."""
LOOP_FIELDS = ("sampling", "latency", "late")
"""The fields of a scenario file or a suite that set the rule."""


@dataclass(frozen=True)
class LoopRule:
    """One timing rule (see the module docstring); ``latency`` is "none", "measured" or seconds."""

    sampling: str = "continuous"
    latency: str | float = "none"
    late: str = "apply"

    def as_dict(self) -> dict[str, Any]:
        return {"sampling": self.sampling, "latency": self.latency, "late": self.late}

    @property
    def default(self) -> bool:
        """Today's loop (and the paper's): continuous, no latency."""
        return self == LoopRule()

    def describe(self) -> str:
        """One line for a report, e.g. "held, latency measured (late commands applied)"."""
        if self.latency == "none":
            return f"{self.sampling}, no latency"
        lat = latency_label(self.latency)
        unit = "" if isinstance(self.latency, str) else " s"
        return f"{self.sampling}, latency {lat}{unit} (late commands {_PAST[self.late]})"

    def updated(self, fields: dict[str, Any]) -> LoopRule:
        """This rule with the given fields (a suite's) replaced."""
        return LoopRule(**{**self.as_dict(), **fields})


_PAST = {"apply": "applied", "drop": "dropped"}


def check_latency(value: Any, where: str) -> str | float:
    """``value`` as a latency ("none", "measured" or seconds in [0, MAX_LATENCY]); a one-line
    error naming ``where`` (e.g. "s.toml: latency") otherwise."""
    if isinstance(value, str):
        if value not in LATENCY_RULES:
            raise ConfigNameError(
                f"{where}: unknown value {value[:40]!r}; allowed: {', '.join(LATENCY_RULES)} or a number of seconds"
            )
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigNameError(
            f"{where}: expected {' or '.join(repr(r) for r in LATENCY_RULES)} or a number of seconds, "
            f"got {type(value).__name__}"
        )
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= MAX_LATENCY):
        raise ConfigRangeError(f"{where}: expected a number of seconds in [0, {MAX_LATENCY:g}], got {value!r:.40}")
    return v


def latency_label(latency: str | float) -> str:
    """The results table's text of a latency: "none", "measured", "replay" or the seconds."""
    return latency if isinstance(latency, str) else f"{latency:g}"


def read_loop(top: Table) -> dict[str, Any]:
    """The rule's fields that a file (a scenario's or a suite's ``top`` table) gives, validated;
    the absent ones are left out (``LoopRule(**read_loop(top))`` fills them with today's loop)."""
    out: dict[str, Any] = {}
    if top.has("sampling"):
        out["sampling"] = top.string("sampling", choices=SAMPLINGS)
    if top.has("latency"):
        out["latency"] = check_latency(top.raw("latency"), f"{top.source}: {top.field('latency')}")
    if top.has("late"):
        out["late"] = top.string("late", choices=LATE_POLICIES)
    return out
