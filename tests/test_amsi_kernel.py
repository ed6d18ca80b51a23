"""The compiled paths (AMSI, GA, gradient, MPC) against the numpy code and independent truth: AMSI of one
configuration (redopt.amsi_kernel), the GA's batched evaluation (solvers.ga_kernel) and the gradient
resolver's compiled AMSIP gradient. No timing here (benchmarks/ has it)."""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest

import redopt
from redopt import compiled, presets
from redopt.amsi_kernel import amsi_kernel
from redopt.amsip import PotentialOptions, amsip
from redopt.amsip_gradient import AmsipGradientKernel, amsi_gradient_function, amsip_gradient
from redopt.manipulability import DAMPING_EPS, amsi, avoidance_volumes

needs_compiler = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (or REDOPT_COMPILE=0)")

ROBOTS = {
    "pa10": presets.pa10,
    "planar3": lambda: presets.planar(3),
    "panda": presets.panda,
    "iiwa14": presets.iiwa14,
    "pa10-pose": lambda: presets.pa10().with_task("pose"),
    "panda-pose": lambda: presets.panda().with_task("pose"),
}


@needs_compiler
@pytest.mark.parametrize("name", ROBOTS)
def test_amsi_of_one_configuration_equals_the_numpy_value(name):
    robot = ROBOTS[name]()
    assert amsi_kernel(robot, DAMPING_EPS) is not None
    Q = robot.random_configurations(np.random.default_rng(21), 300)
    new = np.array([amsi(robot, q) for q in Q])
    old = np.array([amsi(robot, q, kernel=False) for q in Q])
    assert np.all([isinstance(a, np.float64) for a in new[:3]])
    if not robot.orientation_rows:
        np.testing.assert_allclose(new, old, rtol=0, atol=1e-12)
        return
    # a pose task: 1e-12 unless a volume nearly vanishes (sqrt(e_1) of an ill-conditioned C - B G^-1 B^T)
    tiny = avoidance_volumes(robot, Q).min(axis=-1) < 1e-3
    np.testing.assert_allclose(new[~tiny], old[~tiny], rtol=0, atol=1e-12)
    np.testing.assert_allclose(new[tiny], old[tiny], rtol=0, atol=1e-9)


def _exact_amsi(robot: redopt.Robot, q: np.ndarray) -> float:
    """AMSI in rational arithmetic from the float Jacobians (the square roots last, in floats)."""
    J, Jp = robot.hand_and_point_jacobians(q)

    def mat(a):
        return [[Fraction(float(x)) for x in row] for row in a]

    def mul(a, b):
        return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))] for i in range(len(a))]

    def tr(a):
        return [list(r) for r in zip(*a, strict=True)]

    Jm = mat(J)
    (a, b), (c, d) = mul(Jm, tr(Jm))  # the planar arm's position task: G is 2 x 2
    det = a * d - b * c
    Gi = [[d / det, -b / det], [-c / det, a / det]]
    P = mul(mul(tr(Jm), Gi), Jm)
    total = 0.0
    for k, p in enumerate(robot.points):
        Ji = mat(Jp[k])
        A = [
            [x - y for x, y in zip(r1, r2, strict=True)]
            for r1, r2 in zip(mul(Ji, tr(Ji)), mul(mul(Ji, P), tr(Ji)), strict=True)
        ]
        t = A[0][0] + A[1][1] + A[2][2]
        e = t if p.rank == 1 else (t * t - sum(x * x for row in A for x in row)) / 2
        total += math.sqrt(max(float(e), 0.0))
    return total


@needs_compiler
def test_amsi_kernel_against_exact_arithmetic():
    robot = presets.planar(3)
    for q in robot.random_configurations(np.random.default_rng(5), 20):
        if np.linalg.svd(robot.task_jacobian(q), compute_uv=False).min() > DAMPING_EPS:  # undamped: exact pinv
            assert abs(float(amsi(robot, q)) - _exact_amsi(robot, q)) < 1e-12


@needs_compiler
def test_near_a_singularity_the_numpy_value_is_returned_bit_for_bit():
    robot = presets.pa10()
    q = np.zeros(7)  # stretched upright: singular, the numpy damping is active
    q[3] = 1e-3
    assert amsi(robot, q) == amsi(robot, q, kernel=False)
    Q = robot.random_configurations(np.random.default_rng(0), 4)
    assert np.array_equal(amsi(robot, Q), avoidance_volumes(robot, Q).sum(axis=-1))  # batches stay numpy
    with pytest.raises(redopt.ValueRangeError):
        amsi(robot, np.full(7, np.nan))


