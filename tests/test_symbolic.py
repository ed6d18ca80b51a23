"""The CasADi twin equals the numpy kinematics and AMSI."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import redopt
import redopt.symbolic as sym


@pytest.fixture(scope="module")
def pa10_functions(pa10):
    q = ca.SX.sym("q", 7)
    return ca.Function(
        "kin",
        [q],
        [
            sym.hand_position(pa10, q),
            sym.hand_jacobian(pa10, q),
            ca.horzcat(*sym.point_positions(pa10, q)),
            ca.vertcat(*sym.point_jacobians(pa10, q)),
            sym.amsi(pa10, q),
            sym.omega(pa10, q),
        ],
    )


def test_casadi_matches_numpy(pa10, pa10_functions, rng):
    for q in pa10.random_configurations(rng, 10):
        p, J, P, JP, a, w = (np.array(x) for x in pa10_functions(q))
        np.testing.assert_allclose(p[:, 0], pa10.hand_position(q), atol=1e-12)
        np.testing.assert_allclose(J, pa10.hand_jacobian(q), atol=1e-12)
        np.testing.assert_allclose(P.T, pa10.point_positions(q), atol=1e-12)
        np.testing.assert_allclose(JP.reshape(2, 3, 7), pa10.point_jacobians(q), atol=1e-12)
        np.testing.assert_allclose(w.item(), redopt.omega(pa10, q), rtol=1e-10)
        if np.linalg.svd(pa10.hand_jacobian(q), compute_uv=False)[-1] > 0.05:
            np.testing.assert_allclose(a.item(), redopt.amsi(pa10, q), rtol=1e-8)


def test_casadi_frames_match(pa10, rng):
    q = ca.SX.sym("q", 7)
    f = ca.Function("T", [q], sym.frames(pa10, q))
    x = pa10.random_configurations(rng, ())
    T = pa10.fk(x)
    for k, Tk in enumerate(f(x)):
        np.testing.assert_allclose(np.array(Tk), T[k], atol=1e-12)


def test_casadi_jacobian_matches_finite_differences(pa10, pa10_functions, rng):
    x = pa10.random_configurations(rng, ())
    J = np.array(pa10_functions(x)[1])
    h = 1e-6
    fd = np.stack(
        [
            (np.array(pa10_functions(x + h * e)[0]) - np.array(pa10_functions(x - h * e)[0]))[:, 0] / (2 * h)
            for e in np.eye(7)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_smooth_amsi_gradient_matches_finite_differences(pa10, rng):
    q = ca.SX.sym("q", 7)
    a = sym.amsi(pa10, q)
    g = ca.Function("g", [q], [ca.gradient(a, q)])
    x = np.deg2rad([0, 45, 30, 90, -30, 45, 0])
    h = 1e-6
    fd = [(redopt.amsi(pa10, x + h * e) - redopt.amsi(pa10, x - h * e)) / (2 * h) for e in np.eye(7)]
    np.testing.assert_allclose(np.array(g(x))[:, 0], fd, atol=1e-7)


def test_casadi_mx_works(planar3):
    q = ca.MX.sym("q", 3)
    f = ca.Function("f", [q], [sym.hand_position(planar3, q), sym.amsi(planar3, q)])
    x = np.array([0.3, 0.5, -0.4])
    np.testing.assert_allclose(np.array(f(x)[0])[:, 0], planar3.hand_position(x), atol=1e-12)
    np.testing.assert_allclose(float(f(x)[1]), redopt.amsi(planar3, x), rtol=1e-9)


def test_damped_casadi_amsi_matches_numpy_everywhere(pa10, rng):
    from redopt.manipulability import damping

    q = ca.SX.sym("q", 7)
    lam2 = ca.SX.sym("lam2")
    f = ca.Function("a", [q, lam2], [sym.amsi(pa10, q, damping2=lam2)])
    singular = [np.zeros(7), np.deg2rad([10, 40, 0, 0, 0, 0, 0])]
    for x in list(pa10.random_configurations(rng, 20)) + singular:
        J = pa10.hand_jacobian(x)
        value = float(f(x, float(damping(J @ J.T))))
        np.testing.assert_allclose(value, redopt.amsi(pa10, x), rtol=1e-8, atol=1e-15)
