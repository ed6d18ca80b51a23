"""Robot construction: avoidance points, structural ranks, links, presets, bad input.

Forward kinematics and Jacobians: closed forms, finite differences, batching, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEG, fd_jacobian

import redopt
from redopt.dh import DHTable


def test_pa10_points_and_ranks(pa10):
    assert pa10.dof == 7
    assert pa10.point_names == ("elbow", "wrist")
    assert [p.rank for p in pa10.points] == [2, 2]
    assert [p.frame for p in pa10.points] == [3, 5]
    np.testing.assert_allclose(pa10.upper[1], np.deg2rad(94))
    np.testing.assert_allclose(pa10.lower, -pa10.upper)


def test_pa10_links(pa10):
    names = [(link.name, link.start, link.end, link.radius, link.fixed, link.is_hand) for link in pa10.links]
    assert names == [
        ("base", 0, 1, 0.08, True, False),
        ("upper_arm", 2, 3, 0.06, False, False),
        ("forearm", 4, 5, 0.06, False, False),
        ("wrist", 6, 7, 0.045, False, True),
    ]


def test_planar_points(planar3):
    assert planar3.point_names == ("joint2", "joint3")
    assert planar3.task_rows == (0, 1)
    # n - m = 1 redundant DOF: every avoidance matrix has rank 1
    assert [p.rank for p in planar3.points] == [1, 1]
    assert len(planar3.links) == 3 and planar3.links[-1].is_hand


def test_within_limits(pa10):
    q = np.zeros((2, 7))
    q[1, 1] = np.deg2rad(100)
    np.testing.assert_array_equal(pa10.within_limits(q), [True, False])


def test_negative_link_radius():
    with pytest.raises(redopt.ValueRangeError, match=r"link_radii\[1\]: expected a finite radius >= 0 \[m\], got -0.1"):
        redopt.Robot("x", DHTable((0, 0), (1, 1), (0, 0)), [-3, -3], [3, 3], [1, 1], [0.1, -0.1], (0, 1))
    with pytest.raises(redopt.RedoptError, match="radius"):
        redopt.planar(2, radius=-1)


def test_wrong_number_of_radii():
    with pytest.raises(redopt.ShapeError, match=r"link_radii: expected 2 radii"):
        redopt.Robot("x", DHTable((0, 0), (1, 1), (0, 0)), [-3, -3], [3, 3], [1, 1], [0.1], (0, 1))


def test_bad_limits_and_rows():
    dh = DHTable((0, 0), (1, 1), (0, 0))
    with pytest.raises(redopt.ValueRangeError, match="lower, upper"):
        redopt.Robot("x", dh, [1, -3], [0, 3], [1, 1], [0.1, 0.1], (0, 1))
    with pytest.raises(redopt.ValueRangeError, match="task_rows"):
        redopt.Robot("x", dh, [-3, -3], [3, 3], [1, 1], [0.1, 0.1], (0, 6))
    with pytest.raises(redopt.ValueRangeError, match=r"velocity_limit\[0\]"):
        redopt.Robot("x", dh, [-3, -3], [3, 3], [0, 1], [0.1, 0.1], (0, 1))
    with pytest.raises(redopt.ShapeError, match=r"lower: expected shape \(2,\)"):
        redopt.Robot("x", dh, [-3], [3, 3], [1, 1], [0.1, 0.1], (0, 1))


def test_planar_bad_arguments():
    with pytest.raises(redopt.ValueRangeError, match="n: expected a whole number"):
        redopt.planar(0)
    with pytest.raises(redopt.ShapeError, match=r"lengths: expected shape \(3,\)"):
        redopt.planar(3, [1.0, 1.0])
    with pytest.raises(redopt.ValueRangeError, match=r"lengths\[1\]"):
        redopt.planar(2, [1.0, -1.0])


def test_pa10_flange_at_zero(pa10):
    np.testing.assert_allclose(pa10.hand_position(np.zeros(7)), [0, 0, 1.317], atol=1e-12)


def test_pa10_frames_are_rigid_transforms(pa10, rng):
    T = pa10.fk(pa10.random_configurations(rng, 5))
    assert T.shape == (5, 8, 4, 4)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_pa10_link_lengths_are_invariant(pa10, rng):
    P = pa10.frame_origins(pa10.random_configurations(rng, 50))
    np.testing.assert_allclose(np.linalg.norm(P[:, 3] - P[:, 1], axis=-1), 0.450, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P[:, 5] - P[:, 3], axis=-1), 0.480, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P[:, 7] - P[:, 5], axis=-1), 0.070, atol=1e-12)


def test_planar_closed_form(planar3, rng):
    q = rng.uniform(-np.pi, np.pi, 3)
    L = np.array([0.5, 0.4, 0.3])
    c = np.cumsum(q)
    expected = [np.sum(L * np.cos(c)), np.sum(L * np.sin(c)), 0.0]
    np.testing.assert_allclose(planar3.hand_position(q), expected, atol=1e-12)


@pytest.mark.parametrize("robot_name", ["pa10", "planar3"])
def test_jacobians_match_finite_differences(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    for q in robot.random_configurations(rng, 5):
        np.testing.assert_allclose(robot.hand_jacobian(q), fd_jacobian(robot.hand_position, q), atol=1e-8)
        np.testing.assert_allclose(robot.point_jacobians(q), fd_jacobian(robot.point_positions, q), atol=1e-8)


def test_jacobian_at_arbitrary_point(pa10, rng):
    q = pa10.random_configurations(rng, ())
    T = pa10.fk(q)
    local = np.array([0.01, -0.02, 0.1])  # a point fixed in frame 5 (on the forearm)

    def world(qq):
        Tq = pa10.fk(qq)
        return Tq[5, :3, :3] @ local + Tq[5, :3, 3]

    J = pa10.jacobian_at(q, 5, world(q))
    np.testing.assert_allclose(J, fd_jacobian(world, q), atol=1e-8)
    assert T.shape == (8, 4, 4)


def test_batched_equals_one_at_a_time(pa10, rng):
    Q = pa10.random_configurations(rng, (4, 3))
    Jh, Jp = pa10.hand_and_point_jacobians(Q)
    assert Jh.shape == (4, 3, 3, 7) and Jp.shape == (4, 3, 2, 3, 7)
    for idx in np.ndindex(4, 3):
        np.testing.assert_array_equal(pa10.hand_position(Q[idx]), pa10.hand_position(Q)[idx])
        np.testing.assert_allclose(pa10.hand_jacobian(Q[idx]), Jh[idx], rtol=0, atol=1e-15)
        np.testing.assert_allclose(pa10.point_jacobians(Q[idx]), Jp[idx], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "q, match",
    [
        (np.zeros(6), r"q: expected shape \(7,\) or \(\.\.\., 7\) \[rad\], got shape \(6,\)"),
        (np.zeros((2, 8)), r"got shape \(2, 8\)"),
        (3.0, r"got shape \(\)"),
        ([0, 0, np.nan, 0, 0, 0, 0], r"q: every joint angle must be finite"),
        ("abc", r"q: expected a numeric array"),
    ],
)
def test_bad_configuration(pa10, q, match):
    with pytest.raises(redopt.RedoptError, match=match):
        pa10.hand_position(q)


def test_dh_table_inconsistent_lengths():
    with pytest.raises(redopt.ShapeError, match=r"DHTable.a: expected 3 entries .*got 2"):
        DHTable(d=(0, 0, 0), a=(1, 1), alpha=(0, 0, 0))
    with pytest.raises(redopt.ShapeError, match=r"DHTable.offset"):
        DHTable(d=(0, 0), a=(1, 1), alpha=(0, 0), offset=(0,))


def test_dh_offset_shifts_angles():
    base = redopt.Robot("a", DHTable((0, 0), (1, 1), (0, 0)), [-3, -3], [3, 3], [1, 1], [0.1, 0.1], (0, 1))
    off = redopt.Robot("b", DHTable((0, 0), (1, 1), (0, 0), (0.3, -0.2)), [-3, -3], [3, 3], [1, 1], [0.1, 0.1], (0, 1))
    np.testing.assert_allclose(off.hand_position([0.1, 0.2]), base.hand_position([0.4, 0.0]), atol=1e-12)


def test_pa10_sample_pose_degrees(pa10):
    # elbow of (0, 90, 0, 0, ...) points along +x at shoulder height
    q = np.array([0, 90, 0, 0, 0, 0, 0]) * DEG
    np.testing.assert_allclose(pa10.point_positions(q)[0], [0.45, 0, 0.317], atol=1e-12)
