"""Shared fixtures: robots and seeded random configurations."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.geometry import FCLDistances

DEG = np.pi / 180


PLUGINS = str(Path(__file__).parent / "plugins")


@pytest.fixture
def faulty_plugin(monkeypatch):
    """Make the test plug-in (resolvers "faulty" and "noisy") visible here and in child processes."""
    monkeypatch.syspath_prepend(PLUGINS)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [PLUGINS, os.environ.get("PYTHONPATH")])))
    yield PLUGINS


@pytest.fixture(scope="session")
def pa10() -> redopt.Robot:
    return redopt.pa10()


@pytest.fixture(scope="session")
def planar3() -> redopt.Robot:
    return redopt.planar(3, [0.5, 0.4, 0.3])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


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
