"""The table of malformed scenario and suite files in tests/data/bad: each is rejected with a clear
error (file, field, allowed values) and nothing is written. The expected message is the first line
of each file (``# expect: REGEX``).

Hostile inputs (issue 14, the input families): files that are not TOML text, numbers that do not
fit, physical ranges, the FCL hang, deep freeze, resolver parameters, MPC solver options and
resolver name clashes. Every refusal is one RedoptError line naming the file (or parameter), field
and allowed values; nothing is written. Scenes are tiny: a planar arm of 3 links."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import redopt
from redopt import limits, registry
from redopt.cli import main
from redopt.config import read_toml
from redopt.errors import ConfigError, ShapeError, UnknownNameError, ValueRangeError
from redopt.geometry import Body, Sphere, World
from redopt.resolver import Command, Resolver
from redopt.scenario import scenario_from_dict

BAD = sorted((Path(__file__).parent / "data" / "bad").glob("*.toml"))


def _expect(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} lacks its '# expect:' line"
    return first[len("# expect: ") :]


def test_the_table_is_large_enough():
    assert len(BAD) >= 25


@pytest.mark.parametrize("path", [p for p in BAD if p.name.startswith("scenario_")], ids=lambda p: p.stem)
def test_bad_scenario(path):
    with pytest.raises(redopt.RedoptError) as err:
        redopt.load_scenario(str(path))
    message = str(err.value)
    assert path.name in message, f"the error does not name the file: {message}"
    assert re.search(_expect(path), message), message


@pytest.mark.parametrize("path", [p for p in BAD if p.name.startswith("suite_")], ids=lambda p: p.stem)
def test_bad_suite_is_rejected_before_anything_runs(path, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["bench", str(path), "--out", str(out), "--executor", "serial"]) == 2
    err = capsys.readouterr().err
    assert path.name in err and re.search(_expect(path), err), err
    assert "Traceback" not in err
    assert not out.exists()  # nothing written, not even half


def test_bad_scenario_on_the_command_line(capsys):
    path = next(p for p in BAD if p.stem == "scenario_q0_outside_limits")
    assert main(["run", str(path), "--resolver", "pinv"]) == 2
    err = capsys.readouterr().err
    assert "q0_deg: joint 4" in err and "Traceback" not in err


CLASH_SITE = str(Path(__file__).parent / "plugins" / "redopt_clash_site")


def _scene(**top) -> dict:
    """A 3-link planar arm along a short segment, one small obstacle; keyword overrides."""
    data = {
        "name": "tiny",
        "robot": {"preset": "planar", "n": 3},
        "q0_deg": [20.0, 40.0, 30.0],
        "start": "ik",
        "h": 0.05,
        "path": {"type": "segment", "start": [0.5, 0.3, 0.0], "end": [0.5, 0.4, 0.0], "duration": 1.0},
        "bodies": [{"name": "ball", "shape": "sphere", "radius": 0.05, "position": [0.0, -0.6, 0.0]}],
    }
    data.update(top)
    return data


def _write(tmp_path: Path, data: dict, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data))
    return path


def _one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_files_that_are_not_toml_text(tmp_path):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01name = 1\n")
    with pytest.raises(ConfigError, match=r"binary.toml: not a UTF-8 text file"):
        read_toml(binary)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(ConfigError, match=r"folder.toml: is a directory"):
        read_toml(folder)
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it would block for ever
    with pytest.raises(ConfigError, match=r"fifo.toml: not a regular file"):
        read_toml(fifo)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match=r"deep.toml: tables or arrays nested too deeply"):
        read_toml(deep)
    nested = tmp_path / "nested.toml"
    nested.write_text("a = " + "[" * 40 + "]" * 40 + "\n")  # parses, but deeper than any scene
    with pytest.raises(ConfigError, match=r"nested.toml: tables or arrays nested too deeply \(at most 16"):
        read_toml(nested)
    digits = tmp_path / "digits.toml"
    digits.write_text("h = 1" + "0" * 5000 + "\n")
    with pytest.raises(ConfigError, match=r"digits.toml: malformed TOML: Exceeds the limit"):
        read_toml(digits)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_file(tmp_path):
    path = _write(tmp_path, _scene())
    path.chmod(0)
    with pytest.raises(ConfigError, match=r"scene.toml: cannot read it"):
        read_toml(path)


@pytest.mark.parametrize(
    "top, match",
    [
        ({"h": 10**400}, r"h: expected a finite number, got an integer too large for a float"),
        ({"kp": 1e308 * 10}, r"kp: expected a finite number, got inf"),
        ({"q0_deg": [10**400, 0, 0]}, r"q0_deg: expected finite numbers, got an integer too large"),
        ({"plant": {"type": "servo_lag", "order": 2**64}}, r"plant.order: expected a whole number >= 1"),
    ],
    ids=["huge-int", "huge-float", "huge-int-in-vector", "int-beyond-64-bits"],
)
def test_numbers_that_do_not_fit(tmp_path, top, match):
    path = _write(tmp_path, _scene(**top))
    with pytest.raises(ConfigError, match=match) as err:
        redopt.load_scenario(path)
    assert "scene.toml" in str(err.value) and len(str(err.value)) < 300


_FAR = {"name": "far", "shape": "sphere", "radius": 1e200, "position": [1e300, 0.0, 0.0]}


@pytest.mark.parametrize(
    "top, match",
    [
        ({"h": 1e-300}, r"h: expected a number in \[0.0001, 1\] s"),
        ({"h": 5.0}, r"h: expected a number in \[0.0001, 1\] s"),
        ({"duration": 1e12}, r"duration: expected a number <= 3600 s"),
        ({"bodies": [_FAR]}, r"bodies\[0\].radius: expected a number <= 10 m"),
        (
            {"bodies": [{"name": "b", "shape": "sphere", "radius": 1e6, "position": [0.0, 2.0, 0.0]}]},
            r"bodies\[0\].radius: expected a number <= 10 m, got 1e\+06",
        ),
        (
            {"bodies": [{"name": "b", "shape": "box", "size": [1, 1, 1], "position": [0.0, 1e300, 0.0]}]},
            r"bodies\[0\].position: expected numbers in \[-100, 100\] m",
        ),
        (
            {"bodies": [{"name": "b", "shape": "box", "size": [1, 1, 1], "position": [80.0, 80.0, 0.0]}]},
            r"bodies\[0\].position: expected a point within 100 m of the base",
        ),
        ({"robot": {"preset": "planar", "n": 10**6}}, r"robot.n: expected a whole number in \[1, 64\]"),
        ({"name": "../x"}, r"name: '../x' is not a valid name"),
        ({"name": "/tmp/x"}, r"name: '/tmp/x' is not a valid name"),
        (
            {"path": {"type": "waypoints", "points": [[0.5, 0.3 + 1e-4 * i, 0.0] for i in range(2000)], "duration": 1}},
            r"path.points: expected at most 1000 points, got 2000",
        ),
        (
            {
                "bodies": [
                    {"name": f"b{i}", "shape": "sphere", "radius": 0.01, "position": [0, -1, 0]} for i in range(65)
                ]
            },
            r"bodies: expected at most 64 bodies, got 65",
        ),
    ],
    ids=[
        "h-tiny",
        "h-large",
        "duration",
        "far-body",
        "huge-sphere",
        "position-huge",
        "position-far",
        "planar-n",
        "name-dotdot",
        "name-absolute",
        "waypoints",
        "bodies",
    ],
)
def test_physical_ranges_at_load(tmp_path, top, match):
    path = _write(tmp_path, _scene(**top))
    with pytest.raises(ConfigError, match=match) as err:
        redopt.load_scenario(path)
    assert "scene.toml" in str(err.value)


def test_step_count_is_bounded_and_the_flag_named(tmp_path):
    path = _write(tmp_path, _scene(h=1e-4, duration=20.0))  # 200000 periods
    with pytest.raises(ConfigError, match=r"200000 control periods, more than the 100000 allowed.*--max-steps"):
        redopt.load_scenario(path)
    with limits.raised(max_steps=300_000):
        assert redopt.load_scenario(path).steps == 200_000


def test_world_refuses_bodies_out_of_range_from_python():
    robot = redopt.planar(3)
    with pytest.raises(redopt.ValueRangeError, match=r"^radius: expected a number <= 10 m, got 1e\+200"):
        Sphere(1e200)
    with pytest.raises(redopt.ValueRangeError, match=r"^position: .* more than 100 m from the base"):
        Body("far", Sphere(0.1), (0.0, 1e3, 0.0))
    with pytest.raises(ConfigError, match=r"<world>: bodies: duplicate names \['a'\]"):
        World(robot, (Body("a", Sphere(0.1), (0.0, 1.0, 0.0)), Body("a", Sphere(0.1), (0.0, -1.0, 0.0))))
    with pytest.raises(redopt.ValueRangeError, match=r"n: expected a whole number of links in \[1, 64\]"):
        redopt.planar(10**6)


_HANG_CHECK = textwrap.dedent(
    """
    import numpy as np, redopt
    from redopt.geometry import Body, Capsule, Cylinder, Sphere, World
    robot = redopt.pa10()
    q = np.deg2rad([0, 30, 0, 60, 0, 45, 0])
    hand = tuple(robot.hand_position(q).tolist())
    wrist = robot.links[-1]
    for shape in (Sphere(0.05), Capsule(0.05, 0.0), Cylinder(0.3, 0.3)):
        world = World(robot, (Body("b", shape, hand),))
        D = world.distances(q)
        batch = world.distances_batch(q[None], cutoff=0.1)[0]
        k = world.pairs.names.index("wrist/b")
        print(type(shape).__name__, D.distance[k], batch[k], bool(np.all(np.isfinite(D.normal))))
    """
)


def test_a_body_centred_on_the_hand_does_not_hang():
    """FCL's GJK/EPA never returned on these (native code): run them in a child, which a hang would
    keep past the subprocess timeout."""
    out = subprocess.run([sys.executable, "-c", _HANG_CHECK], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.strip().splitlines()]
    assert [r[0] for r in rows] == ["Sphere", "Capsule", "Cylinder"]
    wrist_radius = 0.045
    # the hand is the wrist capsule's end point: the depth is the body's radius plus the capsule's
    expected = {"Sphere": -(0.05 + wrist_radius), "Capsule": -(0.05 + wrist_radius)}
    for kind, d, batch, normals_ok in rows:
        assert float(d) < 0 and float(d) == pytest.approx(float(batch), abs=1e-12)
        if kind in expected:
            assert float(d) == pytest.approx(expected[kind], abs=1e-9)
        assert normals_ok == "True"


def test_scene_with_a_sphere_on_the_hand_loads(tmp_path):
    data = _scene(start="as_is", bodies=[])
    sc = scenario_from_dict(data, "probe.toml")
    hand = sc.robot.hand_position(sc.q0).tolist()
    data["bodies"] = [{"name": "on_hand", "shape": "sphere", "radius": 0.04, "position": hand}]
    with pytest.raises(redopt.ConfigError, match=r"the start has link 'link3' 70.0 mm inside body 'on_hand'"):
        redopt.load_scenario(_write(tmp_path, data))  # a start in collision is refused unless meant
    data["allow_start_in_collision"] = True
    sc = redopt.load_scenario(_write(tmp_path, data))
    D = sc.world.distances(sc.q0)
    k = sc.world.pairs.names.index("link3/on_hand")
    assert D.distance[k] == pytest.approx(-(0.04 + 0.03), abs=1e-9)


def test_scenario_is_deeply_frozen(tmp_path):
    data = _scene()
    data["path"] = {"type": "waypoints", "points": [[0.5, 0.3, 0.0], [0.55, 0.35, 0.0], [0.5, 0.4, 0.0]], "duration": 1}
    data["plant"] = {"type": "servo_lag", "tau": 0.05}
    sc = redopt.load_scenario(_write(tmp_path, data))
    q0 = sc.q0.copy()
    writes = [
        lambda: sc.q0.__setitem__(slice(None), 0.0),
        lambda: sc.q0_given.__setitem__(0, 1.0),
        lambda: sc.robot.lower.__setitem__(0, 5.0),
        lambda: sc.robot.velocity_limit.__setitem__(0, 99.0),
    ]
    for write in writes:
        with pytest.raises(ValueError, match="read-only"):
            write()
    # every array reachable from the scenario, the world's and the spline's internal ones included
    arrays = _reachable_arrays(sc)
    assert any(where.startswith("scenario.world.") and ".robot." not in where for where, _ in arrays)
    assert any(where.startswith("scenario.trajectory.path.") for where, _ in arrays)
    for where, a in arrays:
        with pytest.raises(ValueError, match="read-only"):
            a.flat[0] = 9.0
        assert not a.flags.writeable, where
    for rebind in (
        lambda: setattr(sc.robot, "lower", np.zeros(3)),
        lambda: setattr(sc.world, "bodies", ()),
        lambda: setattr(sc.plant, "tau", 1.0),
        lambda: setattr(sc, "h", 1.0),
    ):
        with pytest.raises(AttributeError):
            rebind()
    np.testing.assert_array_equal(sc.q0, q0)
    assert sc.trajectory.position(0.5).shape == (3,)  # a frozen spline still evaluates
    assert sc.world.distances(sc.q0).distance.shape == (len(sc.world.pairs),)


def _reachable_arrays(root) -> list[tuple[str, np.ndarray]]:
    """Every non-empty numpy array reachable from ``root`` through attributes (``__dict__``,
    ``__slots__``), tuples, lists and dicts, with the path it was reached by."""
    atoms = (str, bytes, int, float, bool, type(None), type, types.ModuleType, types.FunctionType, types.MethodType)
    seen, stack, out = set(), [(root, "scenario")], []
    while stack:
        obj, where = stack.pop()
        if isinstance(obj, atoms) or id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            if obj.size:
                out.append((where, obj))
        elif isinstance(obj, dict):
            stack += [(v, f"{where}[{k!r}]") for k, v in obj.items()]
        elif isinstance(obj, list | tuple | set | frozenset):
            stack += [(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        else:
            attrs = dict(getattr(obj, "__dict__", {}))
            for klass in type(obj).__mro__:
                slots = vars(klass).get("__slots__", ())
                names = (slots,) if isinstance(slots, str) else slots
                attrs |= {n: getattr(obj, n) for n in names if hasattr(obj, n)}
            stack += [(v, f"{where}.{k}") for k, v in attrs.items()]
    return out


def test_a_mutating_plugin_gets_an_error(tmp_path):
    class Vandal(Resolver):
        name = "vandal"

        def step(self, obs):
            self.scenario.q0[:] = 0
            return Command(qdot=np.zeros(obs.robot.dof))

    sc = redopt.load_scenario(_write(tmp_path, _scene()))
    run = redopt.simulate(sc, Vandal())
    assert run.status == "failed" and "read-only" in run.reason
    assert np.all(sc.q0 != 0)


@pytest.mark.parametrize(
    "name, params, kind, match",
    [
        ("qp", {"kp": -5}, ValueRangeError, r"kp: expected a finite number in \[0, 1000\] 1/s, got -5"),
        ("qp", {"backend": "nope"}, UnknownNameError, r"backend: unknown value 'nope'; allowed: .*'daqp'"),
        ("qp", {"gain": "nan"}, ValueRangeError, r"gain: expected a finite number in \[0, 1e\+06\] .*, got nan"),
        ("qp", {"collision_gain": 0}, ValueRangeError, r"collision_gain: expected a finite number in \(0, 100\] m/s"),
        ("mpc", {"horizon": -3}, ValueRangeError, r"horizon: expected a whole number in \[1, 200\], got -3"),
        ("mpc", {"horizon": 2.5}, ConfigError, r"horizon: expected a whole number in \[1, 200\], got 2.5"),
        ("mpc", {"max_iter": 0}, ValueRangeError, r"max_iter: expected a whole number in \[1, 100000\]"),
        ("mpc", {"track_weight": -1.0}, ValueRangeError, r"track_weight: expected a finite number in \(0, 1e\+12\]"),
        ("mpc", {"collisions": "maybe"}, ConfigError, r"collisions: expected true or false, got 'maybe'"),
        ("mpc", {"hessian": "bfgs"}, UnknownNameError, r"hessian: unknown value 'bfgs'; allowed: 'gauss-newton'"),
        ("pinv", {"kp": float("nan")}, ValueRangeError, r"kp: expected a finite number in \[0, 1000\] 1/s, got nan"),
        ("gradient", {"max_speed": 0}, ValueRangeError, r"max_speed: expected a finite number in \(0, 100\] rad/s"),
        ("gradient", {"gradient": "exact"}, UnknownNameError, r"gradient: unknown value 'exact'; allowed: 'analytic'"),
        (
            "multipreview",
            {"count": 10**6},
            ValueRangeError,
            r"count: expected a whole number in \[1, 100\], got 1000000",
        ),
        (
            "multipreview",
            {"population": 10**9},
            ValueRangeError,
            r"population: expected a whole number in \[2, 10000\]",
        ),
        ("predictive", {"interval": -0.1}, ValueRangeError, r"interval: expected a finite number in \(0, 10\] s"),
        ("predictive", {"kp": -1.0}, ValueRangeError, r"kp: expected a finite number in \[0, 1000\]"),
        (
            "predictive",
            {"predictor": "linear"},
            UnknownNameError,
            r"predictor: unknown value 'linear'; allowed: 'first",
        ),
        ("multipreview", {"joints": 0}, ValueRangeError, r"joints: expected a whole number in \[1, 64\], got 0"),
        ("multipreview", {"weights": "0.5,0.5"}, ShapeError, r"weights: expected 3 weights"),
    ],
)
def test_resolver_parameters_are_checked_when_built(name, params, kind, match):
    with pytest.raises(kind, match=match):
        registry.make(name, **params)


@pytest.mark.parametrize(
    "options, kind, match",
    [
        (
            {"jit": True, "compiler": "shell"},
            UnknownNameError,
            r"key 'compiler' is not allowed|key 'jit' is not allowed",
        ),
        ({"jit_options": {"compiler": "sh -c 'touch /tmp/x'"}}, UnknownNameError, r"key 'jit_options' is not allowed"),
        ({"ipopt.output_file": "/tmp/owned"}, UnknownNameError, r"key 'ipopt.output_file' is not allowed"),
        ({"ipopt": {"output_file": "/tmp/owned"}}, UnknownNameError, r"key 'ipopt.output_file' is not allowed"),
        ({"ipopt.linear_solver": "ma27"}, UnknownNameError, r"key 'ipopt.linear_solver' is not allowed"),
        ({"qpsol": "qpoases"}, UnknownNameError, r"key 'qpsol' is not allowed with solver 'ipopt'"),
        (
            {"ipopt.mu_strategy": "adaptive; rm -rf ~"},
            UnknownNameError,
            r"ipopt.mu_strategy: unknown value 'adaptive; rm -rf ~'; allowed: 'monotone', 'adaptive'",
        ),
        (
            {"ipopt.tol": float("nan")},
            ValueRangeError,
            r"ipopt.tol: expected a finite number in \[0, 1e\+20\], got nan",
        ),
        ({"ipopt.max_iter": -1}, ValueRangeError, r"ipopt.max_iter: expected a whole number in \[0, 10000000\]"),
        ({"ipopt.max_iter": "many"}, ConfigError, r"ipopt.max_iter: expected a whole number in \[0, 10000000\]"),
        ({"print_time": "no"}, ConfigError, r"print_time: expected true or false, got 'no'"),
    ],
)
def test_mpc_solver_options_are_allow_listed(options, kind, match):
    with pytest.raises(kind, match=match) as err:
        registry.make("mpc", solver="ipopt", solver_options=options)
    if "is not allowed with solver" in str(err.value):
        assert "allowed: " in str(err.value) and "ipopt.tol" in str(err.value)


def test_mpc_allowed_solver_options_pass():
    r = registry.make(
        "mpc", solver="ipopt", solver_options={"ipopt": {"tol": 1e-7}, "ipopt.print_level": 0, "print_time": False}
    )
    assert r.solver_options == {"ipopt.tol": 1e-7, "ipopt.print_level": 0, "print_time": False}
    r = registry.make("mpc", solver="sqpmethod", solver_options={"tol_pr": 1e-7, "max_iter": 20})
    assert r.solver_options == {"tol_pr": 1e-7, "max_iter": 20}
    with pytest.raises(UnknownNameError, match=r"key 'ipopt.tol' is not allowed with solver 'sqpmethod'"):
        registry.make("mpc", solver="sqpmethod", solver_options={"ipopt.tol": 1e-7})


@pytest.fixture
def clash_plugin(monkeypatch):
    """A second distribution (redopt-clash) that declares ``qp`` again, and an invalid name."""
    monkeypatch.syspath_prepend(CLASH_SITE)
    yield CLASH_SITE
    sys.modules.pop("redopt_clash", None)


def test_a_name_two_distributions_provide_is_an_error(clash_plugin):
    assert "qp" in registry.available() and "bad/name" not in registry.available()
    problems = registry.clashes()
    assert "redopt-clash" in problems["qp"] and "redopt (solvers.qp:QP)" in problems["qp"]
    assert "not a valid name" in problems["bad/name"]
    with pytest.raises(
        ConfigError, match=r"resolver 'qp': provided by 2 installed distributions: redopt .*redopt-clash"
    ):
        registry.get("qp")
    with pytest.raises(ConfigError, match=r"provided by 2 installed distributions"):
        registry.make("qp")
    assert registry.get("pinv").__name__ == "Pinv"  # other names are unaffected


def test_without_the_plugin_qp_is_the_builtin():
    assert "qp" not in registry.clashes()
    assert registry.get("qp").__module__ == "solvers.qp.resolver"


def test_register_checks_names():
    class Base(Resolver):
        def step(self, obs):
            return Command(qdot=np.zeros(obs.robot.dof))

    with pytest.raises(ConfigError, match=r"'../evil' is not a valid name"):
        registry.register(type("Evil", (Base,), {"name": "../evil"}))
    with pytest.raises(ConfigError, match=r"resolver name 'qp' is already provided by redopt"):
        registry.register(type("MyQP", (Base,), {"name": "qp"}))
    assert "../evil" not in registry.available()


@pytest.mark.parametrize("kind", ["binary", "directory", "name", "far-body", "huge-int"])
def test_cli_refuses_with_one_line_and_writes_nothing(tmp_path, capsys, kind):
    if kind == "binary":
        path = tmp_path / "scene.toml"
        path.write_bytes(bytes(range(256)))
    elif kind == "directory":
        path = tmp_path / "scene.toml"
        path.mkdir()
    elif kind == "name":
        path = _write(tmp_path, _scene(name="../../escape"))
    elif kind == "far-body":
        path = _write(tmp_path, _scene(bodies=[_FAR]))
    else:
        path = _write(tmp_path, _scene(duration=10**400))
    out = tmp_path / "out"
    assert main(["run", str(path), "--resolver", "pinv", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "scene.toml" in line
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


def test_cli_refuses_a_suite_with_bad_solver_options(tmp_path, capsys):
    suite = {
        "name": "hostile",
        "scenarios": ["straight"],
        "seeds": 1,
        "resolvers": [{"name": "mpc", "params": {"solver_options": {"jit": True, "compiler": "shell"}}}],
    }
    path = tmp_path / "suite.toml"
    path.write_text(tomli_w.dumps(suite))
    out = tmp_path / "out"
    code = main(["bench", str(path), "--out", str(out), "--executor", "serial"])
    assert code == 2  # every resolver of a suite is built when the suite loads
    line = _one_line(capsys.readouterr().err)
    assert "suite.toml" in line and "resolvers[0]" in line and "print_time" in line  # the allow-list
    assert not out.exists()
