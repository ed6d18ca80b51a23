"""The Python examples of the docs and the README run as written and print what the pages say they
print, and the README's quick start says what the default suite runs and writes.

A page's ```python blocks run one after another, each in a fresh namespace as a script of its own
(``__name__ == "__main__"``), from an empty folder that holds a link to the repository's
``benchmarks/`` (as from the root of a clone). A ```text
block that directly follows a ```python block is what that block prints: compared line by line
(trailing spaces aside). Blocks that show the files of examples/plugin are checked against those
files instead (tests/test_example_plugin.py)."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.bench import load_suite
from redopt.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    ROOT / "README.md",
    ROOT / "docs" / "resolvers.md",
    ROOT / "docs" / "getting_started.md",
    ROOT / "docs" / "cookbook.md",
]
EXAMPLE_FILES = {p.read_text() for p in (ROOT / "examples" / "plugin").rglob("*.py")}


def python_blocks(text: str) -> list[tuple[str, str | None]]:
    """(code, the output it states or None) of each ```python block of a page, in order."""
    found = re.finditer(r"```python\n(.*?)```(?:\s*?\n```text\n(.*?)```)?", text, flags=re.S)
    return [(m.group(1), m.group(2)) for m in found]


def _lines(text: str) -> list[str]:
    return [line.rstrip() for line in text.strip("\n").splitlines()]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_python_blocks_run(page, tmp_path, monkeypatch):
    blocks = python_blocks(page.read_text())
    assert blocks, f"{page} has no python example"
    (tmp_path / "benchmarks").symlink_to(ROOT / "benchmarks")
    monkeypatch.chdir(tmp_path)
    for i, (code, stated) in enumerate(blocks):
        if code in EXAMPLE_FILES:
            continue
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(code, f"{page.name}, python block {i + 1}", "exec"), {"__name__": "__main__"})
        if stated is not None:
            assert _lines(printed.getvalue()) == _lines(stated), f"{page.name}, python block {i + 1}"


def test_stated_outputs_are_found():
    """The pattern pairs a block with the text block right after it, and with nothing else."""
    text = "```python\nprint(1)\n```\n\n```text\n1\n```\n\n```python\nx = 2\n```\nprose\n\n```text\nno\n```\n"
    assert python_blocks(text) == [("print(1)\n", "1\n"), ("x = 2\n", None)]
    cookbook = python_blocks((ROOT / "docs" / "cookbook.md").read_text())
    assert all(stated for _, stated in cookbook), "every cookbook recipe states what it prints"


README = (ROOT / "README.md").read_text()
DEFAULT = ROOT / "benchmarks" / "default.toml"


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_readme_says_what_the_default_suite_runs():
    text = _flat(README)
    stated = re.search(r"every registered resolver on the (.*?) scenes with (\w+) seeds", text)
    assert stated, "the README no longer says what the default suite runs"
    scenes = tuple(re.findall(r"`(\w+)`", stated.group(1)))
    seeds = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5}[stated.group(2)]
    suite = load_suite(DEFAULT)
    assert suite.scenarios == scenes == ("straight", "curve", "cluttered")
    assert all(suite.seeds[s] == tuple(range(seeds)) for s in scenes)
    assert all(suite.perturbations[s].active for s in scenes)  # "seeds 1 and 2 perturbed instances"
    listed = re.search(r"Resolvers today: (.*?) Micro-benchmarks", text)
    assert listed, "the README no longer lists the resolvers"
    names = {n for n in re.findall(r"`(\w+)`", listed.group(1)) if n != "N"}
    default = {n for n in redopt.registry.available() if redopt.registry.get(n).in_default_suite}  # not the peers
    assert {spec.name for spec in suite.resolvers} == names == default
    assert len(suite.cases()) == len(scenes) * seeds * len(names)


def test_readme_quick_start_writes_what_it_says(tmp_path, monkeypatch, capsys):
    """``redopt bench benchmarks/default.toml``, cut to one case: the report and the figure land
    where the README says, and the last line names the report."""
    paths = sorted(set(re.findall(r"`(results/default/[\w/.]+)`", README)))
    assert paths == ["results/default/figures/quality_cost.png", "results/default/report.md"]
    monkeypatch.chdir(tmp_path)
    assert main(["bench", str(DEFAULT), "--only", "straight/pinv/0", "--executor", "serial"]) == 0
    assert capsys.readouterr().out.strip().endswith("report: results/default/report.md")
    for path in paths:
        assert (tmp_path / path).stat().st_size > 0, path


def test_readme_use_example_prints_what_its_comments_say():
    text = README.split("## Use", 1)[1]
    omega_text, amsi_text = re.search(r"redopt\.amsi\(robot, q\)\s+# ([\d.e-]+), ([\d.e-]+)", text).groups()
    rms_text = re.search(r'\["tracking_rms_m"\]\s+# ([\d.e-]+)', text).group(1)
    robot = redopt.pa10()
    q = np.deg2rad([0, 30, 0, 60, 0, 45, 0])
    assert float(redopt.omega(robot, q)) == pytest.approx(float(omega_text), abs=5e-5)
    assert float(redopt.amsi(robot, q)) == pytest.approx(float(amsi_text), rel=1e-3)
    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("gradient", gain=200.0), seed=0)
    assert redopt.metrics(run)["tracking_rms_m"] == pytest.approx(float(rms_text), rel=0.05)


METRICS_PAGE = ROOT / "docs" / "metrics.md"


def _metric_rows() -> dict[str, list[str]]:
    """The rows of docs/metrics.md's tables of columns: name -> (unit, better, range, meaning)."""
    rows, header = {}, []
    for line in METRICS_PAGE.read_text().splitlines():
        if not line.startswith("|"):
            header = []
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not header:
            header = cells
        elif header[1:3] == ["unit", "better"] and re.fullmatch(r"`[\w<>]+`", cells[0]):
            rows[cells[0].strip("`")] = cells[1:]
    return rows


