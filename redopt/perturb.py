"""Seeded perturbations: every seed of a perturbed scene is a different but similar instance of it.

A scenario file (or a suite, for all its scenarios) declares::

    [perturb]
    q0_deg = 2.0        # uniform jitter of each start angle in [-q0_deg, q0_deg] [deg]
    bodies_m = 0.01     # uniform jitter of each obstacle's position, per axis [m] (targets stay)

Seed 0 is always the unperturbed scene. Seed s > 0 draws from ``numpy.random.default_rng([s,
0x9E27])`` (a stream of its own, independent of the resolver's). An instance must load like any
scenario (start angles within limits, path reachable, no body in the robot's base); if it does
not, the next draw of the same stream is tried, so the instance of a seed is always the same.
``redopt.scenario.load_instance`` builds a seed's instance of a scenario file.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import Table
from .errors import ConfigError, RedoptError

__all__ = [
    "Perturbation",
    "PERTURB_KEYS",
    "read_perturbation",
    "perturbed_data",
    "instance",
    "describe",
]

PERTURB_KEYS = ("q0_deg", "bodies_m")
_MAX = {"q0_deg": 30.0, "bodies_m": 0.1}  # [deg], [m]: beyond these it is another scene
_DRAWS = 50
_STREAM = 0x9E27


@dataclass(frozen=True)
class Perturbation:
    """Jitter amplitudes: q0_deg [deg] per start angle, bodies_m [m] per obstacle coordinate."""

    q0_deg: float = 0.0
    bodies_m: float = 0.0

    @property
    def active(self) -> bool:
        return self.q0_deg > 0 or self.bodies_m > 0

    def as_dict(self) -> dict[str, float]:
        return {"q0_deg": self.q0_deg, "bodies_m": self.bodies_m} if self.active else {}


def read_perturbation(raw: Any, source: str, where: str = "perturb") -> Perturbation:
    """Validate a ``[perturb]`` table (ConfigError naming file, field and allowed range)."""
    t = Table(raw, source, where, PERTURB_KEYS)
    values = {}
    for key in PERTURB_KEYS:
        v = t.number(key, 0.0, nonnegative=True)
        if v > _MAX[key]:
            raise t.out_of_range(key, f"expected at most {_MAX[key]:g}, got {v!r}")
        values[key] = v
    t.done()
    return Perturbation(**values)


def perturbed_data(data: dict[str, Any], seed: int, perturbation: Perturbation, attempt: int) -> dict[str, Any]:
    """The scenario table of draw ``attempt`` (0, 1, ...) of ``seed``'s instance (a new dict)."""
    out = copy.deepcopy(data)
    if seed == 0 or not perturbation.active:
        return out
    rng = np.random.default_rng([seed, _STREAM])
    for _ in range(attempt):  # the earlier draws of this stream, discarded
        _draw(rng, out, perturbation)
    q0, bodies = _draw(rng, out, perturbation)
    if q0 is not None:
        out["q0_deg"] = q0
    for body, position in zip(out.get("bodies", []), bodies, strict=False):
        if position is not None:
            body["position"] = position
    return out


def _draw(rng: np.random.Generator, data: dict[str, Any], p: Perturbation) -> tuple[Any, list[Any]]:
    q0 = data.get("q0_deg")
    new_q0 = None
    if isinstance(q0, list):
        jitter = rng.uniform(-p.q0_deg, p.q0_deg, len(q0))
        new_q0 = [float(a) + float(j) for a, j in zip(q0, jitter, strict=True)] if p.q0_deg > 0 else None
    bodies = data.get("bodies", [])
    positions: list[Any] = []
    for body in bodies if isinstance(bodies, list) else []:
        jitter = rng.uniform(-p.bodies_m, p.bodies_m, 3)
        moves = isinstance(body, dict) and body.get("role", "obstacle") == "obstacle" and p.bodies_m > 0
        pos = body.get("position") if isinstance(body, dict) else None
        if moves and isinstance(pos, list) and len(pos) == 3:
            positions.append([float(x) + float(j) for x, j in zip(pos, jitter, strict=True)])
        else:
            positions.append(None)
    return new_q0, positions


def instance(build: Any, data: dict[str, Any], source: str, seed: int, perturbation: Perturbation) -> Any:
    """``build(table, source)`` of seed ``seed``'s instance: the first draw that loads."""
    last: RedoptError | None = None
    for attempt in range(_DRAWS if seed and perturbation.active else 1):
        try:
            return build(perturbed_data(data, seed, perturbation, attempt), source)
        except RedoptError as e:
            if not (seed and perturbation.active):
                raise
            last = e
    raise ConfigError(
        f"{source}: perturb: no instance of seed {seed} loads in {_DRAWS} draws "
        f"(q0_deg = {perturbation.q0_deg:g}, bodies_m = {perturbation.bodies_m:g}); last: {last}"
    )


def describe(p: Perturbation) -> str:
    """A short label, e.g. ``q0 ±2 deg, obstacles ±10 mm``."""
    parts = []
    if p.q0_deg:
        parts.append(f"q0 ±{p.q0_deg:g} deg")
    if p.bodies_m:
        parts.append(f"obstacles ±{p.bodies_m * 1e3:g} mm")
    return ", ".join(parts) if parts else "none"
