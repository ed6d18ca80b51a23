"""The peers (solvers/peers): pink, mink and drake on models built from our robot and world.

Each model's hand pose and Jacobian against ours; each model's link-body distances against ours;
the mapping of our task onto each library's (one step on a free scene); short runs that track and
keep clear; and what the registry, ``redopt list``, ``redopt run`` and the suites do when a peer's
library is missing (simulated by patching ``redopt.resolver.installed``).
"""

from __future__ import annotations

import io
import re
import tomllib
from contextlib import redirect_stdout
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest
from conftest import Needy

import redopt
from redopt import registry
from redopt.bench.suite_file import suite_from_dict
from redopt.compiled import notes_to
from redopt.errors import ConfigError
from redopt.metrics import metrics
from redopt.resolver import Observation, Resolver
from redopt.simulate import observe
from solvers.peers import Drake, Mink, Pink
from solvers.peers.shared import PEERS_INSTALL, QP_DEFAULTS
from solvers.pinv import Pinv

ROOT = Path(__file__).resolve().parents[1]
PEERS = (Pink, Mink, Drake)
FK_TOL = 1e-12


def _configs(robot: redopt.Robot, count: int = 6) -> np.ndarray:
    return robot.random_configurations(np.random.default_rng(7), count)


# -- the models: forward kinematics and Jacobians ---------------------------------------------------
@pytest.mark.parametrize("preset", ["pa10", "panda"])
def test_pinocchio_model_matches_our_kinematics(preset):
    pin = pytest.importorskip("pinocchio")
    from solvers.peers.pink import pinocchio_models

    robot = getattr(redopt, preset)()
    models = pinocchio_models(redopt.World(robot, ()))
    model, data = models.model, models.model.createData()
    frame = model.getFrameId(models.hand)
    for q in _configs(robot):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert np.abs(data.oMf[frame].homogeneous - robot.hand_pose(q)).max() < FK_TOL
        assert np.abs(J - robot.hand_jacobian(q, rows="pose")).max() < FK_TOL


@pytest.mark.parametrize("preset", ["pa10", "panda"])
def test_mujoco_model_matches_our_kinematics_and_limits(preset):
    mujoco = pytest.importorskip("mujoco")
    from solvers.peers.mink import mujoco_model

    robot = getattr(redopt, preset)()
    model = mujoco_model(redopt.World(robot, ()))
    data = mujoco.MjData(model)
    hand = model.body("hand").id
    # radians (not degrees), every joint limited: our limits
    np.testing.assert_allclose(model.jnt_range, np.c_[robot.lower, robot.upper], rtol=0, atol=1e-15)
    assert model.jnt_limited.all()
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for q in _configs(robot):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacBody(model, data, jacp, jacr, hand)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = data.xmat[hand].reshape(3, 3), data.xpos[hand]
        assert np.abs(T - robot.hand_pose(q)).max() < FK_TOL
        assert np.abs(np.vstack([jacp, jacr]) - robot.hand_jacobian(q, rows="pose")).max() < FK_TOL


@pytest.mark.parametrize("preset", ["pa10", "panda"])
def test_drake_plant_matches_our_kinematics(preset):
    pytest.importorskip("pydrake")
    from pydrake.multibody.tree import JacobianWrtVariable

    from solvers.peers.drake import drake_plant

    robot = getattr(redopt, preset)()
    d = drake_plant(robot)
    world = d.plant.world_frame()
    for q in _configs(robot):
        d.plant.SetPositions(d.context, q)
        T = d.plant.CalcRelativeTransform(d.context, world, d.hand).GetAsMatrix4()
        J = d.plant.CalcJacobianSpatialVelocity(d.context, JacobianWrtVariable.kV, d.hand, np.zeros(3), world, world)
        assert np.abs(T - robot.hand_pose(q)).max() < FK_TOL
        assert np.abs(np.vstack([J[3:], J[:3]]) - robot.hand_jacobian(q, rows="pose")).max() < FK_TOL


# -- the models: distances ---------------------------------------------------------------------------
def _scene_configs(sc: redopt.Scenario) -> list[np.ndarray]:
    return [sc.q0, *_configs(sc.robot, 3)]


def test_coal_distances_match_ours(cluttered):
    pin = pytest.importorskip("pinocchio")
    from solvers.peers.pink import pinocchio_models

    models = pinocchio_models(cluttered.world)
    model, geometry = models.model, models.collision_model
    data, gdata = model.createData(), pin.GeometryData(geometry)
    assert len(geometry.collisionPairs) == len(cluttered.world.pairs)
    for q in _scene_configs(cluttered):
        pin.computeDistances(model, data, geometry, gdata, q)
        theirs = np.array([r.min_distance for r in gdata.distanceResults])
        assert np.abs(theirs - cluttered.world.distances(q).distance).max() < 2e-6  # coal's GJK tolerance


