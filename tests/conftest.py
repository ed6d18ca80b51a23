"""Shared fixtures: robots, seeded random configurations, the pinv baseline runs of the shipped
scenarios (simulated once per session), and the undoing of runtime resolver registrations."""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.geometry import FCLDistances

DEG = np.pi / 180


PLUGINS = str(Path(__file__).parent / "plugins")

WATCHDOG = pytest.mark.xdist_group("watchdog")
"""For tests whose outcome hangs on a limit of a second or two (a watchdog's kill, a cooperative
time limit, a fresh worker that must start within one) or that keep a core busy until a watchdog
fires (a forked busy child): one pytest-xdist worker runs them one after another, so that no two of
them run side by side (the rest of the suite still runs beside each)."""


def pytest_configure(config: pytest.Config) -> None:
    """The MPC on CasADi's virtual machine by default here (the same numbers as compiled, without a
    compile of each test's NLP); tests of the compiled NLP ask for ``compile=True``."""
    os.environ.setdefault("REDOPT_MPC_COMPILE", "0")


@pytest.fixture
def faulty_plugin(monkeypatch, smoke_kernels):
    """Make the test plug-in (resolvers "faulty" and "noisy") visible here and in child processes
    (the smoke scene's kernels compiled first: see ``smoke_kernels``)."""
    monkeypatch.syspath_prepend(PLUGINS)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [PLUGINS, os.environ.get("PYTHONPATH")])))
    yield PLUGINS


@pytest.fixture(scope="session")
def smoke_kernels() -> None:
    """The compiled kernels ``pinv`` uses on benchmarks/smoke_scene.toml, built (or loaded from the
    cache) once per session: a case with a time limit of a few seconds must not spend them
    compiling on a cold cache and a busy machine (the watchdog killed such a warm-up)."""
    scene = redopt.load_scenario(str(Path(__file__).resolve().parent.parent / "benchmarks" / "smoke_scene.toml"))
    redopt.simulate(scene, redopt.registry.make("pinv"), max_periods=1)


@pytest.fixture(scope="session")
def pa10() -> redopt.Robot:
    return redopt.pa10()


@pytest.fixture(scope="session")
def straight() -> redopt.Scenario:
    """The paper's straight-path scene (a Scenario is frozen: one for the session)."""
    return redopt.load_scenario("straight")


@pytest.fixture(scope="session")
def cluttered() -> redopt.Scenario:
    """The shipped cluttered scene (frozen: one for the session)."""
    return redopt.load_scenario("cluttered")


@pytest.fixture(scope="session")
def planar3() -> redopt.Robot:
    return redopt.planar(3, [0.5, 0.4, 0.3])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


class _BaselineRuns(Mapping[str, redopt.Run]):
    """Scenario name -> the run of ``pinv`` on that shipped scenario (seed 0), simulated on first
    use; the arrays are read-only, since every test of the session shares them."""

    def __init__(self, resolver: str) -> None:
        self.resolver = resolver
        self._runs: dict[str, redopt.Run] = {}

    def __getitem__(self, scenario: str) -> redopt.Run:
        if scenario not in self._runs:
            run = redopt.simulate(redopt.load_scenario(scenario), registry.make(self.resolver), seed=0)
            for a in run.arrays.values():
                a.setflags(write=False)
            self._runs[scenario] = run
        return self._runs[scenario]

    def __iter__(self) -> Iterator[str]:
        from redopt.scenario import shipped_scenarios

        return iter(shipped_scenarios())

    def __len__(self) -> int:
        return len(list(iter(self)))


@pytest.fixture(scope="session")
def pinv_runs() -> Mapping[str, redopt.Run]:
    """``pinv_runs["straight"]``: the pinv baseline on a shipped scenario, simulated once per session."""
    return _BaselineRuns("pinv")


@pytest.fixture(autouse=True)
def _forget_runtime_registrations() -> Iterator[None]:
    """Resolvers a test registers at run time (``redopt.registry.register``) are gone after it, and
    a registration it replaced is back."""
    saved = registry.registered()
    yield
    for name, cls in registry.registered().items():
        if saved.get(name) is not cls:
            registry.unregister(name)
    for cls in saved.values():
        if cls.name not in registry.registered():
            registry.register(cls)


def free_scene(duration: float | None = None) -> redopt.Scenario:
    """The PA10 on the straight path (10 s) with no bodies at all; ``duration`` [s] shortens the run."""
    from redopt.scenario import scenario_from_dict

    data = {
        "name": "free",
        "q0_deg": [0, 30, 0, 60, 0, 45, 0],
        "path": {"type": "segment", "start": [0.55, -0.3, 0.35], "end": [0.55, 0.3, 0.35], "duration": 10.0},
    }
    if duration is not None:
        data["duration"] = duration
    return scenario_from_dict(data, "free")


def fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central finite-difference Jacobian of f: (dof,) -> (..., k), shape (..., k, dof)."""
    cols = []
    for j in range(q.size):
        e = np.zeros_like(q)
        e[j] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def fcl_distances(world: redopt.World, q: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Independent truth for the exact SDF distances: python-fcl's GJK distance of the link capsule
    and the body of each pair in ``pairs`` at q. Call it only on pairs that are apart: FCL's
    GJK/EPA may never return on deep penetrations (docs/reliability.md)."""
    return FCLDistances(world).distances(q, np.asarray(pairs)).distance[np.asarray(pairs, dtype=int)]


class Needy(redopt.Resolver):
    """A plug-in that needs a module nobody has (its refusal names the install command)."""

    name = "needy"
    requires = ("no_such_module_for_redopt",)
    install_hint = "pip install needy"

    def step(self, obs: redopt.Observation) -> redopt.Command:
        return redopt.Command(qdot=np.zeros(obs.q.shape))
