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


def _point_distance(body: Body, p: np.ndarray) -> np.ndarray:
    """Closed-form distance from points p (k, 3) outside an unrotated sphere, box or cylinder."""
    d = p - np.asarray(body.position)
    shape = body.shape
    if isinstance(shape, Sphere):
        return np.linalg.norm(d, axis=1) - shape.radius
    if isinstance(shape, Box):
        return np.linalg.norm(np.maximum(np.abs(d) - np.asarray(shape.size) / 2, 0.0), axis=1)
    radial = np.maximum(np.hypot(d[:, 0], d[:, 1]) - shape.radius, 0.0)
    return np.hypot(radial, np.maximum(np.abs(d[:, 2]) - shape.height / 2, 0.0))


def _sampled_distances(q: np.ndarray) -> np.ndarray:
    """Each pair's capsule-body distance at q from 20,001 points on the capsule's axis (the point
    distance is convex along the axis, so the sampled minimum is within 2e-5 m above the truth)."""
    ends = ROBOT.link_ends(ROBOT.fk(q))
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    out = np.empty(len(WORLD.pairs))
    for k, (li, bi) in enumerate(WORLD.pairs):
        a, b = ends[li]
        out[k] = _point_distance(WORLD.bodies[bi], a + s * (b - a)).min() - ROBOT.links[li].radius
    return out


@settings(max_examples=40, deadline=None)
@given(unit)
def test_exact_distances_agree_with_closed_forms_and_fcl_bounds_them(u):
    q = _q(u)
    D = WORLD.distances(q)
    sdf = WORLD.distances_batch(q[None], method="analytic")[0]
    np.testing.assert_allclose(D.distance, sdf, atol=1e-12)
    clear = D.distance > 1e-3
    fcl = fcl_distances(WORLD, q, np.flatnonzero(clear))  # FCL only where it terminates
    # FCL's GJK points lie on the shapes: it never reports less than the exact distance. It may
    # report more: by up to 3.9 mm in rare placements (1 of about 4,000 pairs), so it bounds the
    # SDF from above, and the closed forms below check it from both sides.
    assert np.all(sdf[clear] <= fcl + 1e-9)
    np.testing.assert_allclose(sdf[clear], _sampled_distances(q)[clear], atol=2e-5)
    # the witness points are the reported distance apart, and AMSIP lies in [0, AMSI]
    gap = np.linalg.norm(D.on_body - D.on_link, axis=1)
    np.testing.assert_allclose(gap[clear], D.distance[clear], atol=1e-5)
    a = redopt.amsip(ROBOT, q, WORLD)
    assert 0 <= a <= redopt.amsi(ROBOT, q) + 1e-15
