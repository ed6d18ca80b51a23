"""One exception type per kind of mistake: an unknown name is an UnknownNameError wherever it was
written (a file, a keyword argument, a flag), a number out of range a ValueRangeError, and a
mistake inside a file is a ConfigError as well."""

from __future__ import annotations

from pathlib import Path

import pytest

import redopt
from redopt import errors, limits
from redopt.bench.executors import check_executor
from redopt.bench.suite_file import suite_from_dict
from redopt.cli import main
from redopt.config import Table
from redopt.plant import ServoLag, make_plant
from redopt.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")


def _scene(**over):
    data = {
        "name": "s",
        "q0_deg": [0, 30, 0, 60, 0, 45, 0],
        "path": {"type": "segment", "start": [0.55, -0.1, 0.35], "end": [0.55, 0.1, 0.35], "duration": 1.0},
    }
    return scenario_from_dict({**data, **over}, "s.toml")


def _suite(**over):
    return suite_from_dict({"name": "t", "scenarios": [SCENE], "resolvers": [{"name": "pinv"}], **over}, "t.toml")


def _raise_limits(**bounds):
    with limits.raised(**bounds):
        pass


def test_the_file_kinds_are_both():
    assert issubclass(errors.ConfigNameError, errors.ConfigError)
    assert issubclass(errors.ConfigNameError, errors.UnknownNameError)
    assert issubclass(errors.ConfigRangeError, errors.ConfigError)
    assert issubclass(errors.ConfigRangeError, errors.ValueRangeError)
    assert str(errors.ConfigNameError("f.toml: x: unknown")) == "f.toml: x: unknown"  # not quoted like a KeyError


@pytest.mark.parametrize(
    "make, kind, match",
    [
        (lambda: check_executor("threads", None, None), errors.UnknownNameError, r"valid: process, serial, inline"),
        (lambda: make_plant("rigid"), errors.UnknownNameError, r"valid plants: ideal, servo_lag"),
        (lambda: redopt.load_scenario("moon"), errors.UnknownNameError, r"shipped scenarios: "),
        (lambda: _raise_limits(max_runs=3), errors.UnknownNameError, r"valid: max_cases, max_steps"),
        (lambda: check_executor("process", 0, None), errors.ValueRangeError, r"--workers: expected a whole number"),
        (lambda: check_executor("serial", 2, None), errors.ValueRangeError, r"runs one case at a time"),
        (lambda: ServoLag(order=3), errors.ValueRangeError, r"plant.order: expected 1 or 2"),
        (lambda: _raise_limits(max_cases=0), errors.ValueRangeError, r"max_cases: expected a whole number"),
    ],
)
def test_mistakes_outside_files(make, kind, match):
    with pytest.raises(kind, match=match) as info:
        make()
    assert not isinstance(info.value, errors.ConfigError)


@pytest.mark.parametrize(
    "make, kind, match",
    [
        (lambda: _scene(start="jump"), errors.ConfigNameError, r"s.toml: start: unknown value 'jump'; allowed: ik"),
        (lambda: _scene(colour=1), errors.ConfigNameError, r"unknown key\(s\) \['colour'\]; allowed keys: name"),
        (lambda: _scene(robot="ur5"), errors.ConfigNameError, r"s.toml: robot: unknown preset 'ur5'"),
        (lambda: _scene(h=5.0), errors.ConfigRangeError, r"s.toml: h: expected a number in \[0.0001, 1\] s"),
        (lambda: _scene(q0_deg=[0, 30, 0, 170, 0, 45, 0]), errors.ConfigRangeError, r"q0_deg: joint 4"),
        (lambda: _suite(resolvers=[{"name": "nope"}]), errors.ConfigNameError, r"resolvers\[0\].name: resolver: "),
        (
            lambda: _suite(resolvers=[{"name": "pinv", "params": {"gian": 1}}]),
            errors.ConfigNameError,
            r"params.gian: resolver 'pinv' has no parameter 'gian'",
        ),
        (lambda: _suite(seeds={"moon": 3}), errors.ConfigNameError, r"seeds: unknown scenario\(s\) \['moon'\]"),
        (lambda: _suite(seeds=10**6), errors.ConfigRangeError, r"seeds: expected a count from 1 to"),
        (lambda: _suite(time_limit=-1), errors.ConfigRangeError, r"time_limit: expected a number > 0"),
        (lambda: _suite(perturb={"q0_deg": 90.0}), errors.ConfigRangeError, r"perturb.q0_deg: expected at most 30"),
        (lambda: _suite(seeds="three"), errors.ConfigError, r"seeds: expected a count >= 1 or a non-empty list"),
    ],
)
def test_mistakes_inside_files(make, kind, match):
    with pytest.raises(kind, match=match) as info:
        make()
    assert type(info.value) is kind  # exactly this kind: a malformed value is a plain ConfigError


def test_table_kinds():
    t = Table({"n": -1, "mode": "x"}, "f.toml", "top", ("n", "mode"))
    with pytest.raises(errors.ConfigRangeError, match=r"f.toml: top.n: expected a number > 0"):
        t.number("n", positive=True)
    with pytest.raises(errors.ConfigNameError, match=r"f.toml: top.mode: unknown value 'x'; allowed: a, b"):
        t.string("mode", choices=("a", "b"))
    cause = errors.ValueRangeError("radius: expected a number > 0")
    assert type(t.error_from("radius", cause)) is errors.ConfigRangeError


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--executor", "threads"], "--executor: unknown executor 'threads'; valid: process, serial, inline, dask"),
        (["--max-steps", "0"], "--max-steps: expected a whole number >= 1"),
    ],
)
def test_the_command_line_gives_one_line_and_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main(["bench", str(ROOT / "benchmarks" / "smoke.toml"), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_the_module_docstring_names_every_kind():
    """The table of ``redopt.errors`` lists every exception class it exports, once, in its first column."""
    first_column = [line.split()[0] for line in (errors.__doc__ or "").splitlines() if line[:1].isupper()]
    kinds = [n for n in errors.__all__ if isinstance(getattr(errors, n), type) and n != "RedoptError"]
    assert sorted(n for n in first_column if n in kinds) == sorted(kinds)
