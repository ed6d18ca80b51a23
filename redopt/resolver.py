"""The resolver interface: what the simulator gives a resolver each control period
(:class:`Observation`) and what it gets back (:class:`Command`).

A resolver subclasses :class:`Resolver`, sets ``name``, declares its settings once with
:func:`~redopt.settings.setting` (type, default, doc, unit, bounds; checked by the generated
keyword-only constructor and stored as attributes of the same names), and implements
:meth:`Resolver.step`. The simulator calls ``reset`` once per run and ``step`` once per
control period h; only ``step`` (plus one evaluation of a returned feedback law) is timed.
"""

from __future__ import annotations

import abc
import importlib.util
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, ValueRangeError
from .preview import preview_weights
from .settings import Parameter, Settings, setting

if TYPE_CHECKING:
    from .geometry import World
    from .robot import Robot
    from .scenario import Scenario
    from .trajectory import Trajectory

__all__ = [
    "Observation",
    "Command",
    "Resolver",
    "Parameter",
    "FeedbackLaw",
    "setting",
    "KP_SETTING",
    "MAX_GAIN_KP",
    "installed",
]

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
        target_rotation: A pose task's target hand rotation R_d(t) (3, 3), world-aligned; None
            for a position task.
        target_angular_velocity: omega_d(t) [rad/s], world frame, (3,); None for a position task.
        preview_end: What a preview out of view counts for ("hold", "drop", "renormalise";
            :mod:`redopt.preview`).
        body_poses: In a dynamic scene (a body moves or emerges; ``redopt.sensing``), the bodies'
            poses as seen at t (N, 3, 4) (rotation, then centre [m]; a body not yet visible is
            parked at ``redopt.sensing.PARK``), the poses of ``world``'s bodies; None in a static scene.
        body_velocity: In a dynamic scene, the measured centre velocity of each visible body [m/s]
            (N, 3) (zero for the others); None in a static scene.
        visible: In a dynamic scene, (N,) whether each body is visible at t; None in a static scene.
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
    target_rotation: Array | None = None
    target_angular_velocity: Array | None = None
    preview_end: str = "hold"
    body_poses: Array | None = None
    body_velocity: Array | None = None
    visible: NDArray[np.bool_] | None = None

    @property
    def dynamic(self) -> bool:
        """Whether the scene is dynamic (``body_poses`` and ``body_velocity`` are given)."""
        return self.body_poses is not None

    def pair_velocity(self) -> Array | None:
        """The measured velocity [m/s] of each pair's body (K, 3), or None in a static scene."""
        if self.body_velocity is None:
            return None
        return self.body_velocity[self.world.pairs.body]

    def target_at(self, t: float | Array) -> tuple[Array, Array]:
        """(r_d(t'), dr_d/dt(t')) for t' <= t + window, a time or an array of times (then shapes
        t.shape + (3,)); ValueRangeError beyond (no peeking)."""
        late = float(np.max(t))
        if late > self.t + self.window + 1e-9:
            raise ValueRangeError(
                f"target_at: time {late:.3f} s is beyond the visibility window "
                f"({self.window} s after t = {self.t:.3f} s)"
            )
        return self._trajectory.state(t)

    def orientation_at(self, t: float | Array) -> tuple[Array, Array]:
        """(R_d(t'), omega_d(t')) of a pose task for t' <= t + window, a time or an array of times
        (shapes t.shape + (3, 3) and t.shape + (3,)); ValueRangeError beyond, ValueError for a
        position task."""
        self.target_at(t)  # the same visibility rule
        return self._trajectory.rotation(t), self._trajectory.angular_velocity(t)

    def preview(self, interval: float, count: int) -> tuple[Array, NDArray[np.bool_]]:
        """Previewed targets r_d(t + i interval), i = 1..count, (count, 3), and a visibility mask;
        targets beyond the window are those at its edge (see ``Trajectory.preview``)."""
        return self._trajectory.preview(self.t, interval, count, self.window)

    def preview_orientation(self, interval: float, count: int) -> tuple[Array, NDArray[np.bool_]]:
        """A pose task's previewed target rotations R_d at the times of :meth:`preview` (count, 3, 3)
        and the same visibility mask (those beyond the window are the rotation at its edge);
        ValueError for a position task."""
        return self._trajectory.preview_rotations(self.t, interval, count, self.window)

    def preview_in_view(self, interval: float, count: int) -> NDArray[np.bool_]:
        """Which previews t + i interval, i = 1..count, the measurement block sees: within the
        window and not after the path's end (count,)."""
        times, visible = self._trajectory.preview_times(self.t, interval, count, self.window)
        return visible & (self.t + interval * np.arange(1, int(count) + 1) <= self._trajectory.duration + 1e-9)

    def preview_weights(self, k: Array, interval: float) -> Array:
        """The weights k_i (p,) of previews at ``interval`` under the scenario's ``preview_end``
        rule (:func:`redopt.preview.preview_weights`)."""
        return preview_weights(k, self.preview_in_view(interval, len(k)), self.preview_end)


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