def test_mujoco_distances_match_ours(cluttered):
    mujoco = pytest.importorskip("mujoco")
    from solvers.peers.mink import mujoco_model

    world = cluttered.world
    model = mujoco_model(world)
    data, fromto = mujoco.MjData(model), np.zeros(6)
    geoms = [
        (model.geom(world.robot.links[li].name).id, model.geom(world.bodies[bi].name).id) for li, bi in world.pairs
    ]
    for q in _scene_configs(cluttered):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        theirs = np.array([mujoco.mj_geomDistance(model, data, a, b, 10.0, fromto) for a, b in geoms])
        assert np.abs(theirs - world.distances(q).distance).max() < 1e-6


@pytest.mark.parametrize("kind", ["pink", "mink"])
def test_rounded_box_distances_match_ours(kind):
    """A rounded box (no such shape in MuJoCo or coal): coal's swept-sphere box is exact, MuJoCo's
    mesh hull of the corner spheres lies within r (1 - cos(pi / 16)) inside it."""
    pytest.importorskip("pinocchio" if kind == "pink" else "mujoco")
    robot = redopt.pa10()
    body = redopt.Body("rounded", redopt.RoundedBox((0.2, 0.3, 0.1), 0.04), (0.5, 0.1, 0.4))
    world = redopt.World(robot, (body,))
    if kind == "pink":
        import pinocchio as pin

        from solvers.peers.pink import pinocchio_models

        models = pinocchio_models(world)
        data, gdata = models.model.createData(), pin.GeometryData(models.collision_model)

        def distances(q: np.ndarray) -> np.ndarray:
            pin.computeDistances(models.model, data, models.collision_model, gdata, q)
            return np.array([r.min_distance for r in gdata.distanceResults])

        tol = 2e-6
    else:
        import mujoco

        from solvers.peers.mink import mujoco_model

        model = mujoco_model(world)
        mdata, fromto = mujoco.MjData(model), np.zeros(6)

        def distances(q: np.ndarray) -> np.ndarray:
            mdata.qpos[:] = q
            mujoco.mj_kinematics(model, mdata)
            pairs = [(model.geom(robot.links[li].name).id, model.geom(body.name).id) for li, _ in world.pairs]
            return np.array([mujoco.mj_geomDistance(model, mdata, a, b, 10.0, fromto) for a, b in pairs])

        tol = 0.04 * (1 - np.cos(np.pi / 16)) + 1e-6
    for q in _configs(robot, 3):
        ours = world.distances(q).distance
        theirs = distances(q)
        assert np.all(theirs >= ours - 1e-6) and np.abs(theirs - ours).max() < tol


# -- the task mapping ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mid_path(straight) -> Observation:
    """The observation at t = 5 s of straight (the path's top speed, 0.11 m/s), the hand on the path."""
    run = redopt.simulate(straight, Pinv(), max_periods=167)
    return observe(straight, float(run["t"][-1]), run["q"][-1], run["q"][-1])


def _one_step(cls: type[Resolver], sc: redopt.Scenario, obs: Observation, **params: object) -> np.ndarray:
    peer = cls(**params)
    peer.reset(sc, np.random.default_rng(0))
    qdot, active = peer.solve(obs)  # type: ignore[attr-defined]
    assert qdot is not None and active == 0
    return qdot


def test_task_mapping_drake_is_our_law(straight, mid_path):
    """drake gets our task velocity itself: J q_dot = v, and the least-norm q_dot is pinv's."""
    pytest.importorskip("pydrake")
    robot, obs = straight.robot, mid_path
    v = obs.target_velocity + straight.kp * (obs.target - robot.hand_position(obs.q))
    qdot = _one_step(Drake, straight, obs)
    J = robot.hand_jacobian(obs.q)
    assert np.abs(J @ qdot - v).max() < 1e-9
    assert np.abs(qdot - np.linalg.pinv(J) @ v).max() < 1e-8


@pytest.mark.parametrize("cls", [Pink, Mink], ids=["pink", "mink"])
def test_task_mapping_frame_task_gives_our_task_velocity(cls, straight, mid_path):
    """alpha = Kp h and the target r_d + dr_d / Kp: alpha e / h = v. mink's step meets it to 2e-6 of
    |v|; pink's frame-task Jacobian (pinocchio's Jlog6) adds 1/2 rho x omega to the linear rows
    (rho = target - hand, omega the hand's angular velocity), 1 % of |v| here, and meets it with
    that term to the same 2e-6."""
    pytest.importorskip(cls.requires[0])
    robot, obs = straight.robot, mid_path
    hand = robot.hand_position(obs.q)
    v = obs.target_velocity + straight.kp * (obs.target - hand)
    rho = obs.target + obs.target_velocity / straight.kp - hand
    qdot = _one_step(cls, straight, obs, collisions=False, damping=1e-12)
    J6 = robot.hand_jacobian(obs.q, rows="pose")
    residual, coupling = J6[:3] @ qdot - v, 0.5 * np.cross(rho, J6[3:] @ qdot)
    speed = np.linalg.norm(v)
    if cls is Pink:
        assert np.linalg.norm(coupling) > 5e-3 * speed  # the term is there, and it is the whole difference
        residual = residual - coupling
    assert np.linalg.norm(residual) < 2e-6 * speed


