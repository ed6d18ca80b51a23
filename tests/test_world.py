"""World: exact SDF distances against closed forms, witness points, pairs, AMSIP, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.amsip import PotentialOptions, amsip, potential
from redopt.geometry import Body, Box, Capsule, Cylinder, Sphere, World, body_distance

TOL = 1e-4  # FCL's GJK/EPA: within 5e-5 m on random placements (docs/world.md)


def _segment_point_distance(a, b, p):
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
    return np.linalg.norm(p - (a + s * ab))


def test_sphere_sphere(rng):
    for _ in range(20):
        c1, c2 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        r1, r2 = rng.uniform(0.05, 0.4, 2)
        d, p1, p2 = body_distance(Body("a", Sphere(r1), tuple(c1)), Body("b", Sphere(r2), tuple(c2)))
        expected = np.linalg.norm(c1 - c2) - r1 - r2
        assert d == pytest.approx(expected, abs=TOL)
        if expected > 0:  # witness points on the surfaces, their distance the reported one
            assert np.linalg.norm(p1 - c1) == pytest.approx(r1, abs=TOL)
            assert np.linalg.norm(p2 - c2) == pytest.approx(r2, abs=TOL)
            assert np.linalg.norm(p1 - p2) == pytest.approx(d, abs=TOL)


def test_capsule_sphere(rng):
    for _ in range(20):
        centre = rng.uniform(-0.5, 0.5, 3)
        length, r = rng.uniform(0.1, 0.8), rng.uniform(0.02, 0.1)
        cap = Body.from_rpy("cap", Capsule(r, length), centre, rng.uniform(-180, 180, 3))
        R = np.asarray(cap.rotation)
        a, b = centre - R[:, 2] * length / 2, centre + R[:, 2] * length / 2
        p, rs = rng.uniform(-1, 1, 3), rng.uniform(0.02, 0.2)
        d, w1, w2 = body_distance(cap, Body("s", Sphere(rs), tuple(p)))
        expected = _segment_point_distance(a, b, p) - r - rs
        assert d == pytest.approx(expected, abs=TOL)
        if expected > 0:
            assert _segment_point_distance(a, b, w1) == pytest.approx(r, abs=TOL)
            assert np.linalg.norm(w2 - p) == pytest.approx(rs, abs=TOL)
            assert np.linalg.norm(w1 - w2) == pytest.approx(d, abs=TOL)


def test_capsule_box_face(rng):
    box = Body("box", Box((0.4, 0.6, 0.2)), (0.0, 0.0, 0.0))
    for _ in range(20):
        # a capsule above the top face (z = 0.1) whose segment projects inside the face
        a = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.25, 0.25), rng.uniform(0.15, 0.5)])
        b = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.25, 0.25), rng.uniform(0.15, 0.5)])
        r = rng.uniform(0.01, 0.05)
        axis = b - a
        rpy = _rpy_z_to(axis)
        cap = Body.from_rpy("cap", Capsule(r, float(np.linalg.norm(axis))), (a + b) / 2, rpy)
        d, w1, w2 = body_distance(cap, box)
        assert d == pytest.approx(min(a[2], b[2]) - 0.1 - r, abs=TOL)
        assert w2[2] == pytest.approx(0.1, abs=TOL)


def _rpy_z_to(axis):
    from scipy.spatial.transform import Rotation

    z = axis / np.linalg.norm(axis)
    rot, _ = Rotation.align_vectors([z], [[0, 0, 1]])
    return rot.as_euler("xyz", degrees=True)


def test_penetration_is_negative():
    d, _, _ = body_distance(Body("a", Sphere(0.5), (0, 0, 0)), Body("b", Sphere(0.5), (0.8, 0, 0)))
    assert d == pytest.approx(-0.2, abs=TOL)


@pytest.fixture
def planar_world(planar3):
    # link 1 of the planar arm runs from the origin along x at q = 0
    # the plate's lower face is parallel to the arm's plane (FCL's degenerate case, see below)
    plate = Body("plate", Box((4, 4, 0.1)), (0, 0, 0.5), role="target")
    return World(planar3, (Body("ball", Sphere(0.1), (0.25, 0.3, 0.0)), plate))


def test_world_pairs_exclude_hand_target(planar_world):
    names = planar_world.pairs.names
    assert "link3/plate" not in names and "link3/ball" in names
    assert names == ("link1/ball", "link1/plate", "link2/ball", "link2/plate", "link3/ball")


def test_world_distances_closed_form(planar3, planar_world, rng):
    for q in rng.uniform(-np.pi, np.pi, (10, 3)):
        D = planar_world.distances(q)
        O = planar3.frame_origins(q)
        for k, (li, bi) in enumerate(planar_world.pairs):
            link = planar3.links[li]
            a, b = O[link.start], O[link.end]
            if bi == 0:
                expected = _segment_point_distance(a, b, np.array([0.25, 0.3, 0.0])) - 0.03 - 0.1
            else:
                expected = 0.45 - 0.03  # the plate's lower face is 0.45 above the arm's plane
                # FCL overestimates a segment parallel to a face by up to ~5e-4 m (docs/world.md)
                assert expected - TOL <= D.distance[k] <= expected + 1e-3
                continue
            assert D.distance[k] == pytest.approx(expected, abs=TOL)
            if D.distance[k] > 0:
                assert np.linalg.norm(D.on_body[k] - D.on_link[k]) == pytest.approx(D.distance[k], abs=TOL)
                np.testing.assert_allclose(np.linalg.norm(D.normal[k]), 1.0, atol=1e-9)
        assert np.all(D.exact)


def test_broad_phase_cutoff_is_a_lower_bound(planar_world, rng):
    for q in rng.uniform(-np.pi, np.pi, (10, 3)):
        exact = planar_world.distances(q).distance
        cut = planar_world.distances(q, cutoff=0.1)
        assert np.all(cut.distance[~cut.exact] <= exact[~cut.exact] + 1e-9)
        np.testing.assert_allclose(cut.distance[cut.exact], exact[cut.exact])
        assert np.all(exact[~cut.exact] > 0.1)


def test_distances_batch_matches_single(planar_world, rng):
    Q = rng.uniform(-np.pi, np.pi, (2, 3, 3))
    batch = planar_world.distances_batch(Q)
    assert batch.shape == (2, 3, 5)
    for idx in np.ndindex(2, 3):
        np.testing.assert_array_equal(batch[idx], planar_world.distances(Q[idx]).distance)


def test_world_rejects_base_overlap_and_duplicates(pa10):
    with pytest.raises(redopt.ConfigError, match="overlaps the robot's fixed link 'base'"):
        World(pa10, (Body("blob", Sphere(0.1), (0.05, 0, 0.1)),), "scene.toml")
    with pytest.raises(redopt.ConfigError, match="duplicate names"):
        World(pa10, (Body("a", Sphere(0.1), (1, 0, 0)), Body("a", Sphere(0.1), (0, 1, 0))))


def test_potential_closed_form():
    np.testing.assert_allclose(potential([-0.1, 0.0, 0.07], 0.07), [0, 0, 1 - np.exp(-0.5)])


def test_amsip_far_and_in_contact(pa10):
    q = np.deg2rad([0, 30, 0, 60, 0, 45, 0])
    far = World(pa10, (Body("far", Sphere(0.1), (3.0, 3.0, 3.0)),))
    np.testing.assert_allclose(amsip(pa10, q, far), redopt.amsi(pa10, q), rtol=1e-12)
    elbow = pa10.point_positions(q)[0]
    touching = World(pa10, (Body("hit", Sphere(0.05), tuple(elbow + [0, 0, 0.08])),))
    assert amsip(pa10, q, touching) == 0.0
    near = World(pa10, (Body("near", Sphere(0.05), tuple(elbow + [0, 0, 0.2])),))
    assert 0 < amsip(pa10, q, near) < redopt.amsi(pa10, q)


def test_amsip_batched(pa10, rng):
    world = World(pa10, (Body("pole", Cylinder(0.05, 1.0), (0.3, 0.35, 0.5)),))
    Q = pa10.random_configurations(rng, 4)
    np.testing.assert_allclose(amsip(pa10, Q, world), [amsip(pa10, q, world) for q in Q])
    mean = amsip(pa10, Q, world, PotentialOptions(combine="mean"))
    assert mean.shape == (4,) and np.all(mean <= redopt.amsi(pa10, Q) + 1e-15)


def test_exempt_target_links(pa10):
    world = World(pa10, (Body("t", Sphere(0.1), (0.6, 0, 0.3), role="target"), Body("o", Sphere(0.1), (0, 0.6, 0.3))))
    mask = world.pair_mask(("forearm",))
    assert [n for n, keep in zip(world.pairs.names, mask, strict=True) if not keep] == ["forearm/t"]
    with pytest.raises(redopt.ConfigError, match="unknown link name"):
        world.pair_mask(("elbow",))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Sphere(-1.0), r"^radius: expected a number > 0 m, got -1.0"),
        (lambda: Sphere(float("nan")), r"^radius: expected a finite length"),
        (lambda: Box((0.1, 0.0, 0.1)), r"^size\[1\]: expected a number > 0 m"),
        (lambda: Box((0.1, 0.1)), r"^size: expected 3 lengths"),
        (lambda: Cylinder(0.1, 11.0), r"^height: expected a number <= 10 m, got 11"),
        (lambda: Capsule(0.1, -0.1), r"^length: expected a number >= 0 m"),
        (lambda: Body("s", Sphere(0.1), (1.0, float("inf"), 0.0)), r"^position: every entry must be finite"),
        (
            lambda: Body("s", Sphere(0.1), (1.0, 0.0, 0.0), ((1.0, 0.0), (0.0, 1.0))),
            r"^rotation: expected a 3x3 matrix",
        ),
    ],
)
def test_bad_shapes_and_bodies(make, match):
    """The constructors check every field once; the message starts with the field's name."""
    with pytest.raises(redopt.ValueRangeError, match=match):
        make()


def test_unknown_role_is_an_unknown_name():
    with pytest.raises(redopt.UnknownNameError, match=r"^role: unknown value 'wall'; valid: target, obstacle"):
        Body("s", Sphere(0.1), (1.0, 0.0, 0.0), role="wall")  # type: ignore[arg-type]


def test_capsule_of_zero_length_is_a_sphere():
    assert Capsule(0.1, 0.0).half_extent().tolist() == [0.1, 0.1, 0.1]
