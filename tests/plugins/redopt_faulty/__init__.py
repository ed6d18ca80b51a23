"""A test plug-in: a resolver that misbehaves on purpose, found through its entry point."""

from __future__ import annotations

import os
import time

import numpy as np

from redopt.resolver import Command, Resolver
from solvers.pinv import Pinv


class Faulty(Pinv):
    """Tracks like pinv for ``after`` steps, then fails in the chosen way.

    Args:
        mode: "ok", "raise", "nan", "shape", "hang" (sleeps in a step), "slow" (sleeps a little
            every step), "die" (kills its process).
        after: Number of good steps first.
        sleep: Seconds per step in "slow" mode.
    """

    name = "faulty"

    def __init__(self, mode: str = "ok", after: int = 3, sleep: float = 0.01) -> None:
        super().__init__()
        self.mode = mode
        self.after = after
        self.sleep = sleep

    def reset(self, scenario, rng):
        super().reset(scenario, rng)
        self.calls = 0

    def step(self, obs):
        self.calls += 1
        if self.mode == "slow":
            time.sleep(self.sleep)
        if self.mode in ("ok", "slow") or self.calls <= self.after:
            return super().step(obs)
        if self.mode == "raise":
            raise RuntimeError("injected failure")
        if self.mode == "nan":
            return Command(qdot=np.full(obs.robot.dof, np.nan))
        if self.mode == "shape":
            return Command(qdot=np.zeros(2))
        if self.mode == "hang":
            time.sleep(3600)
        if self.mode == "die":
            os._exit(3)
        raise ValueError(f"unknown mode {self.mode!r}")


class Noisy(Resolver):
    """Random joint jitter from the seeded generator (for determinism tests).

    Args:
        scale: Standard deviation of the joint velocity [rad/s].
    """

    name = "noisy"

    def __init__(self, scale: float = 0.05) -> None:
        self.scale = scale

    def step(self, obs):
        return Command(qdot=self.rng.normal(0.0, self.scale, obs.robot.dof))
