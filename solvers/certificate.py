"""The ``certificate`` baseline: replays the joint path of a scenario whose hand path is one
(``[path] type = "joints"``, e.g. a MotionBenchMaker problem's certified plan, docs/problems.md).

The law is q_dot = q_dot_c(t) + K (q_c(t) - q): the certificate's velocity plus a joint feedback
to it, so the run follows the certified configurations (clear by the certificate's margin at every
time) and the hand its path, up to the integration's error. It shows what a problem asks: a
resolver that collides where the certificate passes failed, not the scene."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redopt.errors import ConfigError
from redopt.joint_path import JointPath
from redopt.resolver import Command, Observation, Resolver, setting
from redopt.scenario import Scenario

__all__ = ["Certificate"]

Array = NDArray[np.float64]


class Certificate(Resolver):
    """Replays the scenario's joint path (a ``joints`` hand path) with joint feedback."""

    name = "certificate"
    stochastic = False
    in_default_suite = False  # it replays a joint path: the shipped scenes have none

    gain: float = setting("Joint feedback gain K", default=10.0, unit="1/s", low=0.0, high=1e3)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        path = scenario.trajectory.path
        if not isinstance(path, JointPath):
            raise ConfigError(
                f"certificate: scenario {scenario.name!r} has a {type(path).__name__} hand path; the certificate "
                'baseline replays a joint path ([path] type = "joints", e.g. a MotionBenchMaker problem)'
            )
        self._path = path
        self._trajectory = scenario.trajectory

    def _law(self, t: float, q: Array) -> Array:
        s, ds = self._trajectory.parameter(t)
        target = self._path.configuration(s)
        return self._path.configuration_derivative(s) * ds + self.gain * (target - q)

    def step(self, obs: Observation) -> Command:
        return Command(law=self._law)