@needs_compiler
def test_the_ga_kernel_equals_the_numpy_evaluation(straight):
    from solvers.ga import OneStepGA
    from solvers.multipreview import MultiPreview

    r = MultiPreview()
    r.reset(straight, np.random.default_rng(0))
    assert r.ga.batch is not None and r.ga.batch.compiled
    numpy_ga = OneStepGA(straight.robot, r.ga.fitness_fn, 3, r.ga_settings, np.random.default_rng(0))
    robot = straight.robot
    Q = np.clip(straight.q0 + np.random.default_rng(3).normal(0, 0.4, (3, 30, 7)), robot.lower, robot.upper)
    targets = straight.trajectory.preview(1.0, 0.3, 3)[0]
    Qa, fa = numpy_ga.evaluate(Q, targets)
    Qb, fb = r.ga.evaluate(Q, targets)
    np.testing.assert_allclose(Qb, Qa, rtol=0, atol=1e-12)
    assert np.array_equal(fa > 0, fb > 0) and np.mean(fa > 0) > 0.3
    np.testing.assert_allclose(fb, fa, rtol=1e-10, atol=0)
    assert MultiPreview(kernel="numpy").kernel == "numpy"


@pytest.mark.parametrize(
    "potential",
    [
        PotentialOptions(combine="mean", exempt_target_links=("forearm",)),
        PotentialOptions(combine="additive", sigma=0.1),
    ],
    ids=["mean-exempt", "additive"],
)
def test_the_ga_kernel_scores_every_potential_as_numpy(potential, straight, monkeypatch):
    """The kernel's fitness (CasADi's VM here: the same expressions as the compiled code) against
    the numpy repair and AMSIP under the other combine modes, an exempt link and another sigma."""
    from redopt.amsip import amsip_from_distances
    from redopt.ik import solve_position
    from solvers.ga_kernel import GAKernel

    monkeypatch.setenv("REDOPT_COMPILE", "0")
    robot, world = straight.robot, straight.world
    Q = np.clip(straight.q0 + np.random.default_rng(4).normal(0, 0.4, (12, 7)), robot.lower, robot.upper)
    targets = np.repeat(straight.trajectory.preview(1.0, 0.3, 3)[0], 4, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no C compiler (or REDOPT_COMPILE=0)": the VM, on purpose
        kernel = GAKernel(world, 12, 3, potential)
    assert not kernel.compiled
    Qr, fit = kernel(Q, targets, 1e-7, 0.05, 1e-3)
    res = solve_position(robot, targets, Q, iterations=3, tol=1e-7, damping=0.05)
    ok = (res.error < 1e-3) & robot.within_limits(res.q)
    expected = np.where(
        ok,
        amsip_from_distances(
            world, redopt.amsi(robot, res.q), world.distances_batch(res.q, method="analytic"), potential
        ),
        0.0,
    )
    np.testing.assert_allclose(Qr, res.q, rtol=0, atol=1e-12)
    assert ok.any() and (~ok).any()
    np.testing.assert_allclose(fit, expected, rtol=1e-10, atol=1e-300)


@needs_compiler
def test_compiled_gradient_equals_numpy_and_finite_differences():
    sc = redopt.load_scenario("straight")  # a box and a cylinder: both distance kinds, a small compile
    kernel, amsi_grad = AmsipGradientKernel(sc), amsi_gradient_function(sc)  # what the resolver's two kernels use
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(3):
        q = np.clip(sc.q0 + rng.normal(0, 0.1, 7), sc.robot.lower, sc.robot.upper)
        g = kernel(q)
        g_numpy = amsip_gradient(sc, q, amsi_grad=amsi_grad)
        # the kernel's closest axis points are exact where a closed form holds, numpy's from the
        # golden-section search: the distance gradients differ in about the 7th digit there
        np.testing.assert_allclose(g, g_numpy, rtol=1e-9, atol=1e-12)
        E = np.eye(7) * h
        fd = (amsip(sc.robot, q + E, sc.world, sc.potential) - amsip(sc.robot, q - E, sc.world, sc.potential)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-9)