def test_task_mapping_pose_target_rotation():
    """A pose task's target rotation is R_d advanced by omega_d / Kp; a position task's the hand's own."""
    from scipy.spatial.transform import Rotation

    from solvers.peers.shared import frame_target

    sc = redopt.load_scenario("straight")
    obs = observe(sc, 2.0, sc.q0, sc.q0)
    R_hand = sc.robot.hand_pose(sc.q0)[:3, :3]
    plain = frame_target(obs, 10.0, R_hand)
    assert np.array_equal(plain.rotation, R_hand) and plain.gain == pytest.approx(10.0 * sc.h)
    np.testing.assert_allclose(plain.position, obs.target + obs.target_velocity / 10.0)
    R_d, w_d = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix(), np.array([0.2, 0.0, -0.1])
    pose = frame_target(
        Observation(**{**obs.__dict__, "target_rotation": R_d, "target_angular_velocity": w_d}), 10.0, R_hand
    )
    np.testing.assert_allclose(pose.rotation, Rotation.from_rotvec(w_d / 10.0).as_matrix() @ R_d, atol=1e-15)


# -- short runs ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", PEERS, ids=[c.name for c in PEERS])
def test_peer_tracks_on_straight(cls, straight):
    pytest.importorskip(cls.requires[0])
    run = redopt.simulate(straight, cls(), max_periods=30)
    scores = metrics(run)
    assert run.status == "ok" and scores["tracking_rms_m"] < 1e-3
    assert set(run.info) >= {"peer_fallback", "peer_fallbacks_total", "peer_active_collisions"}
    assert int(np.sum(run.info["peer_fallback"])) == 0


@pytest.mark.parametrize("cls", [Pink, Mink], ids=["pink", "mink"])
def test_peer_keeps_clear_on_cluttered(cls, cluttered):
    """The whole of cluttered, where our qp keeps d_s = 5 mm and pinv collides: the collision rows
    keep the peers clear, to within a tenth of a millimetre of d_s."""
    pytest.importorskip(cls.requires[0])
    run = redopt.simulate(cluttered, cls())
    scores = metrics(run)
    assert run.status == "ok" and scores["collision_steps"] == 0
    assert scores["min_clearance_m"] > QP_DEFAULTS["safety_distance"] - 1e-4
    assert scores["tracking_rms_m"] < 1e-3
    assert int(np.max(run.info["peer_active_collisions"])) > 0


# -- without the extra ----------------------------------------------------------------------------------
@pytest.fixture
def no_libraries(monkeypatch):
    """As if none of the peers' libraries were installed."""
    gone = {m for cls in PEERS for m in cls.requires}
    real = redopt.resolver.installed
    monkeypatch.setattr(redopt.resolver, "installed", lambda m: m not in gone and real(m))


def test_pyproject_declares_the_peers():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    points = data["project"]["entry-points"]["redopt.resolvers"]
    for cls in PEERS:
        module, _, attr = points[cls.name].partition(":")
        assert getattr(import_module(module), attr) is cls
    extra = " ".join(data["project"]["optional-dependencies"]["peers"])
    for package in ("pin-pink", "mink", "mujoco", "pin", "drake"):
        assert package in extra
    assert PEERS_INSTALL == 'pip install "redopt[peers]"'


def _unregistered() -> list[type[Resolver]]:
    """The peers that the installed metadata does not declare yet (an editable install made before
    the entry points existed): registered at run time by the tests that list or name them."""
    return [cls for cls in PEERS if cls.name not in registry.available()]


def test_list_shows_the_install_command_without_the_extra(no_libraries):
    from redopt.cli import main

    out = io.StringIO()
    with registry.using(*_unregistered()), redirect_stdout(out):
        assert main(["list"]) == 0
    text = out.getvalue()
    for cls in PEERS:
        block = re.search(rf"^  {cls.name} .*?(?=^      \S)", text, re.S | re.M)  # up to its first setting
        assert block is not None and PEERS_INSTALL in " ".join(block.group().split()), text


