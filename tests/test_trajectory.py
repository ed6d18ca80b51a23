"""Target paths: derivatives, time scaling, holding, preview window."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.trajectory import Arc, Segment, Trajectory, Waypoints

PATHS = [
    Segment((0.55, -0.3, 0.35), (0.55, 0.3, 0.35)),
    Arc((0.45, 0.0, 0.35), 0.25, -90, 90),
    Waypoints(((0.5, -0.3, 0.3), (0.6, 0.0, 0.4), (0.5, 0.3, 0.35), (0.4, 0.4, 0.3))),
]


@pytest.mark.parametrize("path", PATHS, ids=["segment", "arc", "waypoints"])
@pytest.mark.parametrize("scaling", ["quintic", "linear"])
def test_velocity_is_derivative_of_position(path, scaling):
    traj = Trajectory(path, 10.0, scaling)
    t = np.linspace(0.1, 9.9, 37)
    h = 1e-6
    fd = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    np.testing.assert_allclose(traj.velocity(t), fd, atol=1e-7)


def test_ends_held_and_quintic_boundary():
    traj = Trajectory(PATHS[0], 10.0)
    np.testing.assert_allclose(traj.position(-1.0), traj.position(0.0))
    np.testing.assert_allclose(traj.position(15.0), [0.55, 0.3, 0.35])
    np.testing.assert_allclose(traj.velocity(np.array([0.0, 10.0, 12.0])), 0.0, atol=1e-15)
    np.testing.assert_allclose(traj.position(5.0), [0.55, 0.0, 0.35], atol=1e-12)  # symmetric scaling


def test_arc_on_circle():
    traj = Trajectory(PATHS[1], 10.0)
    p = traj.position(np.linspace(0, 10, 21))
    np.testing.assert_allclose(np.linalg.norm(p[:, :2] - [0.45, 0], axis=1), 0.25)
    np.testing.assert_allclose(p[0], [0.45, -0.25, 0.35], atol=1e-12)


def test_waypoints_pass_through_points():
    w = PATHS[2]
    assert np.allclose(w.position(np.array(0.0)), w.points[0]) and np.allclose(w.position(np.array(1.0)), w.points[-1])


def test_preview_and_window():
    traj = Trajectory(PATHS[0], 10.0)
    pos, vis = traj.preview(2.0, 1.2, 3)
    np.testing.assert_allclose(pos, traj.position(2.0 + 1.2 * np.arange(1, 4)))
    assert vis.all()
    pos, vis = traj.preview(2.0, 1.2, 3, window=2.5)
    np.testing.assert_array_equal(vis, [True, True, False])
    np.testing.assert_allclose(pos[2], traj.position(4.5))


def test_bad_trajectory_input():
    with pytest.raises(redopt.RedoptError, match="duration"):
        Trajectory(PATHS[0], 0.0)
    with pytest.raises(redopt.RedoptError, match="scaling"):
        Trajectory(PATHS[0], 1.0, "cubic")  # type: ignore[arg-type]
    with pytest.raises(redopt.RedoptError, match="interval"):
        Trajectory(PATHS[0], 1.0).preview(0, -1, 3)
    with pytest.raises(redopt.RedoptError, match="count"):
        Trajectory(PATHS[0], 1.0).preview(0, 1, 0)
    with pytest.raises(redopt.RedoptError, match="consecutive points"):
        Waypoints(((0, 0, 0), (0, 0, 0)))
