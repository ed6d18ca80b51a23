"""The resolver interface: what the simulator gives a resolver each control period
(:class:`Observation`) and what it gets back (:class:`Command`).

A resolver subclasses :class:`Resolver`, sets ``name``, takes its settings as typed keyword
arguments of ``__init__`` stored under the same attribute names (units in the docstring), and
implements :meth:`Resolver.step`. The simulator calls ``reset`` once per run and ``step`` once per
control period h; only ``step`` (plus one evaluation of a returned feedback law) is timed.
"""

from __future__ import annotations

import abc
import inspect
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .errors import ValueRangeError

if TYPE_CHECKING:
    from .geometry import World
    from .robot import Robot
    from .scenario import Scenario
    from .trajectory import Trajectory

__all__ = ["Observation", "Command", "Resolver", "Parameter", "FeedbackLaw"]

Array = NDArray[np.float64]
FeedbackLaw = Callable[[float, Array], Array]
"""q_dot(t, q) [rad/s], valid over one control period."""


@dataclass(frozen=True)
class Observation:
    """What a resolver may see at time t. Arrays are read-only.

    Attributes:
        t: Time [s].
        h: Control period [s].
        q: Joint angles q(t) [rad], (dof,).
        q_prev: q(t - h) [rad] (q(0) at the first step).
        target: Hand target r_d(t) [m], (3,).
        target_velocity: dr_d/dt(t) [m/s], (3,).
        robot: The robot.
        world: Bodies and distance queries.
        window: How far ahead [s] the measurement block sees the target path.
    """

    t: float
    h: float
    q: Array
    q_prev: Array
    target: Array
    target_velocity: Array
    robot: Robot
    world: World
    window: float
    _trajectory: Trajectory = field(repr=False)

    def target_at(self, t: float | Array) -> tuple[Array, Array]:
        """(r_d(t'), dr_d/dt(t')) for t' <= t + window, a time or an array of times (then shapes
        t.shape + (3,)); ValueRangeError beyond (no peeking)."""
        late = float(np.max(t))
        if late > self.t + self.window + 1e-9:
            raise ValueRangeError(
                f"target_at: time {late:.3f} s is beyond the visibility window "
                f"({self.window} s after t = {self.t:.3f} s)"
            )
        return self._trajectory.position(t), self._trajectory.velocity(t)

    def preview(self, interval: float, count: int) -> tuple[Array, NDArray[np.bool_]]:
        """Previewed targets r_d(t + i interval), i = 1..count, (count, 3), and a visibility mask;
        targets beyond the window are those at its edge (see ``Trajectory.preview``)."""
        return self._trajectory.preview(self.t, interval, count, self.window)


@dataclass(frozen=True)
class Command:
    """A resolver's output for one period: a held joint velocity or a feedback law, plus logs.

    Attributes:
        qdot: Joint velocity [rad/s], (dof,), held over the period; or None.
        law: Feedback law q_dot(t, q), re-evaluated by the RK4 stages; or None.
        info: Named arrays (or numbers) to log for this step; the same names and shapes every step.
    """

    qdot: Array | None = None
    law: FeedbackLaw | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (self.qdot is None) == (self.law is None):
            raise ValueRangeError("Command: give exactly one of qdot (a held velocity) or law (a feedback law)")

    def evaluate(self, t: float, q: Array) -> Array:
        """The joint velocity commanded at (t, q) [rad/s] (as the resolver gave it: the simulator
        checks that it is real, finite and of the right shape)."""
        if self.law is not None:
            return np.asarray(self.law(t, q))
        return np.asarray(self.qdot)


@dataclass(frozen=True)
class Parameter:
    """A resolver setting: name, type annotation (as text), default, and its docstring line."""

    name: str
    annotation: Any
    default: Any
    doc: str = ""


class Resolver(abc.ABC):
    """Base class of every resolver. Subclasses set ``name`` and implement ``step``."""

    name: ClassVar[str]
    stochastic: ClassVar[bool] = True
    """Whether runs differ with the seed on one scene (draws from ``rng``). A deterministic
    resolver (False) on a scene without perturbations runs once per suite, not once per seed."""

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        """Prepare for a run; every random draw must come from ``rng``. Stores scenario, robot, rng."""
        self.scenario = scenario
        self.robot = scenario.robot
        self.rng = rng

    @abc.abstractmethod
    def step(self, obs: Observation) -> Command:
        """The command for the period [t, t + h)."""

    @classmethod
    def parameters(cls) -> dict[str, Parameter]:
        """The constructor's keyword parameters, with types, defaults and docstring lines.

        An ``__init__`` that passes ``**kwargs`` on to its parent also lists the parent's
        parameters; a parameter without a docstring line takes the nearest parent's."""
        out: dict[str, Parameter] = {}
        docs: dict[str, str] = {}
        for klass in cls.__mro__:
            if not (isinstance(klass, type) and issubclass(klass, Resolver)):
                continue
            for k, v in _arg_docs((inspect.getdoc(klass) or "") if klass.__doc__ else "").items():
                docs.setdefault(k, v)
        for klass in cls.__mro__:
            init = vars(klass).get("__init__")
            if init is None or klass in (Resolver, object):
                continue
            sig = inspect.signature(init)
            try:
                hints = typing.get_type_hints(init)
            except Exception:  # unresolved forward references: fall back to the raw annotations
                hints = {}
            for p in list(sig.parameters.values())[1:]:
                if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name in out:
                    continue
                out[p.name] = Parameter(p.name, hints.get(p.name, p.annotation), p.default, docs.get(p.name, ""))
            if not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
                break
        return out

    def get_params(self) -> dict[str, Any]:
        """Current values of the constructor parameters (stored as attributes of the same name)."""
        return {k: getattr(self, k) for k in self.parameters()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def _arg_docs(doc: str) -> dict[str, str]:
    """``name: text`` entries of the ``Args:`` block of a Google-style docstring (first line each)."""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    if "Args:" not in (line.strip() for line in lines):
        return out
    start = [line.strip() for line in lines].index("Args:") + 1
    for line in lines[start:]:
        if line.strip() and not line.startswith(" "):
            break  # the next section
        if line.startswith("    ") and not line.startswith("     ") and ":" in line:
            key, text = line.strip().split(":", 1)
            out[key.strip()] = text.strip()
    return out
