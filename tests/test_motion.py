"""Dynamic scenes (moving and emerging bodies): poses against their closed forms, distances of a
moving body against the same body placed statically, what resolvers may see, static scenes
unchanged, the new metrics and hostile input. Short runs only (the whole file: a few seconds)."""

from __future__ import annotations

import copy
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import redopt
from redopt import registry
from redopt.errors import ConfigError
from redopt.geometry import Body, Box, Cylinder, GeometryKernel, Sphere, World
from redopt.geometry.fcl_distances import FCLDistances
from redopt.geometry.motion import Motion
from redopt.metrics import body_scores, metrics
from redopt.resolver import Command, Observation, Resolver
from redopt.run import STEP_ARRAY_NAMES
from redopt.scenario import scenario_file, scenario_from_dict
from redopt.sensing import PARK
from redopt.trajectory import Segment, Trajectory


def _data(name: str) -> dict:
    return tomllib.loads(scenario_file(name).read_text())


def _scene(data: dict, **top) -> redopt.Scenario:
    return scenario_from_dict({**copy.deepcopy(data), **top}, "dyn.toml")


# -- poses: closed forms -------------------------------------------------------------------------


def test_constant_velocity_and_rotation_rate_poses():
    w = np.array([0.0, 0.3, -0.2])
    b = Body("b", Sphere(0.1), (0.5, 0.1, 0.4), motion=Motion(velocity=(0.1, -0.2, 0.05), angular_velocity=tuple(w)))
    R0 = np.asarray(b.rotation)
    for t in (0.0, 0.7, 3.3):
        c, R = b.pose_at(t)
        np.testing.assert_allclose(c, np.array([0.5, 0.1, 0.4]) + t * np.array([0.1, -0.2, 0.05]), atol=1e-15)
        angle = np.linalg.norm(w) * t
        axis = w / np.linalg.norm(w)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rodrigues = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        np.testing.assert_allclose(R, rodrigues @ R0, atol=1e-12)
        np.testing.assert_allclose(b.velocity_at(t), [0.1, -0.2, 0.05])


