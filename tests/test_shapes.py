"""The Shape abstraction: every kind's numpy and CasADi SDFs, gradients, closed forms, bounding
boxes and outlines against independent truth (FCL, finite differences, closed forms), and a kind
added in one module (here: in this file) working in scenario files, backends and the kernel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import fcl
import numpy as np
import pytest
import tomli_w
from scipy.spatial.transform import Rotation

import redopt
from redopt.geometry import (
    SHAPES,
    Body,
    Box,
    FCLDistances,
    GeometryKernel,
    RoundedBox,
    SDFDistances,
    Shape,
    Sphere,
    World,
)
from redopt.geometry.segment import segment_argmin
from redopt.geometry.shapes.box import box_grad, box_sdf, box_sdf_symbolic
from redopt.geometry.shapes.shape import Dimension

KINDS = sorted(SHAPES)


def _instances(kind: type[Shape], rng: np.random.Generator, count: int = 4) -> list[Shape]:
    """Random shapes of a kind, built from its declared dimensions."""
    out = []
    for _ in range(count):
        values: dict[str, Any] = {}
        for d in kind.dimensions:
            values[d.name] = float(rng.uniform(0.05, 0.4)) if d.count == 1 else tuple(rng.uniform(0.1, 0.6, d.count))
        if kind is RoundedBox:
            values["radius"] = float(rng.uniform(0.0, 0.5)) * min(values["size"]) / 2 + 1e-3
        out.append(kind(**values))
    return out


def _points(rng: np.random.Generator, count: int = 200) -> np.ndarray:
    return rng.uniform(-0.7, 0.7, (count, 3))


@pytest.mark.parametrize("name", KINDS)
def test_numpy_and_casadi_sdfs_are_twins(name, rng):
    kind = SHAPES[name]
    for shape in _instances(kind, rng):
        params = np.asarray(shape.params)
        p = ca.SX.sym("p", 3)
        f = ca.Function("f", [p], [kind.sdf_symbolic(p, ca.DM(params))])
        for x in _points(rng, 50):
            assert float(f(x)) == pytest.approx(float(kind.sdf(x, params)), abs=1e-12)


@pytest.mark.parametrize("name", KINDS)
def test_sdf_agrees_with_fcl(name, rng):
    """Outside the shape the SDF is the distance to it: FCL's distance from a tiny sphere."""
    kind = SHAPES[name]
    tol = 1e-5
    for shape in _instances(kind, rng, 3):
        if isinstance(shape, RoundedBox):  # FCL's reference is an inscribed polytope (its docstring)
            tol = shape.radius * (1 - np.cos(np.pi / 16)) + 1e-5
        body = fcl.CollisionObject(shape.fcl_geometry(), fcl.Transform())
        params = np.asarray(shape.params)
        for x in _points(rng, 40):
            d = float(kind.sdf(x, params))
            if d < 0.01:
                continue  # GJK/EPA is the truth only when apart
            probe = fcl.CollisionObject(fcl.Sphere(1e-6), fcl.Transform(np.eye(3), x))
            ref = fcl.distance(probe, body, fcl.DistanceRequest(), fcl.DistanceResult()) + 1e-6
            assert d == pytest.approx(ref, abs=tol)


@pytest.mark.parametrize("name", KINDS)
def test_gradient_is_the_unit_finite_difference_gradient(name, rng):
    kind = SHAPES[name]
    step = 1e-6
    for shape in _instances(kind, rng, 3):
        params = np.asarray(shape.params)
        for x in _points(rng, 40):
            fd = np.array(
                [(kind.sdf(x + step * e, params) - kind.sdf(x - step * e, params)) / (2 * step) for e in np.eye(3)]
            )
            if not 0.999 < np.linalg.norm(fd) < 1.001:
                continue  # a ridge of the SDF (equidistant from two faces): no gradient
            np.testing.assert_allclose(kind.grad(x, params), fd, atol=1e-5)


CLOSED_FORMS = [k for k in KINDS if SHAPES[k].closest_point(np.zeros((1, 3)), np.ones((1, 3))) is not None]


