"""Hostile inputs on the robot surfaces of a scenario: ``robot = { urdf = ..., tip = ... }`` (the
file, its XML, its chain, its meshes), ``task`` and the path's ``orientation_rpy_deg`` /
``orientation_s``. Every refusal is one line on stderr naming the file and the field, exit status
2, nothing written. The arms are made up here: 3 joints, cylinders, a few hundred bytes."""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

import pytest
import tomli_w

from redopt import chain, urdf
from redopt.cli import main
from redopt.errors import ConfigError
from redopt.urdf import load_urdf


def _arm(n: int = 3, head: str = "", limit: str = 'lower="-2" upper="2"', axis: str = "0 0 1", extra: str = "") -> str:
    """A URDF arm of ``n`` revolute joints (the first about ``axis``, the others about y), a
    cylinder on each link; ``head`` goes before ``<robot>``, ``extra`` inside it."""
    parts = ['<link name="base"/>']
    for i in range(n):
        parent = "base" if i == 0 else f"l{i - 1}"
        parts.append(
            f'<link name="l{i}"><collision><origin xyz="0 0 0.1"/>'
            '<geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>'
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.2"/><axis xyz="{axis if i == 0 else "0 1 0"}"/>'
            f'<limit {limit} velocity="1.5" effort="1"/></joint>'
        )
    parts.append(
        f'<link name="hand"/><joint name="tool" type="fixed"><parent link="l{n - 1}"/><child link="hand"/>'
        '<origin xyz="0 0 0.2"/></joint>'
    )
    return f'<?xml version="1.0"?>\n{head}<robot name="arm">\n' + "\n".join(parts) + f"\n{extra}</robot>\n"


def _mesh_link(filename: str) -> str:
    """A link with a mesh collision, fixed to l2."""
    return (
        f'<link name="m"><collision><geometry><mesh filename="{filename}"/></geometry></collision></link>'
        '<joint name="jm" type="fixed"><parent link="l2"/><child link="m"/></joint>'
    )


def _scene(urdf_name: str = "arm.urdf", tip: str | None = "hand", **top) -> dict:
    """A position task for the 3-joint arm (hand at q0 = [0.273, 0, 0.673] m), keyword overrides."""
    robot = {"urdf": urdf_name} | ({"tip": tip} if tip else {})
    data = {
        "name": "hostile",
        "robot": robot,
        "q0_deg": [0.0, 30.0, 30.0],
        "h": 0.05,
        "path": {"type": "segment", "start": [0.2732, 0.0, 0.6732], "end": [0.25, 0.03, 0.6732], "duration": 1.0},
    }
    data.update(top)
    return data


def _one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _refused(folder: Path, capsys, data: dict | None = None) -> str:
    """Run the scene in ``folder`` (written from ``data`` unless it is there): exit 2, one line that
    names the scene file, no output folder; the line."""
    scene = folder / "scene.toml"
    if data is not None or not scene.exists():
        scene.write_text(tomli_w.dumps(data if data is not None else _scene()))
    before = sorted(p.name for p in folder.iterdir())
    out = folder / "out"
    assert main(["run", str(scene), "--resolver", "pinv", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(scene) in line
    assert not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == before
    return line


def test_the_made_up_arm_runs(tmp_path):
    (tmp_path / "arm.urdf").write_text(_arm())
    (tmp_path / "scene.toml").write_text(tomli_w.dumps(_scene()))
    assert main(["run", str(tmp_path / "scene.toml"), "--resolver", "pinv", "--out", str(tmp_path / "out")]) == 0


# -- the URDF file ----------------------------------------------------------------------------------


def test_a_urdf_outside_the_scenario_folder_is_read(tmp_path):
    """Reading is allowed anywhere (shared robot folders); writing is not the question here."""
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.urdf").write_text(_arm())
    scenes = tmp_path / "scenes" / "deep"
    scenes.mkdir(parents=True)
    (scenes / "scene.toml").write_text(tomli_w.dumps(_scene("../../robots/arm.urdf")))
    (scenes / "link.urdf").symlink_to(tmp_path / "robots" / "arm.urdf")
    (scenes / "link.toml").write_text(tomli_w.dumps(_scene("link.urdf")))
    for name in ("scene.toml", "link.toml"):
        assert main(["run", str(scenes / name), "--resolver", "pinv", "--out", str(tmp_path / name)]) == 0


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda d: None, "no such file"),
        (lambda d: (d / "arm.urdf").mkdir(), "not a regular file"),
        (lambda d: os.mkfifo(d / "arm.urdf"), "not a regular file"),
        (lambda d: (d / "arm.urdf").symlink_to("/dev/zero"), "not a regular file"),
        (lambda d: (d / "arm.urdf").symlink_to("/etc/passwd"), "not well-formed XML"),
        (lambda d: (d / "arm.urdf").write_bytes(b"\xff\xfe\x00\x01<robot>\x00\x80"), "not well-formed XML"),
        (lambda d: (d / "arm.urdf").write_bytes(_arm().replace("arm", "arm\xe9").encode("latin-1")), "encoding"),
        (lambda d: (d / "arm.urdf").write_text(""), "the file is empty"),
        (lambda d: (d / "arm.urdf").write_text(_arm()[:-30]), "not well-formed XML"),  # yourdfpy would recover it
        (lambda d: (d / "arm.urdf").write_text("<?xml version='1.0'?><sdf/>"), "expected a <robot> root element"),
    ],
    ids=["missing", "directory", "fifo", "dev-zero", "passwd", "binary", "latin-1", "empty", "truncated", "not-robot"],
)
def test_urdf_files_that_cannot_be_read(tmp_path, capsys, make, expected):
    make(tmp_path)
    line = _refused(tmp_path, capsys)
    assert "robot.urdf" in line and expected in line