def test_path_motion_poses_follow_the_path_with_its_start_time():
    traj = Trajectory(Segment((0.4, -0.2, 0.5), (0.4, 0.2, 0.5)), 4.0, "linear")
    b = Body("b", Sphere(0.05), (0.4, -0.2, 0.5), motion=Motion(path=traj, start=1.0))
    np.testing.assert_allclose(b.pose_at(0.0)[0], [0.4, -0.2, 0.5])  # held before the start
    np.testing.assert_allclose(b.pose_at(1.0)[0], [0.4, -0.2, 0.5])
    np.testing.assert_allclose(b.pose_at(3.0)[0], [0.4, 0.0, 0.5], atol=1e-15)  # half way, linear
    np.testing.assert_allclose(b.pose_at(9.0)[0], [0.4, 0.2, 0.5])  # held at the end
    np.testing.assert_allclose(b.velocity_at(3.0), [0.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(b.velocity_at(0.5), 0.0)


def test_a_scenario_body_with_a_path_or_velocity_loads_as_its_motion():
    data = _data("straight")
    data["duration"] = 0.3
    data["bodies"][1] = {
        "name": "ball",
        "shape": "sphere",
        "radius": 0.04,
        "start_time": 0.1,
        "visible_from": 0.2,
        "angular_velocity_deg": [0, 0, 90],
        "path": {"type": "segment", "start": [0.3, 0.3, 0.6], "end": [0.3, 0.0, 0.6], "duration": 2.0},
    }
    sc = _scene(data)
    ball = sc.world.bodies[1]
    assert sc.dynamic and ball.visible_from == 0.2 and ball.position == (0.3, 0.3, 0.6)
    np.testing.assert_allclose(ball.pose_at(1.1)[0], Trajectory(ball.motion.path.path, 2.0).position(1.0))
    np.testing.assert_allclose(ball.pose_at(1.0)[1], Rotation.from_euler("z", 90, degrees=True).as_matrix(), atol=1e-12)


# -- distances of a moving body = the same body placed statically -------------------------------


def _moving_world() -> tuple[World, World]:
    robot = redopt.presets.pa10()
    moving = (
        Body("box", Box((0.2, 0.3, 0.2)), (0.5, -0.3, 0.3), role="target"),
        Body.from_rpy("post", Cylinder(0.04, 0.5), (0.4, 0.3, 0.4), (10, 0, 0), motion=Motion(velocity=(0, -0.05, 0))),
        Body(
            "ball", Sphere(0.06), (0.2, 0.3, 0.8), motion=Motion(velocity=(0.02, 0, -0.03), angular_velocity=(0, 1, 0))
        ),
    )
    return World(robot, moving, "moving"), World(robot, moving[:1] + tuple(b.at(0.0) for b in moving[1:]), "static")


def test_moving_body_distances_match_the_static_body_placed_there(rng):
    world, _ = _moving_world()
    robot = world.robot
    for t in (0.0, 1.5, 4.0):
        bodies = []
        for b in world.bodies:  # each body built afresh, static, at its closed-form pose at t
            c = np.asarray(b.position) + t * np.asarray(b.motion.velocity if b.motion else (0, 0, 0))
            w = np.asarray(b.motion.angular_velocity if b.motion else (0, 0, 0))
            R = Rotation.from_rotvec(w * t).as_matrix() @ np.asarray(b.rotation)
            bodies.append(Body(b.name, b.shape, tuple(c), tuple(map(tuple, R)), b.role))
        static = World(robot, tuple(bodies), "placed")
        q = robot.random_configurations(rng, 1)[0]
        np.testing.assert_allclose(world.at(t).distances(q).distance, static.distances(q).distance, atol=1e-12)
        placed = world.placed(world.poses_at(t)).distances(q).distance
        np.testing.assert_allclose(placed, static.distances(q).distance, atol=1e-12)
        fcl_moving = FCLDistances(world).distances(q, poses=world.poses_at(t)).distance
        np.testing.assert_allclose(fcl_moving, FCLDistances(static).distances(q).distance, atol=1e-9)
        np.testing.assert_allclose(fcl_moving, static.distances(q).distance, atol=1e-4)  # FCL vs exact SDF


def test_kernel_takes_poses_as_parameters_and_matches_the_static_kernel(rng):
    world, static0 = _moving_world()
    kernel = GeometryKernel(world, compile=False)
    batch = GeometryKernel(world, batch=3, compile=False)
    assert kernel.dynamic and not GeometryKernel(static0, compile=False).dynamic
    Q = robot_q = world.robot.random_configurations(rng, 3)
    for t in (0.0, 2.0):
        placed = World(world.robot, world.at(t).bodies, "placed")  # static: poses compiled in
        ref = GeometryKernel(placed, compile=False)
        for q in robot_q:
            got = kernel(q, world.poses_at(t))
            want = ref(q)
            np.testing.assert_allclose(got.distance, want.distance, atol=1e-12)
            np.testing.assert_allclose(got.distance_gradient, want.distance_gradient, atol=1e-12)
            np.testing.assert_allclose(got.distance, placed.distances_batch(q, method="analytic"), atol=1e-12)
    # a batch with one set of poses per configuration
    P = np.stack([world.poses_at(t) for t in (0.0, 1.0, 2.0)])
    d = batch(Q, P).distance.copy()
    for i, t in enumerate((0.0, 1.0, 2.0)):
        np.testing.assert_allclose(d[i], world.at(t).distances_batch(Q[i], method="analytic"), atol=1e-12)
    # without poses: the world's own (t = 0)
    np.testing.assert_allclose(kernel(Q[0]).distance, static0.distances_batch(Q[0], method="analytic"), atol=1e-12)
    with pytest.raises(redopt.errors.ValueRangeError, match="poses"):
        GeometryKernel(static0, compile=False)(Q[0], world.poses_at(0.0))


# -- what a resolver sees -----------------------------------------------------------------------


class _Spy(Resolver):
    name = "spy"
    stochastic = False

    def reset(self, scenario, rng):
        super().reset(scenario, rng)
        self.seen: list[Observation] = []

    def step(self, obs):
        self.seen.append(obs)
        return Command(qdot=np.zeros(obs.robot.dof))


def test_resolvers_never_see_a_body_before_it_is_visible():
    data = _data("emerging")
    data["duration"] = 4.5
    data["h"] = 0.09
    data["bodies"][1]["visible_from"] = 1.0  # the pole: from t = 1 s
    data["bodies"][1]["velocity"] = [0.0, 0.0, 0.01]
    sc = _scene(data)
    spy = _Spy()
    run = redopt.simulate(sc, spy)
    post = 2
    assert all(b.motion is None for b in spy.scenario.world.bodies)  # reset: no motions
    assert spy.scenario.world.bodies[post].position == PARK and spy.scenario.world.bodies[1].position == PARK
    appeared = None
    for k, obs in enumerate(spy.seen):
        true_world = sc.world.at(obs.t)
        for i in (1, post):
            shown = obs.world.bodies[i]
            assert bool(obs.visible[i]) == (shown.position != PARK)
            assert np.array_equal(obs.body_poses[i, :, 3], shown.position)
            if obs.visible[i]:
                assert shown.position == true_world.bodies[i].position
            else:
                assert not np.any(obs.body_velocity[i]) and shown.motion is None
        assert bool(obs.visible[1]) == (obs.t >= 1.0)
        if obs.visible[post] and appeared is None:
            appeared = k
        if appeared is not None:
            assert obs.visible[post]  # once seen, tracked
    # the post appears when the view box (0.3 m ahead of the hand, +y) overlaps it; hand held at y = -0.3
    assert appeared is None  # the spy never moves the hand: the camera never reaches it
    np.testing.assert_allclose(spy.seen[-1].body_velocity[1], [0, 0, 0.01], atol=1e-12)
    assert not run.arrays["body/visible"][:, post].any() and run.arrays["body/visible"][-1, 1]
    # the log is the truth: the distances of the true scene, hidden bodies included
    k = len(spy.seen) - 1
    want = sc.world.at(run["t"][k]).distances(run["q"][k]).distance
    np.testing.assert_array_equal(run["distance"][k], want)


def test_the_post_of_emerging_appears_when_the_camera_area_reaches_it(pinv_emerging):
    run = pinv_emerging
    names = list(run.arrays["body/names"])
    vis = run.arrays["body/visible"][:, names.index("post")]
    k = int(np.argmax(vis))
    assert 0 < k and vis[k:].all() and not vis[:k].any()
    hand_y = run["hand"][k, 1]
    assert hand_y + 0.3 >= 0.12 > run["hand"][k - 1, 1] + 0.3  # the view box's far side reached the post's face


@pytest.fixture(scope="module")
def pinv_emerging() -> redopt.Run:
    """pinv on emerging, to t = 7.5 s (past its collision with the post), at h = 0.06 s."""
    return redopt.simulate(_scene(_data("emerging"), h=0.06, duration=7.5), registry.make("pinv"))


def test_metrics_score_each_body_from_its_appearance(pinv_emerging):
    run = pinv_emerging
    m = metrics(run)
    score = body_scores(run)["post"]
    cols = [k for k, p in enumerate(run.pair_names) if p.endswith("/post")]
    k0 = int(np.argmax(run.arrays["body/visible"][:, list(run.arrays["body/names"]).index("post")]))
    after = run["distance"][k0:, cols].min(axis=1)
    assert score["appeared"] == pytest.approx(run["t"][k0])
    assert m["clearance_post_m"] == m["dynamic_clearance_m"] == pytest.approx(after.min())
    assert m["collision_steps_post"] == m["dynamic_collision_steps"] == int(np.sum(after <= 0)) > 0
    assert m["appearance_to_closest_s"] == pytest.approx(run["t"][k0 + int(np.argmin(after))] - run["t"][k0])
    static = metrics(redopt.simulate(_short("straight"), registry.make("pinv")))
    assert np.isnan(static["dynamic_clearance_m"]) and static["dynamic_collision_steps"] == 0


# -- static scenes unchanged ----------------------------------------------------------------------


def _short(name: str, **over) -> redopt.Scenario:
    data = _data(name)
    data["duration"] = 0.45
    return _scene(data, **over)


@pytest.mark.parametrize("resolver", ["pinv", "gradient", "multipreview"])
def test_a_static_scene_runs_identically_through_the_dynamic_path(resolver):
    """straight as shipped (the static path) and with its pole given velocity = [0, 0, 0] (every
    step through the dynamic path: bodies placed, observations built from poses): the same numbers.
    The numpy evaluation on both sides: a dynamic scene has no compiled GA or gradient kernel, and
    the compiled one agrees with numpy to round-off only (tests/test_amsi_kernel.py)."""
    static = _short("straight")
    data = _data("straight")
    data["duration"] = 0.45
    data["bodies"][1]["velocity"] = [0.0, 0.0, 0.0]
    moving = _scene(data)
    assert not static.dynamic and moving.dynamic
    kw = {} if resolver == "pinv" else {"kernel": "numpy"}
    a = redopt.simulate(static, registry.make(resolver, **kw), seed=3)
    b = redopt.simulate(moving, registry.make(resolver, **kw), seed=3)
    assert a.status == b.status == "ok" and a.steps == b.steps == 15
    for name in STEP_ARRAY_NAMES:
        if name not in ("compute_time", "compute_cpu"):
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for name in a.info:
        np.testing.assert_array_equal(a.info[name], b.info[name], err_msg=name)
    assert not any(k.startswith("body/") for k in a.arrays)


@pytest.mark.parametrize("resolver", ["gradient", "multipreview", "predictive"])
def test_the_compiled_default_resolvers_run_a_dynamic_scene(resolver):
    """Their compiled kernels have a static scene's bodies baked in: on a dynamic scene they take
    the numpy path (the bodies as seen at t), with the defaults as a suite runs them."""
    moving = _short("emerging")
    run = redopt.simulate(moving, registry.make(resolver), seed=0)
    assert run.status == "ok" and run.steps == 15, run.reason


def test_a_static_scene_hands_resolvers_the_plain_observation():
    spy = _Spy()
    sc = _short("straight")
    redopt.simulate(sc, spy, max_periods=2)
    assert spy.scenario is sc and spy.seen[0].world is sc.world
    assert spy.seen[0].body_poses is None and not spy.seen[0].dynamic and spy.seen[0].pair_velocity() is None


# -- hostile input --------------------------------------------------------------------------------


def _body_error(**fields) -> str:
    data = _data("straight")
    data["bodies"][1].update(fields)
    with pytest.raises(ConfigError) as e:
        scenario_from_dict(data, "dyn.toml")
    text = str(e.value)
    assert "\n" not in text and text.startswith("dyn.toml: ")
    return text


@pytest.mark.parametrize(
    ("fields", "expected"),
    [
        ({"velocity": [0, 0]}, "bodies[1].velocity: expected 3 numbers"),
        ({"velocity": [0, 11, 0]}, "bodies[1].velocity: expected numbers in [-10, 10] m/s"),
        ({"velocity": [8, 8, 0]}, "bodies[1].velocity: expected a speed of at most 10 m/s"),
        ({"velocity": [0, "x", 0]}, "bodies[1].velocity: expected a list of numbers"),
        ({"velocity": [0, float("nan"), 0]}, "bodies[1].velocity: expected finite numbers"),
        ({"velocity": [0, 10, 0]}, "bodies[1].velocity: the body would be"),
        ({"velocity": [0, 0.1, 0], "path": {}}, "bodies[1].path: give either velocity"),
        (
            {"path": {"type": "segment", "start": [0, 0, 1], "end": [0, 0, 2], "duration": 1}},
            "bodies[1].position: a body with a path",
        ),
        ({"start_time": 1.0}, "bodies[1].start_time: applies only to a body with a path"),
        ({"visible_from": -1}, "bodies[1].visible_from: expected a number >= 0"),
        ({"visible_from": 1e9}, "bodies[1].visible_from: expected a number <= 3600 s"),
        ({"visible_from": "soon"}, "bodies[1].visible_from: expected a number"),
        ({"angular_velocity_deg": [0, 0, 1000]}, "bodies[1].angular_velocity_deg: expected numbers in"),
        ({"angular_velocity_deg": [600, 600, 0]}, "bodies[1].angular_velocity_deg: expected a rate of at most 720"),
        ({"velocity": [0, 0, 0], "speed": 1}, "unknown key(s) ['speed'] in bodies[1]"),
    ],
)
def test_bad_motion_fields_give_one_clear_line(fields, expected):
    assert expected in _body_error(**fields)


def test_bad_body_path_fields_name_the_path_field():
    bad_point = {"type": "segment", "start": [0, 0, 1e3], "end": [0, 0, 1], "duration": 1}
    data = _data("straight")
    body = data["bodies"][1]
    del body["position"]
    for path, expected in [
        (bad_point, "bodies[1].path.start: expected numbers in [-100, 100] m"),
        ({"type": "waypoints", "points": [[0, 0, 1], [0, 0, 1]], "duration": 1}, "bodies[1].path: waypoints.points"),
        ({"type": "spiral", "duration": 1}, "bodies[1].path.type: "),
        ({"type": "segment", "start": [0, 0, 1], "end": [0, 0, 1.5], "duration": -1}, "bodies[1].path.duration"),
        ({"type": "waypoints", "points": [[0, 0, 1]] * 1001, "duration": 1}, "bodies[1].path.points: expected at most"),
        ({"type": "segment", "start": [0, 0, 1], "end": [0, 0, 1.5], "duration": 1, "t": 2}, "in bodies[1].path"),
        # 2000 m/s along a path of its own: the bound a constant velocity has (10 m/s) holds here too
        (
            {"type": "segment", "start": [0, 0, 1], "end": [50, 0, 1], "duration": 0.025},
            "bodies[1].path: expected a body moving at most 10 m/s",
        ),
    ]:
        body["path"] = path
        with pytest.raises(ConfigError) as e:
            scenario_from_dict(copy.deepcopy(data), "dyn.toml")
        assert expected in str(e.value) and "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize(
    ("sensing", "expected"),
    [
        ({"type": "radar"}, "sensing.type: "),
        ({"type": "range"}, "sensing.range: required field is missing"),
        ({"type": "range", "range": -1}, "sensing.range: expected a number > 0"),
        ({"type": "range", "range": 1e6}, "sensing.range: expected a number <= 10 m"),
        ({"type": "view", "size": [0.1, 0, 0.1]}, "sensing.size: expected edge lengths > 0"),
        ({"type": "view", "size": [0.1, 0.1]}, "sensing.size: expected 3 numbers"),
        ({"type": "view", "size": [0.1, 0.1, 0.1], "offset": [0, 0, 99]}, "sensing.offset: expected numbers in"),
        ({"type": "view", "size": [0.1, 0.1, 0.1], "range": 1}, "unknown key(s) ['range'] in sensing"),
        ({"type": "range", "range": 0.3, "bodies": ["pol"]}, "sensing.bodies: unknown body 'pol'"),
        ({"type": "range", "range": 0.3, "bodies": "pole"}, "sensing.bodies: expected a list of strings"),
        ("near", "sensing: expected a table"),
    ],
)
def test_bad_sensing_gives_one_clear_line(sensing, expected):
    data = _data("straight")
    data["sensing"] = sensing
    with pytest.raises(ConfigError) as e:
        scenario_from_dict(data, "dyn.toml")
    assert expected in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_range_sensing_shows_a_body_once_the_hand_is_within_range():
    data = _data("straight")
    data["duration"] = 0.6
    data["sensing"] = {"type": "range", "range": 0.3}
    sc = _scene(data)
    spy = _Spy()
    redopt.simulate(sc, spy, max_periods=2)
    hand = sc.robot.hand_position(sc.q0)
    d = sc.world.point_distances(hand[None], np.array([1]))[0][0]
    assert bool(spy.seen[0].visible[1]) == (d <= 0.3) and spy.seen[0].visible[0]  # the target: not covered
    data["sensing"]["range"] = float(d) + 0.01
    spy = _Spy()
    redopt.simulate(_scene(data), spy, max_periods=1)
    assert spy.seen[0].visible[1]


# -- resolvers' use of motion ---------------------------------------------------------------------


def test_qp_dampers_add_the_obstacle_velocity_along_the_normal(rng):
    import casadi as ca

    from solvers.qp.collision_dampers import INACTIVE_BOUND, CollisionDampers

    K, n = 4, 3
    unit = rng.normal(size=(K, 3, 3))
    unit /= np.linalg.norm(unit, axis=-1, keepdims=True)
    distance = np.array([0.02, 0.5, 0.05, 0.01])
    end_distance = np.array([[0.03, 0.6], [0.5, 0.5], [0.08, 0.2], [0.01, 0.02]])
    grad, end_grad = rng.normal(size=(K, n)), rng.normal(size=(K, 2, n))
    geo = SimpleNamespace(normal=unit[:, 0], end_normal=unit[:, 1:])
    sym = {
        "distance": ca.DM(distance),
        "end_distance": ca.DM(end_distance),
        "distance_gradient": ca.DM(grad),
        "start_gradient": ca.DM(end_grad[:, 0]),
        "end_gradient": ca.DM(end_grad[:, 1]),
    }
    rows, bound, active = (np.asarray(x) for x in CollisionDampers.symbolic(sym, 0.1, 0.005, 0.5))
    # the rows by hand: closest points, then starts, then ends; active below d_i = 0.1 m
    d = np.concatenate([distance, end_distance[:, 0], end_distance[:, 1]])
    on = d < 0.1
    np.testing.assert_array_equal(active.ravel(), on.astype(float))
    np.testing.assert_allclose(rows, -np.concatenate([grad, end_grad[:, 0], end_grad[:, 1]]) * on[:, None], atol=0)
    np.testing.assert_allclose(bound.ravel(), np.where(on, np.maximum(0.5 * (d - 0.005) / 0.095, -0.5), 1e9))
    dampers = CollisionDampers(K, n, 0, influence=0.1, safety=0.005, gain=0.5)
    G0, h0 = (x.copy() for x in dampers.compute(rows, bound.ravel(), active.ravel())[:2])
    v = rng.normal(size=(K, 3)) * 0.1
    G1, h1, act = (x.copy() for x in dampers.compute(rows, bound.ravel(), active.ravel(), geo, v))
    normals = np.concatenate([unit[:, 0], unit[:, 1], unit[:, 2]])  # rows: closest point, starts, ends
    expected = np.where(act, h0 + np.einsum("ki,ki->k", normals, np.concatenate([v, v, v])), INACTIVE_BOUND)
    np.testing.assert_array_equal(act, on)
    np.testing.assert_array_equal(G1, G0)
    np.testing.assert_allclose(h1, expected, atol=1e-15)


def test_mpc_predicts_seen_bodies_with_their_measured_velocity():
    from solvers.mpc import predicted_poses

    data = _data("crossing")
    data["duration"] = 0.12
    spy = _Spy()
    redopt.simulate(_scene(data), spy)
    obs = spy.seen[-1]
    P = predicted_poses(obs, 0.06, 4)  # the stages of MPC(horizon=4) (dt = steps_per_interval h)
    ball = [b.name for b in obs.world.bodies].index("ball")
    np.testing.assert_allclose(obs.body_velocity[ball], [0, -0.1, 0], atol=1e-12)
    for k in range(4):
        np.testing.assert_allclose(P[k, ball, :, 3], data_ball_at(obs.t + 0.06 * (k + 1)), atol=1e-12)
        np.testing.assert_array_equal(P[k, 0], obs.body_poses[0])  # the static drum stays


def data_ball_at(t: float) -> np.ndarray:
    return np.array([0.48, 0.52, 0.545]) + t * np.array([0.0, -0.1, 0.0])


@pytest.mark.parametrize("peer", ["mink", "pink"])
def test_peers_place_the_bodies_where_they_are_seen(peer):
    """mink's mocap bodies and pink's collision objects follow the observation: their distance of
    the forearm to the moving ball is ours (the ball moved 0.6 m/s x 0.1 s from where reset saw it)."""
    cls = registry.get(peer)
    if cls.missing_requirements():
        pytest.skip(f"{peer} is not installed")
    data = _data("crossing")
    data["bodies"][2].update(position=[0.48, 0.12, 0.545], velocity=[0.0, -0.6, 0.0])
    data["duration"] = 0.12
    resolver = registry.make(peer)
    seen = []
    solve = resolver.solve

    def spy(obs):
        out = solve(obs)
        k = list(obs.world.pairs.names).index("forearm/ball")
        if peer == "mink":
            import mujoco

            model, mdata = resolver.model, resolver.configuration.data
            ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("forearm", "ball")]
            theirs = mujoco.mj_geomDistance(model, mdata, ids[0], ids[1], 1.0, None)
        else:
            theirs = resolver.configuration.collision_data.distanceResults[k].min_distance
        seen.append((theirs, obs.world.distances(obs.q).distance[k]))
        return out

    resolver.solve = spy
    redopt.simulate(_scene(data), resolver)
    assert len(seen) == 4
    np.testing.assert_allclose([a for a, _ in seen], [b for _, b in seen], atol=1e-5)
    assert seen[-1][1] < seen[0][1] - 0.03  # the ball came 4.6 cm closer: the peers saw it move


def test_a_static_scene_gives_the_arrays_it_gave_before_dynamic_scenes():
    """pinv's first 40 periods on straight and panda_pick, as the code before dynamic scenes
    existed (commit 7c7d788) computed them (tests/data/static_pinv_before_dynamic.npz, written by
    ``redopt.simulate(load_scenario(scene), make("pinv"), max_periods=40)`` there), to round-off:
    another numpy or CPU than the one that stored them differs by an ulp (5.6e-16 rad was seen), a
    changed computation by far more."""
    from pathlib import Path

    with np.load(Path(__file__).parent / "data" / "static_pinv_before_dynamic.npz") as ref:
        for scene in ("straight", "panda_pick"):
            run = redopt.simulate(redopt.load_scenario(scene), registry.make("pinv"), max_periods=40)
            for key in ("q", "qdot", "hand", "target", "distance"):
                np.testing.assert_allclose(
                    run[key], ref[f"{scene}/{key}"], rtol=1e-12, atol=1e-13, err_msg=f"{scene} {key}"
                )
