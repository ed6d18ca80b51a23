"""Property-based tests (hypothesis) of the kinematics, the manipulability measures and the world
distances, on configurations hypothesis draws within the PA10's limits."""

from __future__ import annotations

import numpy as np
from conftest import fcl_distances
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import redopt
from redopt.geometry import Body, Box, Cylinder, Sphere, World
from redopt.manipulability import DAMPING_EPS, nullspace_projector

ROBOT = redopt.pa10()
unit = arrays(np.float64, 7, elements=st.floats(0.0, 1.0, allow_nan=False))


def _q(u: np.ndarray) -> np.ndarray:
    return ROBOT.lower + u * (ROBOT.upper - ROBOT.lower)


@settings(max_examples=60, deadline=None)
@given(unit)
def test_jacobian_is_the_derivative_of_the_hand_position(u):
    q = _q(u)
    J = ROBOT.hand_jacobian(q)
    h = 1e-6
    fd = np.stack([(ROBOT.hand_position(q + h * e) - ROBOT.hand_position(q - h * e)) / (2 * h) for e in np.eye(7)], 1)
    np.testing.assert_allclose(J, fd, atol=1e-7)


@settings(max_examples=60, deadline=None)
@given(unit, st.floats(-np.pi, np.pi))
def test_rotation_about_the_base_axis(u, angle):
    """q1 rotates the whole arm about z: positions rotate, omega and AMSI do not change."""
    q = _q(u)
    q2 = q.copy()
    q2[0] = np.clip(q[0] + angle, ROBOT.lower[0], ROBOT.upper[0])
    d = q2[0] - q[0]
    Rz = np.array([[np.cos(d), -np.sin(d), 0], [np.sin(d), np.cos(d), 0], [0, 0, 1]])
    np.testing.assert_allclose(ROBOT.hand_position(q2), Rz @ ROBOT.hand_position(q), atol=1e-12)
    np.testing.assert_allclose(redopt.omega(ROBOT, q2), redopt.omega(ROBOT, q), rtol=1e-9, atol=1e-15)
    # a volume that vanishes is sqrt(e_r) of a rounding error: about 1e-9 instead of 0 (found by hypothesis)
    np.testing.assert_allclose(redopt.amsi(ROBOT, q2), redopt.amsi(ROBOT, q), rtol=1e-8, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(unit)
def test_manipulability_measures_are_bounded(u):
    q = _q(u)
    w = redopt.avoidance_volumes(ROBOT, q)
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    assert 0 <= redopt.omega(ROBOT, q) <= 0.45  # product of three singular values of a <= 1 m arm
    assert redopt.amsi(ROBOT, q) <= 0.1
    # each volume is bounded by the product of the point's own two largest singular values (up to
    # 1e-8 absolute: a vanishing volume is the square root of a rounding error, about 1e-9)
    s = np.linalg.svd(ROBOT.point_jacobians(q), compute_uv=False)
    assert np.all(w <= s[:, 0] * s[:, 1] * (1 + 1e-9) + 1e-8)


@settings(max_examples=60, deadline=None)
@given(unit)
def test_projector_away_from_singularities(u):
    q = _q(u)
    J = ROBOT.hand_jacobian(q)
    N = nullspace_projector(J)
    if np.linalg.svd(J, compute_uv=False)[-1] > DAMPING_EPS:
        np.testing.assert_allclose(N @ N, N, atol=1e-10)
        np.testing.assert_allclose(J @ N, 0, atol=1e-10)
    assert np.all(np.isfinite(N)) and np.linalg.norm(N, 2) <= 1 + 1e-9


WORLD = World(
    ROBOT,
    (
        Body("ball", Sphere(0.08), (0.5, 0.3, 0.6)),
        Body("crate", Box((0.3, 0.2, 0.25)), (0.45, -0.35, 0.2)),
        Body("pole", Cylinder(0.05, 1.0), (-0.4, 0.2, 0.5)),
    ),
)


@settings(max_examples=40, deadline=None)
@given(unit)
def test_exact_distances_agree_with_fcl_and_bound_it(u):
    q = _q(u)
    D = WORLD.distances(q)
    sdf = WORLD.distances_batch(q[None], method="analytic")[0]
    np.testing.assert_allclose(D.distance, sdf, atol=1e-12)
    clear = D.distance > 1e-3
    fcl = fcl_distances(WORLD, q, np.flatnonzero(clear))  # FCL only where it terminates
    # FCL's GJK points lie on the shapes: it never reports less than the exact distance
    assert np.all(sdf[clear] <= fcl + 1e-9)
    np.testing.assert_allclose(sdf[clear], fcl, atol=1e-3)
    # the witness points are the reported distance apart, and AMSIP lies in [0, AMSI]
    gap = np.linalg.norm(D.on_body - D.on_link, axis=1)
    np.testing.assert_allclose(gap[clear], D.distance[clear], atol=1e-5)
    a = redopt.amsip(ROBOT, q, WORLD)
    assert 0 <= a <= redopt.amsi(ROBOT, q) + 1e-15
