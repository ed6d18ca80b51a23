"""Hand target paths with time scaling, and preview sampling.

A :class:`HandPath` maps a path parameter s in [0, 1] to a position [m] and its derivative dp/ds. A
:class:`Trajectory` runs a path over ``duration`` [s] with a time scaling (quintic by default:
zero velocity and acceleration at both ends), holds the start before t = 0 and the end after the
duration, and samples previews r_d(t + i t~) within a visibility window.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .checks import as_vector, require_positive
from .errors import ShapeError, UnknownNameError, ValueRangeError
from .orientation import OrientationPath
from .robot import freeze

__all__ = ["HandPath", "Segment", "Arc", "Waypoints", "Trajectory", "SCALINGS", "freeze"]

Array = NDArray[np.float64]
SCALINGS = ("quintic", "linear")


class HandPath(abc.ABC):
    """A curve p(s), s in [0, 1], in the base frame [m]."""

    @abc.abstractmethod
    def position(self, s: Array) -> Array:
        """p(s), shape s.shape + (3,)."""

    @abc.abstractmethod
    def derivative(self, s: Array) -> Array:
        """dp/ds [m], shape s.shape + (3,)."""

    @property
    def start(self) -> Array:
        return self.position(np.array(0.0))

    @property
    def end(self) -> Array:
        return self.position(np.array(1.0))


@dataclass(frozen=True)
class Segment(HandPath):
    """Straight segment from ``start_point`` to ``end_point`` [m]."""

    start_point: tuple[float, float, float]
    end_point: tuple[float, float, float]

    def position(self, s: Array) -> Array:
        a, b = np.asarray(self.start_point, float), np.asarray(self.end_point, float)
        return a + np.asarray(s, float)[..., None] * (b - a)

    def derivative(self, s: Array) -> Array:
        a, b = np.asarray(self.start_point, float), np.asarray(self.end_point, float)
        return np.broadcast_to(b - a, np.shape(s) + (3,)).copy()


@dataclass(frozen=True)
class Arc(HandPath):
    """Circular arc in a horizontal plane: centre + radius (cos phi, sin phi, 0), phi from
    ``start_deg`` to ``end_deg`` [deg]."""

    center: tuple[float, float, float]
    radius: float
    start_deg: float
    end_deg: float

    def __post_init__(self) -> None:
        require_positive(self.radius, "arc.radius")

    def _phi(self, s: Array) -> Array:
        return np.deg2rad(self.start_deg + np.asarray(s, float) * (self.end_deg - self.start_deg))

    def position(self, s: Array) -> Array:
        phi = self._phi(s)
        c = np.asarray(self.center, float)
        return c + self.radius * np.stack((np.cos(phi), np.sin(phi), np.zeros_like(phi)), axis=-1)

    def derivative(self, s: Array) -> Array:
        phi = self._phi(s)
        k = self.radius * np.deg2rad(self.end_deg - self.start_deg)
        return k * np.stack((-np.sin(phi), np.cos(phi), np.zeros_like(phi)), axis=-1)


@dataclass(frozen=True)
class Waypoints(HandPath):
    """Smooth path through ``points`` (N >= 2, each [m]): a C2 cubic spline in the normalised
    chord length, with zero curvature ("natural") at the ends."""

    points: tuple[tuple[float, float, float], ...]
    _spline: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        P = np.asarray(self.points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2:
            raise ShapeError(f"waypoints.points: expected at least 2 points of 3 coordinates, got shape {P.shape}")
        chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
        if np.any(np.diff(chord) <= 0):
            raise ValueRangeError("waypoints.points: consecutive points must differ")
        from scipy.interpolate import CubicSpline  # on first use: slow to import

        spline = CubicSpline(chord / chord[-1], P, bc_type="natural")
        # its knots and coefficients: a frozen path stays the same path (scipy >= 1.18 keeps them
        # one object further in, ``_delegate_to``: objects among its attributes are frozen too)
        freeze(spline, *(x for x in vars(spline).values() if hasattr(x, "__dict__") and not isinstance(x, type)))
        object.__setattr__(self, "_spline", spline)

    def position(self, s: Array) -> Array:
        return np.asarray(self._spline(np.clip(s, 0, 1)))

    def derivative(self, s: Array) -> Array:
        return np.asarray(self._spline(np.clip(s, 0, 1), 1))


@dataclass(frozen=True)
class Trajectory:
    """A path run over ``duration`` [s] with a time scaling; held outside [0, duration].

    Attributes:
        path: The geometric path.
        duration: Time to run it [s].
        scaling: "quintic" (s = 10 u^3 - 15 u^4 + 6 u^5, u = t / duration) or "linear".
        orientation: Target rotations along the path's parameter s (a pose task), or None.
    """

    path: HandPath
    duration: float
    scaling: Literal["quintic", "linear"] = "quintic"
    orientation: OrientationPath | Any = None
    """The hand's target rotation along the path (a pose task: anything with ``rotation(s)`` and
    ``rate(s)``, e.g. an OrientationPath or a JointOrientation), or None (a position task)."""

    def __post_init__(self) -> None:
        require_positive(self.duration, "duration")
        if self.scaling not in SCALINGS:
            raise UnknownNameError(f"scaling: unknown time scaling {self.scaling!r}; valid: {', '.join(SCALINGS)}")

    def _s(self, t: Any) -> tuple[Array, Array]:
        u = np.clip(np.asarray(t, dtype=float) / self.duration, 0.0, 1.0)
        inside = (np.asarray(t) > 0) & (np.asarray(t) < self.duration)
        if self.scaling == "linear":
            return u, np.where(inside, 1.0 / self.duration, 0.0)
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u**2 * (1 - u) ** 2 / self.duration
        return s, np.where(inside, ds, 0.0)

    def parameter(self, t: Any) -> tuple[Array, Array]:
        """The path parameter s(t) in [0, 1] and its rate ds/dt [1/s] (0 outside (0, duration))."""
        return self._s(t)

    def position(self, t: Any) -> Array:
        """r_d(t) [m], shape t.shape + (3,)."""
        return self.path.position(self._s(t)[0])

    def velocity(self, t: Any) -> Array:
        """dr_d/dt [m/s], shape t.shape + (3,)."""
        s, ds = self._s(t)
        return self.path.derivative(s) * ds[..., None]

    def state(self, t: Any) -> tuple[Array, Array]:
        """(r_d(t), dr_d/dt) [m, m/s]: :meth:`position` and :meth:`velocity` from one time scaling."""
        s, ds = self._s(t)
        return self.path.position(s), self.path.derivative(s) * ds[..., None]

    def rotation(self, t: Any) -> Array:
        """R_d(t), the target hand rotation, shape t.shape + (3, 3) (ValueError without an orientation)."""
        if self.orientation is None:
            raise ValueError("rotation: this trajectory has no orientation target (a position task)")
        return self.orientation.rotation(self._s(t)[0])

    def angular_velocity(self, t: Any) -> Array:
        """omega_d(t) [rad/s], world frame, shape t.shape + (3,) (ValueError without an orientation)."""
        if self.orientation is None:
            raise ValueError("angular_velocity: this trajectory has no orientation target (a position task)")
        s, ds = self._s(t)
        return self.orientation.rate(s) * ds[..., None]

    def preview(self, t: float, interval: float, count: int, window: float = np.inf) -> tuple[Array, NDArray[np.bool_]]:
        """Previewed targets r_d(t + i interval), i = 1..count, as the measurement block sees them.

        Returns (positions (count, 3), visible (count,)): a preview time beyond ``t + window``
        [s] is not visible and its position is that of the farthest visible time, t + window.
        """
        times, visible = self.preview_times(t, interval, count, window)
        return self.position(times), visible

    def preview_rotations(
        self, t: float, interval: float, count: int, window: float = np.inf
    ) -> tuple[Array, NDArray[np.bool_]]:
        """A pose task's previewed target rotations R_d at the times of :meth:`preview` (those
        beyond the window at t + window): (rotations (count, 3, 3), visible (count,))."""
        times, visible = self.preview_times(t, interval, count, window)
        return self.rotation(times), visible

    def preview_times(
        self, t: float, interval: float, count: int, window: float = np.inf
    ) -> tuple[Array, NDArray[np.bool_]]:
        """The times (count,) [s] the previews of :meth:`preview` are taken at, t + i interval
        clipped to t + window, and which of them are visible (count,)."""
        require_positive(interval, "interval")
        if int(count) != count or count < 1:
            raise ValueRangeError(f"count: expected a whole number >= 1 of preview times, got {count!r}")
        times = t + interval * np.arange(1, int(count) + 1)
        visible = times <= t + window + 1e-12
        return np.minimum(times, t + window), visible


def as_point(x: Any, name: str) -> tuple[float, float, float]:
    """A 3-vector [m] as a tuple of floats."""
    return tuple(as_vector(x, 3, name).tolist())
