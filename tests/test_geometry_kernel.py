"""The compiled geometry kernel against independent truth: the numpy SDF distances, FCL, finite
differences of the distances, the numpy kinematics; compiled code against CasADi's VM."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import fcl_distances

import redopt
from redopt import compiled
from redopt.geometry import Body, Capsule, GeometryKernel, World, hand_kernel

# one pytest-xdist worker runs this module: the module's `kernel` (a long compile on a cold cache) is built once
pytestmark = pytest.mark.xdist_group("test_geometry_kernel")


@pytest.fixture(scope="module")
def world() -> World:
    """`cluttered` (box, cylinders, sphere) plus a tilted capsule: every shape kind."""
    base = redopt.load_scenario("cluttered").world
    rod = Body.from_rpy("rod", Capsule(0.03, 0.3), (0.1, 0.45, 0.6), (30, 0, 10))
    return World(base.robot, (*base.bodies, rod))


@pytest.fixture(scope="module")
def kernel(world: World) -> GeometryKernel:
    return GeometryKernel(world)


needs_compiler = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (or REDOPT_COMPILE=0)")


def _samples(world: World, count: int = 40) -> np.ndarray:
    return world.robot.random_configurations(np.random.default_rng(7), count)


def test_distances_are_the_numpy_sdf_distances_and_agree_with_fcl(world, kernel):
    for q in _samples(world):
        g = kernel(q)
        np.testing.assert_allclose(g.distance, world.distances_batch(q[None], method="analytic")[0], atol=1e-12)
        D = world.distances(q)
        np.testing.assert_allclose(g.distance, D.distance, atol=1e-12)
        apart = np.flatnonzero(D.distance > 1e-3)  # FCL only where it terminates (no penetration)
        # FCL's GJK: up to 1.3e-4 m off on the capsule-capsule pair, where dense sampling of both
        # axes agrees with the SDF distance to 1e-10 m
        np.testing.assert_allclose(g.distance[apart], fcl_distances(world, q, apart), atol=2e-4)
        clear = D.distance > 0.01  # away from contact the witness geometry is well defined
        ends = g.ends[world.pairs.link]
        axis = ends[:, 0] + g.axis_s[:, None] * (ends[:, 1] - ends[:, 0])
        assert np.all(np.linalg.norm(g.normal - D.normal, axis=1)[clear] < 0.05)
        assert np.all(np.linalg.norm(axis - D.on_axis, axis=1)[clear] < 5e-3)


def test_end_spheres_match_point_distances(world, kernel):
    radius = np.array([world.robot.links[li].radius for li, _ in world.pairs])
    for q in _samples(world, 10):
        g = kernel(q)
        for e in (0, 1):
            pts = g.ends[world.pairs.link, e]
            d, n = world.point_distances(pts, world.pairs.body)
            np.testing.assert_allclose(g.end_distance[:, e], d - radius, atol=1e-12)
            np.testing.assert_allclose(g.end_normal[:, e], n, atol=1e-6)


def test_distance_gradients_match_finite_differences(world, kernel):
    step = 1e-6
    n = world.robot.dof
    checked = 0
    for q in _samples(world, 15):
        grad = kernel(q).distance_gradient.copy()
        E = np.eye(n) * step
        plus = world.distances_batch(q + E, method="analytic")
        minus = world.distances_batch(q - E, method="analytic")
        fd = ((plus - minus) / (2 * step)).T  # (K, n)
        base = world.distances_batch(q[None], method="analytic")[0]
        smooth = np.all(np.abs(plus + minus - 2 * base) < 1e-8, axis=0)  # no kink within the step
        np.testing.assert_allclose(grad[smooth], fd[smooth], atol=2e-4)
        checked += int(smooth.sum())
    assert checked > 100


def test_kinematics_match_numpy(world, kernel):
    robot = world.robot
    for q in _samples(world, 5):
        g = kernel(q)
        np.testing.assert_allclose(g.hand, robot.hand_position(q), atol=1e-12)
        np.testing.assert_allclose(g.jacobian, robot.hand_jacobian(q), atol=1e-12)
        hand, J = hand_kernel(robot)(q)
        np.testing.assert_allclose(hand, robot.hand_position(q), atol=1e-12)
        np.testing.assert_allclose(J, robot.hand_jacobian(q), atol=1e-12)


def test_batch_equals_single(world, kernel):
    Q = _samples(world, 6)
    batch = GeometryKernel(world, batch=6)(Q)
    for i, q in enumerate(Q):
        g = kernel(q)
        for name in ("distance", "normal", "distance_gradient", "end_distance_gradient", "jacobian"):
            np.testing.assert_allclose(getattr(batch, name)[i], getattr(g, name), atol=1e-12)


@needs_compiler
def test_compiled_equals_the_virtual_machine(world, kernel):
    vm = GeometryKernel(world, compile=False)
    assert kernel.compiled and not vm.compiled
    for q in _samples(world, 5):
        a, b = kernel(q), vm(q)
        for name in ("distance", "normal", "distance_gradient", "end_distance"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12)


def test_no_compiler_warns_and_runs_the_vm(monkeypatch, tmp_path):
    monkeypatch.delenv("REDOPT_COMPILE", raising=False)
    monkeypatch.setenv("REDOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a compiler that always fails
    x = ca.SX.sym("x", 2)
    f = ca.Function("twice", [x], [2 * x])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fast = compiled.fast(f)
    assert not fast.compiled and any("not compiled" in str(w.message) for w in caught)
    np.testing.assert_array_equal(fast([1.0, 2.0])[0], [2.0, 4.0])
    monkeypatch.setenv("REDOPT_COMPILE", "0")
    assert compiled.compile_library("int x;", "nothing") is None


@needs_compiler
def test_compiled_functions_are_cached(monkeypatch, tmp_path):
    monkeypatch.setenv("REDOPT_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)
    f = ca.Function("norm_sq", [x], [ca.sumsqr(x)])
    first = compiled.fast(f)
    libraries = sorted(tmp_path.rglob("*.so"))
    second = compiled.fast(f)
    assert first.compiled and second.compiled and len(libraries) == 1
    assert sorted(tmp_path.rglob("*.so")) == libraries
    assert second(np.array([1.0, 2.0, 2.0]))[0][0] == 9.0


@needs_compiler
def test_an_unwritable_cache_falls_back_to_the_vm(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.delenv("REDOPT_COMPILE", raising=False)
    monkeypatch.setenv("REDOPT_CACHE", str(blocker))  # the cache would have to live inside a file
    x = ca.SX.sym("x", 2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fast = compiled.fast(ca.Function("thrice", [x], [3 * x]))
    assert not fast.compiled and any("not compiled" in str(w.message) for w in caught)
    np.testing.assert_array_equal(fast([1.0, 2.0])[0], [3.0, 6.0])
