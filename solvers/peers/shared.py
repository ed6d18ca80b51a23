"""What the peer resolvers share: their settings, the mapping of our hand task onto a library's
frame task, and the bookkeeping of a step (docs/resolvers.md, "Peers").

Our resolved-rate law asks for the task velocity v = dr_d + Kp (r_d - r) (and omega_d + Kp e_R for a
pose task). A frame task of pink or mink asks for the displacement alpha e over one step dt, e the
error to its target pose (pink's and mink's ``Task``: J dq = -alpha e, in their sign convention).
With alpha = Kp h, target position r_d + dr_d / Kp and, for a pose task, the target rotation
Exp(omega_d / Kp) R_d, alpha e / h is our v to first order in the error (:func:`frame_target`). For a
position task the target rotation is the hand's own, so that the frame error's position part is
the position error (the SE(3) logarithm turns it by the rotation error otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from redopt.errors import ConfigError
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import KP_SETTING, Command, Observation, Resolver, setting
from redopt.robot import TASK_ROWS, Robot
from redopt.scenario import Scenario
from redopt.settings import require_less
from solvers.qp import QP, installed_backends

__all__ = ["Peer", "QPPeer", "FrameTarget", "frame_target", "task_kind", "PEERS_INSTALL", "QP_DEFAULTS"]

Array = NDArray[np.float64]

PEERS_INSTALL = 'pip install "redopt[peers]"'
"""The command that installs every peer's library."""

QP_DEFAULTS: dict[str, Any] = {p.name: p.default for p in QP.parameters().values()}
"""Our ``qp`` resolver's setting defaults (the peers take its distances and gains)."""


def task_kind(robot: Robot) -> str:
    """The robot's task as a frame task, "position" or "pose"; ConfigError for other task rows."""
    for kind, rows in TASK_ROWS.items():
        if robot.task_rows == rows:
            return kind
    raise ConfigError(
        f"the peers track a position task (rows 0, 1, 2) or a pose task (rows 0..5); {robot.name} has task rows "
        f"{robot.task_rows}"
    )


@dataclass(frozen=True)
class FrameTarget:
    """A frame task's target and gain that reproduce our task velocity over one step (see the module doc).

    Attributes:
        position: r_d + dr_d / Kp [m], (3,).
        rotation: Exp(omega_d / Kp) R_d for a pose task, the hand's rotation for a position task, (3, 3).
        gain: alpha = Kp h, the task gain (dimensionless, in (0, 1]).
    """

    position: Array
    rotation: Array
    gain: float


def frame_target(obs: Observation, kp: float, hand_rotation: Array) -> FrameTarget:
    """The frame target of the period of ``obs`` for hand gain ``kp`` [1/s] (> 0, Kp h <= 1);
    ``hand_rotation``: the hand's rotation at obs.q (the position task's target rotation)."""
    position = obs.target + obs.target_velocity / kp
    if obs.target_rotation is None or obs.target_angular_velocity is None:
        rotation = np.array(hand_rotation, dtype=float)
    else:
        rotation = Rotation.from_rotvec(obs.target_angular_velocity / kp).as_matrix() @ obs.target_rotation
    return FrameTarget(position, rotation, kp * obs.h)


class Peer(Resolver):
    """Base of the peers: another library's differential IK behind our interface. Subclasses set
    ``requires`` and implement :meth:`solve`; ``step`` holds its q_dot over the period."""

    stochastic = False
    in_default_suite = False
    install_hint = PEERS_INSTALL

    kp: float | None = KP_SETTING

    def check_scenario(self, scenario: Scenario) -> None:
        kp = self.kp if self.kp is not None else scenario.kp
        if not 0 < kp * scenario.h <= 1:
            raise ConfigError(
                f"{self.name}: the frame task gain Kp h = {kp:g} x {scenario.h:g} must lie in (0, 1] "
                "(Kp > 0; a gain above 1 overshoots in one step)"
            )

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        type(self).check_requirements()
        super().reset(scenario, rng)
        self._kp = self.hand_gain
        self._task = task_kind(scenario.robot)
        self.check_scenario(scenario)
        self._fallbacks = 0

    def solve(self, obs: Observation) -> tuple[Array | None, int]:
        """The library's q_dot [rad/s] at ``obs`` (None when it reports no solution; ``step`` then falls
        back to the pseudo-inverse step, counted in ``info["peer_fallback"]``) and the number of
        active collision rows."""
        raise NotImplementedError

    def step(self, obs: Observation) -> Command:
        qdot, active = self.solve(obs)
        fallback = qdot is None or not np.all(np.isfinite(qdot))
        if fallback:
            self._fallbacks += 1
            qdot = ResolvedRateLaw(obs, self._kp)(obs.t, obs.q)
        vmax = self.robot.velocity_limit
        info = {
            "peer_fallback": int(fallback),
            "peer_fallbacks_total": self._fallbacks,
            "peer_active_collisions": active,
        }
        return Command(qdot=np.clip(np.asarray(qdot, dtype=float), -vmax, vmax), info=info)


class QPPeer(Peer):
    """A peer whose library builds a QP (pink, mink): the backend, the damping and collision rows
    with our ``qp``'s distances and gain."""

    backend: str = setting(
        "qpsolvers backend of the library's QP (our qp's default: daqp)",
        default=QP_DEFAULTS["backend"],
        choices=installed_backends,
    )
    damping: float = setting(
        "Tikhonov weight on |dq|^2 beside the task's |J dq + alpha e|^2; our qp's velocity_weight / slack_weight",
        default=QP_DEFAULTS["velocity_weight"] / QP_DEFAULTS["slack_weight"],
        low=0.0,
        high=1e6,
        low_open=True,
    )
    collisions: bool = setting("Whether to add the collision rows", default=True)
    influence_distance: float = setting(
        "d_i: pairs closer than this get a collision row (our qp's)",
        default=QP_DEFAULTS["influence_distance"],
        unit="m",
        low=0.0,
        high=10.0,
        low_open=True,
    )
    safety_distance: float = setting(
        "d_s: the distance the rows keep (our qp's)",
        default=QP_DEFAULTS["safety_distance"],
        unit="m",
        low=0.0,
        high=10.0,
    )
    collision_gain: float = setting(
        "xi: approach speed allowed at d_i (our qp's), mapped onto the library's gain",
        default=QP_DEFAULTS["collision_gain"],
        unit="m/s",
        low=0.0,
        high=100.0,
        low_open=True,
    )

    def check_settings(self) -> None:
        super().check_settings()
        require_less(self, "safety_distance", "influence_distance")

    @property
    def uses_collisions(self) -> bool:
        """Whether the collision rows are on and the scene has pairs (after ``reset``)."""
        return bool(self.collisions and len(self.scenario.world.pairs))
