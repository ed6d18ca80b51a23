"""mppi: its batched rollouts against a rollout written sample by sample with the numpy
kinematics and SDF distances, its runs reproduced by their seed, and the command's form."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.amsip import amsip_from_distances
from redopt.manipulability import amsi, damping
from redopt.scenario import load_scenario
from redopt.simulate import observe, simulate


def _by_hand(r, obs, eps: np.ndarray) -> np.ndarray:
    """S_k of each rollout, one sample and stage at a time (numpy FK, Jacobian and distances)."""
    sc, robot, world, h = r.scenario, r.robot, obs.world, obs.h * r.steps_per_stage
    costs = []
    span = r.influence_distance - r.safety_distance
    for e in eps:
        q, cost = obs.q.copy(), 0.0
        for j in range(len(e) + 1):
            d = world.distances(q).distance
            cost += r.clearance_weight * np.sum(np.maximum(0.0, (r.influence_distance - d) / span) ** 2)
            cost += 1e3 * np.sum(d <= r.safety_distance)
            near = np.minimum(q - robot.lower, robot.upper - q)
            cost += r.limit_weight * np.sum(np.maximum(0.0, (r.joint_margin - near) / r.joint_margin) ** 2)
            if j == len(e):
                break
            target, velocity = obs.target_at(obs.t + j * h)
            v = velocity + r.hand_gain * (target - robot.hand_position(q))
            J = robot.hand_jacobian(q)
            Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(3))
            cost += r.effort_weight * h * float(e[j] @ e[j])  # the plan starts at 0
            u = Jp @ v + (np.eye(robot.dof) - Jp @ J) @ e[j]
            q = np.clip(q + h * np.clip(u, -robot.velocity_limit, robot.velocity_limit), robot.lower, robot.upper)
        end = amsip_from_distances(world, amsi(robot, q, kernel=False), d, sc.potential)
        now = amsip_from_distances(
            world, amsi(robot, obs.q, kernel=False), world.distances(obs.q).distance, sc.potential
        )
        costs.append((cost, end, now))
    ends = np.array([e for _, e, _ in costs])
    scale = max(costs[0][2], ends.max())
    return np.array([c - r.amsip_weight * e / scale for c, e, _ in costs])


def test_the_batched_rollouts_are_the_rollouts_one_by_one():
    sc = load_scenario("cluttered")
    r = registry.make(
        "mppi", samples=6, horizon=4, steps_per_stage=2, clearance_weight=50.0, influence_distance=0.3, joint_margin=1.0
    )
    r.reset(sc, np.random.default_rng(0))
    q = sc.q0
    obs = observe(sc, 2.0, q, q)
    assert damping(sc.robot.hand_jacobian(q) @ sc.robot.hand_jacobian(q).T) == 0  # away from singularities
    eps = np.random.default_rng(1).normal(0, 0.3, (6, 4, sc.robot.dof))
    batched = r.rollout_costs(obs, eps)
    np.testing.assert_allclose(batched, _by_hand(r, obs, eps), rtol=1e-7, atol=1e-9)
    assert np.ptp(batched) > 0  # the samples differ: the test compares something


def test_a_seed_reproduces_a_run_and_another_seed_gives_another():
    sc = load_scenario("straight")
    runs = [simulate(sc, registry.make("mppi", samples=8, horizon=3), seed=s, max_periods=6) for s in (3, 3, 4)]
    np.testing.assert_array_equal(runs[0].arrays["q"], runs[1].arrays["q"])
    assert np.abs(runs[0].arrays["q"] - runs[2].arrays["q"]).max() > 1e-6


def test_the_command_is_the_resolved_rate_law_with_the_plans_first_stage():
    """At (t, q) the command tracks the hand like pinv: J q_dot equals pinv's task velocity."""
    sc = load_scenario("straight")
    r, pinv = registry.make("mppi", samples=8, horizon=3), registry.make("pinv")
    for x in (r, pinv):
        x.reset(sc, np.random.default_rng(0))
    obs = observe(sc, 1.0, sc.q0, sc.q0)
    J = sc.robot.hand_jacobian(sc.q0)
    mine, theirs = r.step(obs).evaluate(obs.t, obs.q), pinv.step(obs).evaluate(obs.t, obs.q)
    np.testing.assert_allclose(J @ mine, J @ theirs, atol=1e-9)  # the same hand velocity
    assert np.linalg.norm(mine - theirs) > 1e-6  # and a null-space term of its own


@pytest.mark.parametrize("bad", [{"samples": 1}, {"noise": 0.0}, {"safety_distance": 0.2, "influence_distance": 0.1}])
def test_bad_settings_are_refused(bad):
    with pytest.raises(redopt.RedoptError):
        registry.make("mppi", **bad)