def test_running_a_peer_without_the_extra_is_one_clear_error(no_libraries, straight, capsys):
    from redopt.cli import main

    with pytest.raises(ConfigError, match=r"^resolver 'pink' needs pink, pinocchio, coal \(not installed\); install"):
        Pink().reset(straight, np.random.default_rng(0))
    run = redopt.simulate(straight, Pink(), max_periods=1)  # a run records it as its reason
    assert run.status == "failed" and PEERS_INSTALL in run.reason
    with registry.using(*_unregistered()):
        assert main(["run", "straight", "--resolver", "mink"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"redopt: error: resolver 'mink' needs mink, mujoco (not installed); install with: {PEERS_INSTALL}"]


def _suite(**top: object) -> dict[str, object]:
    return {"name": "t", "scenarios": ["straight"], "seeds": 1, **top}


def test_all_resolvers_leaves_out_peers_and_notes_what_is_missing():
    notes: list[str] = []
    with registry.using(*_unregistered(), Needy), notes_to(notes.append):
        suite = suite_from_dict(_suite(all_resolvers=True))
    names = {s.name for s in suite.resolvers}
    assert not names & {"pink", "mink", "drake", "needy"} and {"pinv", "qp"} <= names
    assert notes == ["<suite>: all_resolvers leaves out needy (needs no_such_module_for_redopt): not installed"]


def test_a_suite_naming_a_missing_peer_says_what_to_install(no_libraries):
    with (
        registry.using(*_unregistered()),
        pytest.raises(ConfigError, match=r"resolvers\[0\].*pip install \"redopt\[peers\]\""),
    ):
        suite_from_dict(_suite(resolvers=[{"name": "pink"}]))
    with registry.using(*_unregistered()):  # named, and installed: fine
        pass


@pytest.fixture(scope="module")
def panda_pose() -> redopt.Scenario:
    """A pose task: the Panda's hand 0.2 m along y in 1.5 s, its rotation held (the reachability
    check on the position rows where the path's IK does not take pose tasks yet)."""
    from redopt import scenario as scenario_module
    from redopt.presets import load_robot
    from redopt.scenario import scenario_from_dict

    q0 = [0, -45, 0, -135, 0, 90, 45]
    p = load_robot("panda").hand_pose(np.deg2rad(q0))[:3, 3]
    path = {"type": "segment", "start": p.tolist(), "end": (p + [0, 0.2, 0]).tolist(), "duration": 1.5}
    data = {"name": "panda_pose", "robot": "panda", "task": "pose", "q0_deg": q0, "start": "as_is", "path": path}
    check = scenario_module.check_reachable
    try:
        return scenario_from_dict(data)
    except IndexError:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(scenario_module, "check_reachable", lambda r, tr, q, s: check(r.with_task("position"), tr, q, s))
            return scenario_from_dict(data)


@pytest.mark.parametrize("cls", PEERS, ids=[c.name for c in PEERS])
def test_peer_tracks_a_pose_task(cls, panda_pose):
    from redopt.orientation import orientation_error

    pytest.importorskip(cls.requires[0])
    run = redopt.simulate(panda_pose, cls())
    R = panda_pose.robot.hand_pose(run["q"])[..., :3, :3]
    e = np.linalg.norm(orientation_error(panda_pose.trajectory.rotation(run["t"]), R), axis=-1)
    assert run.status == "ok" and metrics(run)["tracking_rms_m"] < 1e-3
    assert np.sqrt(np.mean(e**2)) < 1e-3  # [rad]; 36 urad for each


@pytest.mark.parametrize("peer", ["pink", "mink", "drake"])
def test_a_gain_the_period_makes_unstable_is_an_error_of_the_suite(peer, tmp_path):
    """Kp h outside (0, 1] is refused when the suite loads (naming resolver, scenario and rule),
    not found by a failed run."""
    if registry.get(peer).missing_requirements():
        pytest.skip(f"{peer} is not installed")
    text = redopt.scenario.scenario_file("straight").read_text().replace("kp = 10.0", "kp = 1000.0")
    (tmp_path / "hi_kp.toml").write_text(text.replace('name = "straight"', 'name = "hi_kp"'))
    data = {"name": "kp", "scenarios": [str(tmp_path / "hi_kp.toml")], "resolvers": [{"name": peer}]}
    with pytest.raises(redopt.ConfigError, match=rf"resolvers: {peer} on scenario 'hi_kp': .*Kp h = 1000 x 0.03"):
        suite_from_dict(data, "kp.toml")
    suite_from_dict({**data, "resolvers": [{"name": peer, "params": {"kp": 20.0}}]}, "kp.toml")  # its own gain


def test_redopt_run_refuses_an_unstable_peer_gain_before_running(tmp_path, capsys):
    if registry.get("mink").missing_requirements():
        pytest.skip("mink is not installed")
    from redopt.cli import main

    out = tmp_path / "out"
    assert main(["run", "straight", "--resolver", "mink", "--param", "kp=1000", "--out", str(out)]) == 2
    assert "Kp h = 1000 x 0.03 must lie in (0, 1]" in capsys.readouterr().err and not out.exists()
