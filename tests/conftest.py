"""Shared fixtures: robots and seeded random configurations."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import redopt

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
    import fcl

    T = world.robot.fk(q)
    out = np.empty(len(pairs))
    request = fcl.DistanceRequest(enable_nearest_points=True)
    for i, k in enumerate(pairs):
        li, bi = world.pairs[int(k)]
        link, body = world.robot.links[li], world.bodies[bi]
        p0, p1 = T[link.start, :3, 3], T[link.end, :3, 3]
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        capsule = fcl.CollisionObject(fcl.Capsule(max(link.radius, 1e-9), length), fcl.Transform(R, (p0 + p1) / 2))
        shape = fcl.CollisionObject(
            body.shape.geometry(), fcl.Transform(np.asarray(body.rotation), np.asarray(body.position))
        )
        out[i] = fcl.distance(capsule, shape, request, fcl.DistanceResult())
    return out