MAX_GAIN_KP = 1e3
"""Largest hand position gain Kp [1/s] a resolver accepts (as a scenario's kp)."""

KP_SETTING: float | None = setting(
    "Hand position gain Kp; none takes the scenario's", default=None, unit="1/s", low=0.0, high=MAX_GAIN_KP
)
"""The ``kp`` setting of a resolver with its own hand gain (``kp: float | None = KP_SETTING``); read
it through :attr:`Resolver.hand_gain`."""


def installed(module: str) -> bool:
    """Whether the top-level module ``module`` can be imported here (looked up, not imported)."""
    return importlib.util.find_spec(module) is not None


class Resolver(Settings, abc.ABC):
    """Base of every resolver. Subclasses set ``name``, declare their settings with
    :func:`~redopt.settings.setting` and implement ``step``."""

    name: ClassVar[str]
    stochastic: ClassVar[bool] = True
    """Whether runs differ with the seed on one scene (draws from ``rng``). A deterministic
    resolver (False) on a scene without perturbations runs once per suite, not once per seed."""
    geometry: ClassVar[str] = ""
    """The distance backend ``step`` optimises on (a key of ``redopt.geometry.BACKENDS``: "sdf",
    "kernel" or "fcl"; a library's own, e.g. "coal" or "mujoco"; "" if it uses no distances). Runs
    and result rows record it."""
    requires: ClassVar[tuple[str, ...]] = ()
    """Top-level modules ``reset``/``step`` import that redopt does not install (e.g. ``("pink",
    "pinocchio")``); imported lazily, so that listing the resolver needs none of them."""
    install_hint: ClassVar[str] = ""
    """The command that installs ``requires``, e.g. ``pip install "redopt[peers]"``."""
    in_default_suite: ClassVar[bool] = True
    """Whether ``all_resolvers = true`` picks it (False: a suite names it explicitly)."""
    _instance_names: ClassVar[frozenset[str]] = frozenset({"scenario", "robot", "rng"})

    @classmethod
    def missing_requirements(cls) -> tuple[str, ...]:
        """The modules of ``requires`` that are not installed here."""
        return tuple(m for m in cls.requires if not installed(m))

    @classmethod
    def requirement_error(cls) -> str | None:
        """One line naming the missing modules and the install command, or None if none is missing."""
        missing = cls.missing_requirements()
        if not missing:
            return None
        how = f"; install with: {cls.install_hint}" if cls.install_hint else ""
        return f"resolver {getattr(cls, 'name', cls.__name__)!r} needs {', '.join(missing)} (not installed){how}"

    @classmethod
    def check_requirements(cls) -> None:
        """ConfigError (:meth:`requirement_error`) unless every module of ``requires`` is installed."""
        problem = cls.requirement_error()
        if problem is not None:
            raise ConfigError(problem)

    def check_scenario(self, scenario: Scenario) -> None:
        """Raise a RedoptError (one line) if this resolver, with its settings, cannot run
        ``scenario`` (e.g. a gain that the scenario's h makes unstable). A suite calls it for each
        of its scenarios at load time, so the refusal is an error of the file, not a failed run;
        ``reset`` should call it too. The default accepts every scenario."""

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        """Prepare for a run; every random draw must come from ``rng``. Stores scenario, robot, rng."""
        self.scenario = scenario
        self.robot = scenario.robot
        self.rng = rng

    @abc.abstractmethod
    def step(self, obs: Observation) -> Command:
        """The command for the period [t, t + h)."""

    @property
    def hand_gain(self) -> float:
        """Kp [1/s] of the hand feedback: the resolver's ``kp`` setting if it has one and it is set,
        else the scenario's (after ``reset``)."""
        kp = getattr(self, "kp", None)
        return float(self.scenario.kp if kp is None else kp)