@pytest.mark.parametrize("name", CLOSED_FORMS)
def test_closed_form_closest_point_is_the_search_minimum(name, rng):
    kind = SHAPES[name]
    for shape in _instances(kind, rng, 3):
        params = np.asarray(shape.params)[None]
        a, b = _points(rng, 30)[:, None], _points(rng, 30)[:, None]
        s = kind.closest_point(a, b)
        d_search, _ = segment_argmin(lambda p, params=params: kind.sdf(p, params), a, b)
        d_closed = kind.sdf(a + s[..., None] * (b - a), params)
        assert np.all(d_closed <= d_search + 1e-9)
        np.testing.assert_allclose(d_closed, d_search, atol=1e-6)


SEGMENT_MINIMA = [
    k
    for k in KINDS
    if SHAPES[k].segment_min_symbolic(
        ca.SX.sym("a", 3),
        ca.SX.sym("b", 3),
        ca.SX.sym("p", len(_instances(SHAPES[k], np.random.default_rng(0), 1)[0].params)),
    )
    is not None
]


@pytest.mark.parametrize("name", SEGMENT_MINIMA)
def test_closed_form_segment_minimum_is_the_true_minimum(name, rng):
    """Where a kind's closed form says it is exact, it equals the minimum of the SDF over the
    segment found by dense sampling refined by a bounded scalar search, and the SDF at its s is
    that minimum; elsewhere (flag 0) the golden-section search runs instead. Segments: random,
    tiny, and parallel to an axis."""
    from scipy.optimize import minimize_scalar

    kind = SHAPES[name]
    a_s, b_s = ca.SX.sym("a", 3), ca.SX.sym("b", 3)
    exact_seen = 0
    for shape in _instances(kind, rng, 3):
        params = np.asarray(shape.params)
        value, s_min, exact = kind.segment_min_symbolic(a_s, b_s, ca.DM(params))
        f = ca.Function("segment_min", [a_s, b_s], [value, s_min, exact])
        A = _points(rng, 60)
        B = A + rng.normal(0.0, 0.3, A.shape)
        B[::6] = A[::6] + rng.normal(0.0, 1e-9, (10, 3))  # a near point
        B[1::6] = A[1::6] + 0.3 * np.eye(3)[rng.integers(0, 3, 10)]  # along an axis
        grid = np.linspace(0.0, 1.0, 1001)
        for a, b in zip(A, B, strict=True):
            d, s_at, flag = (float(x) for x in f(a, b))
            if flag < 0.5:
                continue
            assert 0.0 <= s_at <= 1.0  # a minimiser: the SDF there is the minimum
            assert float(kind.sdf((a + s_at * (b - a))[None], params[None])[0]) == pytest.approx(d, abs=1e-12)
            exact_seen += 1
            sdf = lambda s, a=a, b=b, p=params: float(kind.sdf((a + s * (b - a))[None], p[None])[0])  # noqa: E731
            vals = kind.sdf(a + grid[:, None] * (b - a), params[None])
            i = int(np.argmin(vals))
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
            truth = min(minimize_scalar(sdf, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13}).fun, vals[i])
            assert d == pytest.approx(truth, abs=1e-12), (a, b)
    assert exact_seen >= 10  # the closed form is exact for many of them


@pytest.mark.parametrize("name", KINDS)
def test_outline_lies_in_the_bounding_box_and_on_the_surface(name, rng):
    kind = SHAPES[name]
    for shape in _instances(kind, rng, 3):
        lines = shape.outline()
        assert lines and all(line.ndim == 2 and line.shape[1] == 3 and len(line) >= 2 for line in lines)
        pts = np.concatenate(lines)
        assert np.all(np.abs(pts) <= shape.half_extent() + 1e-12)
        # drawn on the surface: the SDF is 0 at every vertex of the outline
        np.testing.assert_allclose(kind.sdf(pts, np.asarray(shape.params)), 0.0, atol=1e-9)
        # the body's AABB holds the rotated outline
        body = Body.from_rpy("b", shape, (0.1, 0.2, 0.3), rng.uniform(-180, 180, 3))
        lo, hi = body.aabb()
        world_pts = pts @ np.asarray(body.rotation).T + np.asarray(body.position)
        assert np.all(world_pts >= lo - 1e-12) and np.all(world_pts <= hi + 1e-12)


