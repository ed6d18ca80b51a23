"""omega, pseudo-inverse, null-space projector, avoidance volumes and AMSI against independent truth."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEG

import redopt
from redopt.manipulability import DAMPING_EPS, damped_pinv, elementary_symmetric, nullspace_projector

# docs/method.md section 3: q [deg], omega, w_elbow, w_wrist, AMSI
SANITY = [
    ((0, 30, 0, 60, 0, 45, 0), 0.2023, 5.778e-3, 3.155e-3, 8.93e-3),
    ((45, 30, 0, 60, 0, 45, 0), 0.2023, 5.778e-3, 3.155e-3, 8.93e-3),
    ((0, 45, 30, 90, -30, 45, 0), 0.1948, 9.288e-3, 3.803e-3, 1.309e-2),
]


@pytest.mark.parametrize("q_deg, om, w_el, w_wr, total", SANITY)
def test_sanity_values(pa10, q_deg, om, w_el, w_wr, total):
    q = np.array(q_deg) * DEG
    w = redopt.avoidance_volumes(pa10, q)
    # agreement to the 4 significant digits the table gives (half a unit in the 4th digit)
    np.testing.assert_allclose(redopt.omega(pa10, q), om, rtol=5e-4)
    np.testing.assert_allclose(w, [w_el, w_wr], rtol=5e-4)
    np.testing.assert_allclose(redopt.amsi(pa10, q), total, rtol=5e-4)


def test_omega_equals_product_of_singular_values(pa10, rng):
    Q = pa10.random_configurations(rng, 20)
    s = np.linalg.svd(pa10.hand_jacobian(Q), compute_uv=False)
    np.testing.assert_allclose(redopt.omega(pa10, Q), np.prod(s, axis=-1), rtol=1e-10)


def _nonsingular(robot, rng, count):
    Q = robot.random_configurations(rng, 4 * count)
    s = np.linalg.svd(robot.hand_jacobian(Q)[..., robot.task_rows, :], compute_uv=False)[..., -1]
    return Q[s > 2 * DAMPING_EPS][:count]


def test_projector_properties(pa10, rng):
    for q in _nonsingular(pa10, rng, 10):
        J = pa10.hand_jacobian(q)
        N = nullspace_projector(J)
        np.testing.assert_allclose(N @ N, N, atol=1e-12)
        np.testing.assert_allclose(N, N.T, atol=1e-12)
        np.testing.assert_allclose(J @ N, 0, atol=1e-12)
        np.testing.assert_allclose(damped_pinv(J), np.linalg.pinv(J), atol=1e-12)
        np.testing.assert_allclose(np.trace(N), 4, atol=1e-10)


def test_damping_bounds_the_inverse_at_a_singularity(pa10):
    J = pa10.hand_jacobian(np.zeros(7))  # stretched arm: rank 2
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12
    Jp = damped_pinv(J)
    assert np.all(np.isfinite(Jp)) and np.linalg.norm(Jp, 2) < 1e3
    assert np.all(np.isfinite(redopt.amsi(pa10, np.zeros(7))))


def test_volumes_equal_svd_products(pa10, rng):
    Q = _nonsingular(pa10, rng, 20)
    s = np.linalg.svd(redopt.avoidance_matrices(pa10, Q), compute_uv=False)  # (S, P, 3)
    np.testing.assert_allclose(redopt.avoidance_volumes(pa10, Q), s[..., 0] * s[..., 1], rtol=1e-8)
    np.testing.assert_allclose(redopt.avoidance_volumes(pa10, Q, "nonzero_sv"), s[..., 0] * s[..., 1], rtol=1e-6)
    assert np.all(redopt.avoidance_volumes(pa10, Q, "full_m") < 1e-12)  # partial ellipsoids


def test_elementary_symmetric_closed_forms(rng):
    B = rng.normal(size=(5, 3, 3))
    A = B @ np.swapaxes(B, -1, -2)
    lam = np.linalg.eigvalsh(A)
    for r, expected in enumerate(
        [
            np.ones(5),
            lam.sum(-1),
            lam[:, 0] * lam[:, 1] + lam[:, 0] * lam[:, 2] + lam[:, 1] * lam[:, 2],
            lam.prod(-1),
        ]
    ):
        np.testing.assert_allclose(elementary_symmetric(A, np.full(5, r)), expected, rtol=1e-10)


def test_amsi_does_not_depend_on_q1(pa10, rng):
    Q = pa10.random_configurations(rng, 20)
    Q2 = Q.copy()
    Q2[:, 0] = rng.uniform(pa10.lower[0], pa10.upper[0], 20)
    np.testing.assert_allclose(redopt.amsi(pa10, Q2), redopt.amsi(pa10, Q), rtol=1e-9)
    np.testing.assert_allclose(redopt.omega(pa10, Q2), redopt.omega(pa10, Q), rtol=1e-9)


def test_amsi_distribution(pa10, rng):
    a = redopt.amsi(pa10, pa10.random_configurations(rng, 4000))
    assert 0.011 < np.median(a) < 0.017  # docs/method.md section 3: median near 0.014
    assert np.mean(a > 0.05) < 0.01  # "rarely exceeds 0.05"


def test_avoidance_matrices_annihilate_task_motion(pa10, rng):
    # 1M_i applied to a task-space motion J^+ r_dot is zero: the avoidance velocity ignores the hand task
    for q in _nonsingular(pa10, rng, 5):
        M = redopt.avoidance_matrices(pa10, q)
        J = pa10.hand_jacobian(q)
        np.testing.assert_allclose(M @ np.linalg.pinv(J), 0, atol=1e-12)


def test_planar_volumes(planar3, rng):
    Q = _nonsingular(planar3, rng, 10)
    s = np.linalg.svd(redopt.avoidance_matrices(planar3, Q), compute_uv=False)
    np.testing.assert_allclose(redopt.avoidance_volumes(planar3, Q), s[..., 0], rtol=1e-8)


def test_batched_equals_single(pa10, rng):
    Q = pa10.random_configurations(rng, 6)
    batch = redopt.amsi(pa10, Q)
    np.testing.assert_allclose([redopt.amsi(pa10, q) for q in Q], batch, rtol=0, atol=1e-15)


def test_unknown_mode(pa10):
    with pytest.raises(redopt.UnknownNameError, match="valid modes: structural, nonzero_sv, full_m"):
        redopt.amsi(pa10, np.zeros(7), mode="volume")
