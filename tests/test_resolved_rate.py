"""ResolvedRateLaw (Eq. 1 as a feedback law): the default damping is damped_pinv's, bit for bit;
a constant damping is damped least squares; the null-space term leaves the hand task alone."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.errors import ValueRangeError
from redopt.geometry import hand_kernel
from redopt.manipulability import damped_pinv
from redopt.resolved_rate import ResolvedRateLaw
from redopt.simulate import observe


@pytest.fixture(scope="module")
def scene() -> redopt.Scenario:
    return redopt.load_scenario("straight")


def _obs(scene: redopt.Scenario, q: np.ndarray) -> redopt.Observation:
    return observe(scene, 0.3, q, q)


def _task(scene: redopt.Scenario, obs: redopt.Observation, kp: float) -> tuple[np.ndarray, np.ndarray]:
    robot = scene.robot
    J = robot.hand_jacobian(obs.q)
    return J, obs.target_velocity + kp * (obs.target - robot.hand_position(obs.q))


def test_default_damping_is_damped_pinv_bit_for_bit(scene, rng):
    """``damping=None`` (the default) computes exactly what the law computed before it had the
    argument, damped_pinv(J) times the task, also at a singularity, where the damping acts."""
    robot = scene.robot
    kernel = hand_kernel(robot)
    singular = np.zeros(robot.dof)  # the PA10 upright: s_min = 0, the damping at its maximum
    for q in [*robot.random_configurations(rng, 5), singular]:
        obs = _obs(scene, q)
        l = rng.normal(size=robot.dof)
        hand, J = kernel(obs.q)  # its buffers, as the law uses them (a copy may change the rounding)
        Jp = damped_pinv(J)
        expected = Jp @ (obs.target_velocity + 10.0 * (obs.target - hand)) + l - Jp @ (J @ l)
        for law in (
            ResolvedRateLaw(obs, 10.0, lambda t, qq, l=l: l),
            ResolvedRateLaw(obs, 10.0, lambda t, qq, l=l: l, damping=None),
        ):
            assert np.array_equal(law(obs.t, obs.q), expected)


def test_constant_damping_is_damped_least_squares(scene, rng):
    robot = scene.robot
    for q in robot.random_configurations(rng, 5):
        obs = _obs(scene, q)
        J, task = _task(scene, obs, 10.0)
        for lam in (0.0, 0.05, 0.3):
            expected = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), task)
            got = ResolvedRateLaw(obs, 10.0, damping=lam)(obs.t, obs.q)
            np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
        # a constant damping gives up some of the task; none gives the exact inverse
        exact = ResolvedRateLaw(obs, 10.0, damping=0.0)(obs.t, obs.q)
        np.testing.assert_allclose(J @ exact, task, atol=1e-9)
        damped = ResolvedRateLaw(obs, 10.0, damping=0.3)(obs.t, obs.q)
        assert np.linalg.norm(J @ damped - task) > 1e-3 * np.linalg.norm(task)


def test_redundancy_term_stays_in_the_null_space(scene, rng):
    robot = scene.robot
    q = robot.random_configurations(rng, 1)[0]
    obs = _obs(scene, q)
    l = rng.normal(size=robot.dof)
    plain = ResolvedRateLaw(obs, 10.0, damping=0.0)(obs.t, obs.q)
    pulled = ResolvedRateLaw(obs, 10.0, lambda t, qq: l, damping=0.0)(obs.t, obs.q)
    J = robot.hand_jacobian(q)
    np.testing.assert_allclose(J @ pulled, J @ plain, atol=1e-9)
    assert np.linalg.norm(pulled - plain) > 1e-3


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_a_bad_damping_is_refused_when_the_law_is_built(scene, bad):
    obs = _obs(scene, scene.q0)
    with pytest.raises(ValueRangeError, match=r"damping: expected a finite number >= 0, got"):
        ResolvedRateLaw(obs, 10.0, damping=bad)