def test_a_huge_urdf_file_is_not_read(tmp_path, capsys):
    with open(tmp_path / "arm.urdf", "wb") as f:
        f.truncate(urdf.MAX_URDF_BYTES + 1)  # sparse: no disk used
    assert "more than the 10485760 allowed" in _refused(tmp_path, capsys)


def test_entities_are_neither_expanded_nor_fetched(tmp_path, capsys):
    laughs = '<!ENTITY a "aaaaaaaaaa">' + "".join(
        f'<!ENTITY {chr(98 + i)} "{f"&{chr(97 + i)};" * 10}">' for i in range(9)
    )
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET")
    heads = {
        "laughs": f"<!DOCTYPE robot [{laughs}]>\n",
        "xxe": f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n',
        "network": '<!DOCTYPE robot SYSTEM "http://127.0.0.1:9/robot.dtd">\n',
    }
    for name, head in heads.items():
        text = _arm(head=head).replace('name="arm"', 'name="&j;"' if name == "laughs" else 'name="&x;"')
        (tmp_path / "arm.urdf").write_text(text)
        t = time.perf_counter()
        line = _refused(tmp_path, capsys)
        assert time.perf_counter() - t < 5
        assert "<!DOCTYPE> (with entity declarations) is not allowed" in line and "SECRET" not in line, name
    utf16 = _arm(head=f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n').replace('name="arm"', 'name="&x;"')
    (tmp_path / "arm.urdf").write_bytes(utf16.replace('"1.0"', '"1.0" encoding="UTF-16"').encode("utf-16"))
    line = _refused(tmp_path, capsys)  # the byte check misses it: the parsed tree's DOCTYPE does not
    assert "not allowed" in line or "not well-formed" in line
    assert "SECRET" not in line


# -- the chain ------------------------------------------------------------------------------------


def test_too_many_joints_or_links(tmp_path, capsys):
    (tmp_path / "arm.urdf").write_text(_arm(chain.MAX_JOINTS + 1))
    line = _refused(tmp_path, capsys, _scene(tip=None))
    assert f"65 moving joints between 'base' and 'hand', more than the {chain.MAX_JOINTS} allowed" in line
    (tmp_path / "arm.urdf").write_text(_arm(3000))
    t = time.perf_counter()
    line = _refused(tmp_path, capsys)
    assert time.perf_counter() - t < 5
    assert "3002 <link> elements, more than the 1000 allowed" in line


@pytest.mark.parametrize(
    "arm, expected",
    [
        (_arm(limit='lower="-inf" upper="2"'), "expected position limits lower < upper"),
        (_arm(limit='lower="nan" upper="2"'), "got lower=nan"),
        (_arm(limit='lower="2" upper="-2"'), "got lower=2.0, upper=-2.0"),
        (_arm(limit='lower="-1" upper="1e999"'), "upper=inf"),
        (_arm(axis="0 0 0"), "expected a non-zero axis"),
        (_arm(axis="nan 0 1"), "expected a non-zero axis"),
        (_arm().replace('velocity="1.5"', 'velocity="inf"', 1), "expected a velocity limit in (0, 10000]"),
        (_arm().replace('velocity="1.5"', 'velocity="1e9"', 1), "expected a velocity limit in (0, 10000]"),
        (_arm(limit='lower="-1e6" upper="1e6"'), "expected position limits within +-100 rad"),
        (_arm(axis="1e300 0 1"), "expected a non-zero axis of finite numbers within 1e6"),
        (_arm().replace('<origin xyz="0 0 0.2"/>', '<origin xyz="0 0 1e200"/>', 1), "origin: expected finite numbers"),
        (_arm().replace('<origin xyz="0 0 0.2"/>', '<origin xyz="0 0 0.2" rpy="nan 0 0"/>', 1), "origin: expected"),
        (_arm(axis="0 1"), "expected a non-zero axis"),
    ],
    ids=[
        "inf",
        "nan",
        "lower>upper",
        "1e999",
        "axis-zero",
        "axis-nan",
        "velocity-inf",
        "velocity-huge",
        "limit-huge",
        "axis-huge",
        "origin-huge",
        "origin-nan",
        "axis-two-numbers",
    ],
)
def test_bad_joints(tmp_path, capsys, arm, expected):
    (tmp_path / "arm.urdf").write_text(arm)
    line = _refused(tmp_path, capsys)
    assert "joint 'j0'" in line and expected in line


def test_tips(tmp_path, capsys):
    (tmp_path / "arm.urdf").write_text(_arm())
    line = _refused(tmp_path, capsys, _scene(tip="l22"))
    assert "tip: unknown link 'l22'; links: base, l0, l1, l2, hand; did you mean 'l2'?" in line
    line = _refused(tmp_path, capsys, _scene(tip="base"))
    assert "no revolute, continuous or prismatic joint between 'base' and 'base'" in line
    line = _refused(tmp_path, capsys, _scene(tip="x\ny"))
    assert "unknown link 'x\\ny'" in line


# -- collision meshes -------------------------------------------------------------------------------


def _big(d: Path) -> None:
    with open(d / "m.stl", "wb") as f:
        f.truncate(urdf.MAX_MESH_BYTES + 1)


def _zip(d: Path) -> None:
    with zipfile.ZipFile(d / "m.zip", "w") as z:
        z.writestr("a.stl", "solid a\nendsolid a\n")


@pytest.mark.parametrize(
    "name, make, expected",
    [
        ("/dev/zero", None, "not found or not a regular file"),
        ("m.stl", lambda d: os.mkfifo(d / "m.stl"), "not found or not a regular file"),
        ("m.stl", _big, "more than the 52428800 allowed for a mesh file"),
        ("m.zip", _zip, "unsupported mesh file type; allowed: .stl"),
        ("package://x/../../../../etc/passwd", None, "a package:// name may not contain '..'"),
        ("../../../../../../etc/passwd", None, "unsupported mesh file type"),
    ],
    ids=["dev-zero", "fifo", "huge", "zip", "package-escape", "relative-escape"],
)
def test_collision_meshes_that_are_not_read(tmp_path, capsys, name, make, expected):
    if make is not None:
        make(tmp_path)
    (tmp_path / "arm.urdf").write_text(_arm(extra=_mesh_link(name)))
    t = time.perf_counter()
    line = _refused(tmp_path, capsys)
    assert time.perf_counter() - t < 5
    assert "arm.urdf: " in line and "mesh" in line and expected in line


def test_a_huge_visual_mesh_is_dropped(tmp_path):
    _big(tmp_path)
    visual = '<link name="v"><visual><geometry><mesh filename="m.stl"/></geometry></visual></link>'
    joint = '<joint name="jv" type="fixed"><parent link="l2"/><child link="v"/></joint>'
    (tmp_path / "arm.urdf").write_text(_arm(extra=visual + joint))
    with pytest.warns(UserWarning, match="not drawn: v: m.stl"):
        robot = load_urdf(tmp_path / "arm.urdf", tip="hand")
    assert robot.visuals == ()


def test_load_urdf_refuses_in_python_too(tmp_path):
    (tmp_path / "arm.urdf").write_text(_arm(head='<!DOCTYPE robot [<!ENTITY x "y">]>\n'))
    with pytest.raises(ConfigError, match="DOCTYPE"):
        load_urdf(tmp_path / "arm.urdf")


# -- task and orientation -------------------------------------------------------------------------


def _panda(**path) -> dict:
    data = {
        "name": "panda_pose",
        "robot": "panda",
        "task": "pose",
        "q0_deg": [0, -45, 0, -135, 0, 90, 45],
        "h": 0.03,
        "path": {
            "type": "segment",
            "start": [0.45, -0.15, 0.45],
            "end": [0.45, 0.15, 0.45],
            "duration": 1.0,
            "orientation_rpy_deg": [180, 0, 0],
        },
    }
    data["path"].update(path)
    return data


TWO = [[180, 0, 0], [170, 0, 0]]


@pytest.mark.parametrize(
    "path, field, expected",
    [
        ({"orientation_rpy_deg": [180, float("nan"), 0]}, "path.orientation_rpy_deg", "expected finite numbers"),
        ({"orientation_rpy_deg": [float("inf"), 0, 0]}, "path.orientation_rpy_deg", "expected finite numbers"),
        ({"orientation_rpy_deg": [1e300, 0, 0]}, "path.orientation_rpy_deg", "[-3600, 3600] deg"),
        ({"orientation_rpy_deg": "down"}, "path.orientation_rpy_deg", "expected [roll, pitch, yaw] [deg] or a list"),
        ({"orientation_rpy_deg": ["a", "b", "c"]}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": []}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": [[180, 0, 0], 5]}, "path.orientation_rpy_deg", "or a list of such triples"),
        ({"orientation_rpy_deg": [[[180, 0, 0]]]}, "path.orientation_rpy_deg[0]", "expected a list of numbers"),
        ({"orientation_rpy_deg": [180, 0]}, "path.orientation_rpy_deg", "expected 3 numbers, got 2"),
        ({"orientation_rpy_deg": [True, 0, 0]}, "path.orientation_rpy_deg", "expected a list of numbers"),
        ({"orientation_rpy_deg": [[180, 0, 0]] * 1001}, "path.orientation_rpy_deg", "at most 1000 rotations"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [1, 0]}, "path.orientation_s", "increasing values from 0 to 1"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, 1.5]}, "path.orientation_s", "increasing values from 0"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [-0.5, 1]}, "path.orientation_s", "increasing values from 0"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, 0.5, 1]}, "path.orientation_s", "expected 2 numbers"),
        ({"orientation_rpy_deg": TWO, "orientation_s": [0, float("nan")]}, "path.orientation_s", "finite numbers"),
        ({"orientation_rpy_deg": TWO, "orientation_s": "0 1"}, "path.orientation_s", "expected a list of numbers"),
        ({"orientation_s": [0.5]}, "path.orientation_s", "needs at least 2 rotations"),
    ],
)
def test_bad_orientations(tmp_path, capsys, path, field, expected):
    line = _refused(tmp_path, capsys, _panda(**path))
    assert f"{field}: " in line and expected in line