def test_rounded_box_limits_are_the_box_and_the_sphere(rng):
    x = _points(rng)
    sharp = RoundedBox((0.3, 0.4, 0.5), 1e-12)
    np.testing.assert_allclose(
        RoundedBox.sdf(x, np.asarray(sharp.params)), Box.sdf(x, np.asarray(Box((0.3, 0.4, 0.5)).params)), atol=1e-11
    )
    ball = RoundedBox((0.4, 0.4, 0.4), 0.2)
    np.testing.assert_allclose(RoundedBox.sdf(x, np.asarray(ball.params)), Sphere.sdf(x, np.array([0.2])), atol=1e-12)
    with pytest.raises(redopt.ValueRangeError, match=r"^radius: expected at most half the shortest edge \(0.15 m\)"):
        RoundedBox((0.3, 0.4, 0.5), 0.2)


def _scene(tmp_path, bodies: list[dict]) -> str:
    data = {
        "name": "shapes",
        "q0_deg": [0, 30, 0, 60, 0, 45, 0],
        "duration": 0.3,
        "path": {"type": "segment", "start": [0.5, 0.3, 0.0], "end": [0.5, 0.2, 0.0], "duration": 0.3},
        "bodies": bodies,
    }
    path = tmp_path / "shapes.toml"
    path.write_text(tomli_w.dumps(data))
    return str(path)


def test_backends_are_named_by_their_registry_key():
    from redopt.geometry import BACKENDS

    assert {name: cls.name for name, cls in BACKENDS.items()} == {name: name for name in BACKENDS}


def _backends_agree(world: World) -> None:
    """The three backends' Distances on one world: the same record, the same numbers."""
    sdf, kernel, ref = SDFDistances(world), GeometryKernel(world), FCLDistances(world)
    for q in world.robot.random_configurations(np.random.default_rng(3), 15):
        D, G = sdf.distances(q), kernel.distances(q)
        np.testing.assert_allclose(G.distance, D.distance, atol=1e-12)
        # the kernel's closest point is exact where a closed form holds; numpy's golden-section
        # search brackets it to about 2.5e-5 of the segment's length (a flat minimum: the same distance)
        np.testing.assert_allclose(G.on_axis, D.on_axis, atol=1e-5)
        apart = np.flatnonzero(D.distance > 0.02)
        F = ref.distances(q, apart)
        np.testing.assert_allclose(F.distance[apart], D.distance[apart], atol=5e-3)
        assert np.all(np.isnan(F.distance[np.setdiff1d(np.arange(len(world.pairs)), apart)]))


def test_rounded_box_in_a_scenario_file_every_backend_and_a_run(tmp_path):
    path = _scene(
        tmp_path,
        [
            {
                "name": "crate",
                "shape": "rounded_box",
                "size": [0.2, 0.3, 0.25],
                "radius": 0.04,
                "position": [0.2, 0.5, 0.6],
            }
        ],
    )
    sc = redopt.load_scenario(path)
    assert isinstance(sc.world.bodies[0].shape, RoundedBox)
    _backends_agree(sc.world)
    run = redopt.simulate(sc, redopt.registry.make("qp"))
    assert run.status == "ok" and np.all(np.isfinite(run["distance"]))


def test_a_bad_rounded_box_is_one_line_naming_the_field(tmp_path):
    path = _scene(
        tmp_path,
        [{"name": "c", "shape": "rounded_box", "size": [0.2, 0.3, 0.25], "radius": 0.2, "position": [0.2, 0.5, 0.6]}],
    )
    with pytest.raises(redopt.ConfigError, match=r"bodies\[0\]\.radius: expected at most half the shortest edge"):
        redopt.load_scenario(path)


