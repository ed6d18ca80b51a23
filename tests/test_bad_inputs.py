"""The table of malformed scenario and suite files in tests/data/bad: each is rejected with a clear
error (file, field, allowed values) and nothing is written. The expected message is the first line
of each file (``# expect: REGEX``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import redopt
from redopt.cli import main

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