def test_tasks(tmp_path, capsys):
    position = _panda()
    position["task"] = "position"
    line = _refused(tmp_path, capsys, position)
    assert 'path.orientation_rpy_deg: applies only to task = "pose"' in line
    position["path"]["orientation_s"] = [0, 1]
    del position["path"]["orientation_rpy_deg"]
    assert 'path.orientation_s: applies only to task = "pose"' in _refused(tmp_path, capsys, position)
    line = _refused(tmp_path, capsys, _panda() | {"task": "Pose"})
    assert "task: unknown value 'Pose'; allowed: position, pose; did you mean 'pose'?" in line
    assert "task: expected a string, got 3" in _refused(tmp_path, capsys, _panda() | {"task": 3})


def test_a_pose_path_out_of_reach(tmp_path, capsys):
    line = _refused(tmp_path, capsys, _panda(start=[2.0, 0.0, 0.45]))
    assert "path: the path start [2.0, 0.0, 0.45] m is out of reach from q0_deg" in line
    assert "rad from the orientation" in line


@pytest.mark.parametrize(
    "mesh, expected",
    [
        ("<mesh/>", "a <mesh> without a filename"),
        ('<mesh filename="m.obj" scale="nan 1 1"/>', "mesh scale: expected 1 or 3 numbers in (0, 1000]"),
        ('<mesh filename="m.obj" scale="1 1"/>', "mesh scale: expected 1 or 3 numbers"),
        ('<mesh filename="m.obj" scale="1e300 1 1"/>', "mesh scale: expected 1 or 3 numbers"),
    ],
    ids=["no-filename", "scale-nan", "scale-two", "scale-huge"],
)
def test_collision_mesh_elements_that_are_malformed(tmp_path, capsys, mesh, expected):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\n")
    link = (
        f'<link name="m"><collision><geometry>{mesh}</geometry></collision></link>'
        '<joint name="jm" type="fixed"><parent link="l2"/><child link="m"/></joint>'
    )
    (tmp_path / "arm.urdf").write_text(_arm(extra=link))
    line = _refused(tmp_path, capsys)
    assert "link 'm'" in line and expected in line