def test_metrics_page_reads_every_column_and_score():
    """docs/metrics.md has an entry for every column of the results table and every score of
    redopt.metrics: a unit, a direction, the range on the shipped scenes and what it says."""
    from redopt.bench.columns import ROW_COLUMNS
    from redopt.metrics import METRIC_NAMES

    rows = _metric_rows()
    missing = [c for c in (*ROW_COLUMNS, *METRIC_NAMES, "min_clearance_<link>_m") if c not in rows]
    assert not missing, f"docs/metrics.md has no entry for {missing}"
    for name, (unit, better, typical, meaning) in rows.items():
        assert unit and typical and meaning, name
        assert re.match(r"(higher|lower|neither|`ok`|empty)", better), f"{name}: direction {better!r}"


def test_the_reports_columns_read_documented_metrics_in_their_units():
    """Each column of the report's main table (redopt.bench.tables.SUMMARY_COLUMNS) reads a column that
    docs/metrics.md documents, scales it from the page's unit to the header's, and has a definition."""
    from redopt.bench.tables import COLUMN_DEFINITIONS, SUMMARY_COLUMNS

    prefix = {"u": 1e6, "m": 1e3}
    rows = _metric_rows()
    assert len({c.header for c in SUMMARY_COLUMNS}) == len(SUMMARY_COLUMNS)
    for c in SUMMARY_COLUMNS:
        assert c.metric in rows, f"{c.header}: docs/metrics.md has no entry for {c.metric}"
        assert c.definition in COLUMN_DEFINITIONS, c.header
        assert c.aggregate in ("mean_std", "mean", "min", "median"), c.header
        unit = rows[c.metric][0]
        shown = re.search(r"\[(\w+)\]", c.header)
        if shown is None:  # shown in the page's unit
            assert c.scale == 1.0, c.header
        else:  # a prefixed unit: um, mm, mrad
            assert shown.group(1)[1:] == unit and c.scale == prefix[shown.group(1)[0]], (c.header, unit)


def test_the_report_names_the_metrics_page(tmp_path):
    from redopt.bench import write_report
    from redopt.bench.report import METRICS_DOC

    assert (ROOT / METRICS_DOC).is_file()
    text = write_report(ROOT / "tests" / "data" / "legacy_results", tmp_path).read_text()
    assert f"{METRICS_DOC} in the redopt repository" in text


def test_every_page_gives_the_mpc_time_limit_its_declared_default():
    """The MPC's ``time_limit`` is off (None) unless set: every page that speaks of its default says so."""
    assert redopt.registry.get("mpc").parameters()["time_limit"].default is None
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for page in pages:
        for line in page.read_text().splitlines():
            if "`time_limit`" in line and "default" in line:
                assert "off by default" in line, f"{page.name}: {line.strip()}"


def test_ci_runs_the_readmes_test_command_on_the_pinned_versions():
    """.ci/run ends with the README's test command, verbatim, after installing constraints.txt,
    which pins every distribution named in the package's dependencies and its test extra."""
    import tomllib

    readme = (ROOT / "README.md").read_text()
    command = re.search(r"```bash\n(pip install -e \"\.\[test\]\"[^\n]*)\n```", readme)
    assert command is not None, "the README's test command"
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert ci[-1] == command.group(1)
    assert any("-c constraints.txt" in line for line in ci[:-1])
    pins = {
        re.split(r"[=<>\[]", line)[0].strip().lower().replace("_", "-")
        for line in (ROOT / "constraints.txt").read_text().splitlines()
        if line and not line.startswith("#")
    }
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    tested = ("qp", "peers", "viewer", "problems", "test")
    named = list(project["dependencies"]) + [r for e in tested for r in extras[e]]
    dists = {re.split(r"[=<>\[ ]", r)[0].lower().replace("_", "-") for r in named} - {"redopt"}
    assert dists <= pins, f"not pinned in constraints.txt: {sorted(dists - pins)}"
