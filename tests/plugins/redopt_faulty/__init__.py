"""A test plug-in: a resolver that misbehaves on purpose, found through its entry point.

With ``REDOPT_FAULT_FILE`` set, a "hang", "native" or "slow" resolver writes its process id to
that file when its fault begins (the hang is entered, the first slow step starts), so that a test
can wait for that moment instead of sleeping.
"""

from __future__ import annotations

import ctypes
import os
import sys
import time

import numpy as np

from redopt.resolver import Command, Resolver, setting
from solvers.pinv import Pinv

MODES = ("ok", "raise", "nan", "shape", "hang", "slow", "die", "exit", "interrupt", "fork", "native", "mutate", "print")
MODES += ("ragged", "init", "environ", "rlimit", "probe")


def _announce() -> None:
    """Write this process's id to $REDOPT_FAULT_FILE (if set): the fault has begun."""
    path = os.environ.get("REDOPT_FAULT_FILE")
    if path:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            f.write(str(os.getpid()))
        os.replace(tmp, path)  # whole or absent, never half written


class Faulty(Pinv):
    """Tracks like pinv for ``after`` steps, then fails in the chosen way (``mode``)."""

    name = "faulty"

    mode: str = setting(
        '"ok", "raise", "nan", "shape", "hang" (sleeps in a step), "slow" (sleeps a little every step), '
        '"die" (kills its process), "exit" (sys.exit(0) in a step), "interrupt" (raises KeyboardInterrupt), '
        '"fork" (forks a busy child, then hangs), "native" (blocks in C: libc sleep, no return to Python), '
        '"mutate" (writes into the scenario it was given), "print" (prints to stdout from Python and from C '
        'every step), "ragged" (logs info of a changing shape), "init" (raises when built), "environ" (sets '
        'REDOPT_FAULT_LEFT, changes directory to / and its umask), "rlimit" (lowers the hard limit of open '
        'files), "probe" (logs what those left: info left, nofile_hard, cwd_changed, umask)',
        default="ok",
        choices=MODES,
    )
    after: int = setting("Number of good steps first", default=3, low=0, high=10**6)
    sleep: float = setting('Time per step in "slow" mode', default=0.01, unit="s", low=0.0, high=3600.0)

    def check_settings(self):
        super().check_settings()
        if self.mode == "init":
            raise RuntimeError("injected failure in __init__")

    def reset(self, scenario, rng):
        super().reset(scenario, rng)
        self.calls = 0

    def step(self, obs):
        self.calls += 1
        if self.mode == "slow":
            if self.calls == 1:
                _announce()
            time.sleep(self.sleep)
        if self.mode == "print":
            print("noise from a plug-in")
            ctypes.CDLL(None).puts(b"noise from C")
        if self.mode == "probe":
            import resource

            cmd = super().step(obs)
            umask = os.umask(0o022)
            os.umask(umask)
            info = {
                "left": float("REDOPT_FAULT_LEFT" in os.environ),
                "nofile_hard": float(resource.getrlimit(resource.RLIMIT_NOFILE)[1]),
                "cwd_changed": float(os.getcwd() == "/"),
                "umask": float(umask),
            }
            return Command(law=cmd.law, info=info)
        if self.mode in ("environ", "rlimit") and self.calls == self.after + 1:
            if self.mode == "environ":
                os.environ["REDOPT_FAULT_LEFT"] = "1"
                os.chdir("/")
                os.umask(0o077)
            else:
                import resource

                soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
                low = min(soft, 256) if soft != resource.RLIM_INFINITY else 256
                resource.setrlimit(resource.RLIMIT_NOFILE, (low, low))
        if self.mode in ("environ", "rlimit"):
            return super().step(obs)
        if self.mode == "ragged":  # info of one shape for `after` steps, then another
            cmd = super().step(obs)
            return Command(law=cmd.law, info={"x": np.zeros(1 if self.calls <= self.after else 2)})
        if self.mode in ("ok", "slow", "print") or self.calls <= self.after:
            return super().step(obs)
        if self.mode == "raise":
            raise RuntimeError("injected failure")
        if self.mode == "nan":
            return Command(qdot=np.full(obs.robot.dof, np.nan))
        if self.mode == "shape":
            return Command(qdot=np.zeros(2))
        if self.mode == "hang":
            _announce()
            time.sleep(3600)
        if self.mode == "die":
            os._exit(3)
        if self.mode == "exit":
            sys.exit(0)
        if self.mode == "interrupt":
            raise KeyboardInterrupt
        if self.mode == "fork":  # a busy child that would outlive its worker, then a hang
            child = os.fork()
            if child == 0:
                while True:
                    pass
            with open(os.environ["REDOPT_FORK_PIDFILE"], "w") as f:
                f.write(str(child))
            time.sleep(3600)
        if self.mode == "native":
            _announce()
            ctypes.CDLL(None).sleep(3600)
        if self.mode == "mutate":  # the arrays are read-only: this raises (else the next case would see it)
            self.scenario.robot.lower[0] = 5.0
            self.scenario.q0[:] = 0.0
            return super().step(obs)
        raise ValueError(f"unknown mode {self.mode!r}")


class Noisy(Resolver):
    """Random joint jitter from the seeded generator (for determinism tests)."""

    name = "noisy"

    scale: float = setting("Standard deviation of the joint velocity", default=0.05, unit="rad/s", low=0.0)

    def step(self, obs):
        return Command(qdot=self.rng.normal(0.0, self.scale, obs.robot.dof))