@pytest.fixture
def cube_kind():
    """A kind defined outside the package, registered for one test (the proof that a kind is one class)."""

    @dataclass(frozen=True)
    class _Cube(Shape):
        """A kind defined outside the package: a cube of ``edge`` [m] (the proof that a kind is one class)."""

        edge: float
        kind: ClassVar[str] = "test_cube"
        dimensions: ClassVar[tuple[Dimension, ...]] = (Dimension("edge"),)

        @property
        def params(self) -> tuple[float, ...]:
            return (self.edge / 2,)

        def half_extent(self) -> np.ndarray:
            return np.full(3, self.edge / 2)

        @staticmethod
        def sdf(p, params):
            return box_sdf(p, params[..., :1])

        @staticmethod
        def grad(p, params):
            return box_grad(p, params[..., :1])

        @staticmethod
        def sdf_symbolic(p, params):
            return box_sdf_symbolic(p, ca.vertcat(params[0], params[0], params[0]))

        def fcl_geometry(self):
            return fcl.Box(self.edge, self.edge, self.edge)

        def outline(self):
            return Box((self.edge,) * 3).outline()

    yield _Cube
    del SHAPES["test_cube"]  # undo the registration


def test_a_new_kind_needs_no_edit_elsewhere(tmp_path, cube_kind):
    path = _scene(
        tmp_path,
        [{"name": "c", "shape": "test_cube", "edge": 0.2, "position": [0.2, 0.5, 0.6], "rpy_deg": [10, 20, 30]}],
    )
    sc = redopt.load_scenario(path)
    _backends_agree(sc.world)
    # it is the box of equal edges, placed the same way
    box = World(sc.robot, (Body.from_rpy("c", Box((0.2, 0.2, 0.2)), (0.2, 0.5, 0.6), (10, 20, 30)),))
    for q in sc.robot.random_configurations(np.random.default_rng(5), 10):
        np.testing.assert_allclose(sc.world.distances(q).distance, box.distances(q).distance, atol=1e-12)
    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    np.testing.assert_allclose(np.asarray(sc.world.bodies[0].rotation), R, atol=1e-15)


def test_a_new_kind_runs_on_the_peers_and_in_the_viewer(tmp_path, cube_kind):
    """The same kind needs no edit in the pink and mink peers nor in the viewer: each takes the
    shape's own form (here the defaults: the convex hull of its outline, the cube itself)."""
    path = _scene(
        tmp_path,
        [{"name": "c", "shape": "test_cube", "edge": 0.2, "position": [0.35, 0.3, 0.6], "rpy_deg": [10, 20, 30]}],
    )
    world = redopt.load_scenario(path).world
    from redopt.viewer.scene import body_mesh

    mesh = body_mesh(world.bodies[0])
    assert np.allclose(np.abs(mesh.vertices), 0.1) and len(mesh.vertices) == 8  # the cube's corners, its frame
    qs = world.robot.random_configurations(np.random.default_rng(3), 6)
    ours = [world.distances(q).distance for q in qs]
    pin = pytest.importorskip("pinocchio")
    from solvers.peers.pink import pinocchio_models

    models = pinocchio_models(world)
    data, gdata = models.model.createData(), pin.GeometryData(models.collision_model)
    for q, d in zip(qs, ours, strict=True):
        pin.computeDistances(models.model, data, models.collision_model, gdata, q)
        apart = d > 1e-3
        theirs = np.array([r.min_distance for r in gdata.distanceResults])
        assert np.abs(theirs - d)[apart].max() < 2e-6  # coal's GJK tolerance
    mujoco = pytest.importorskip("mujoco")
    from solvers.peers.mink import mujoco_model

    model = mujoco_model(world)
    mdata, fromto = mujoco.MjData(model), np.zeros(6)
    pairs = [(model.geom(world.robot.links[li].name).id, model.geom("c").id) for li, _ in world.pairs]
    for q, d in zip(qs, ours, strict=True):
        mdata.qpos[:] = q
        mujoco.mj_kinematics(model, mdata)
        theirs = np.array([mujoco.mj_geomDistance(model, mdata, a, b, 10.0, fromto) for a, b in pairs])
        apart = d > 1e-3
        assert np.abs(theirs - d)[apart].max() < 1e-5
