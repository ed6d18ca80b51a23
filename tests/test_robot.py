"""Robot construction: avoidance points, structural ranks, links, presets, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.kinematics import DHTable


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
