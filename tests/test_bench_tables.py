"""The report's "step time / REFERENCE" column: each resolver's median step time relative to a
reference resolver's on the same scene, plant and seeds (a suite's ``reference``, or
``redopt report --reference``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import redopt
from redopt.bench import load, run_suite, summary_table, tables, write_report
from redopt.bench.suite_file import suite_from_dict
from redopt.bench.tables import SummaryColumn, step_time_ratio
from redopt.cli import main

# one pytest-xdist worker runs this module: the module's `results` suite runs once
pytestmark = pytest.mark.xdist_group("test_bench_tables")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """pinv and qp on a 10-period piece of the smoke scene, seed 0, reference qp."""
    d = tmp_path_factory.mktemp("ratio")
    text = (ROOT / "benchmarks" / "smoke_scene.toml").read_text()
    (d / "short.toml").write_text(text.replace("h = 0.03\n", "h = 0.03\nduration = 0.3\n", 1))
    suite = d / "ratio.toml"
    suite.write_text(
        'name = "ratio"\nscenarios = ["short.toml"]\nseeds = [0]\nreference = "qp"\n'
        '[[resolvers]]\nname = "pinv"\n[[resolvers]]\nname = "qp"\n'
    )
    out = d / "out"
    run_suite(suite, out, executor="inline", progress=False)
    return out


def _cells(report: str, header: str) -> dict[str, str]:
    """Label -> the cell under ``header`` in the report's table (one scene, one plant)."""
    lines = [line for line in report.splitlines() if line.startswith("| ")]
    heads = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[1:] if not line.startswith("| ---")]
    column = heads.index(header)
    return {r[0]: r[column] for r in rows if len(r) == len(heads)}


def test_the_ratio_is_the_median_step_time_over_the_references(results, capsys):
    assert main(["report", str(results)]) == 0  # the suite's reference = "qp"
    df = load(results)
    median = df.groupby("label")["step_time_median_s"].median()
    expected = median["pinv"] / median["qp"]
    report = (results / "report.md").read_text()
    assert "- **step time / qp**: median step time" in report
    cells = _cells(report, "step time / qp")
    assert cells == {"pinv": f"{expected:.3g}", "qp": "1"}
    table = summary_table(df, "qp")
    assert list(table.columns).index("step time / qp") == list(table.columns).index("x fastest") + 1
    ratio = step_time_ratio(df[df["label"] == "pinv"], df[df["label"] == "qp"])
    assert ratio == pytest.approx(expected, rel=1e-12)


def test_report_reference_chooses_another_reference(results, capsys):
    assert main(["report", str(results), "--reference", "pinv"]) == 0
    df = load(results)
    median = df.groupby("label")["step_time_median_s"].median()
    cells = _cells((results / "report.md").read_text(), "step time / pinv")
    assert cells == {"pinv": "1", "qp": f"{median['qp'] / median['pinv']:.3g}"}
    assert "step time / qp" not in (results / "report.md").read_text()


def test_an_unknown_reference_is_one_line_and_exit_2(results, capsys):
    before = (results / "report.md").read_text()
    assert main(["report", str(results), "--reference", "pinf"]) == 2
    err = capsys.readouterr().err
    assert err == "redopt: error: --reference pinf: no resolver 'pinf'; the labels: pinv, qp; did you mean 'pinv'?\n"
    assert (results / "report.md").read_text() == before


def test_a_suite_reference_names_one_of_its_labels():
    base = {"name": "r", "scenarios": [str(ROOT / "benchmarks" / "smoke_scene.toml")]}
    grid = {"resolvers": [{"name": "pinv"}, {"name": "gradient", "grid": {"gain": [50.0, 200.0]}}]}
    assert suite_from_dict({**base, **grid, "reference": "pinv"}).reference == "pinv"
    assert suite_from_dict({**base, **grid, "reference": "gradient(gain=50)"}).reference == "gradient(gain=50)"
    one = {"resolvers": [{"name": "gradient", "params": {"gain": 50.0}}]}
    assert suite_from_dict({**base, **one, "reference": "gradient"}).reference == "gradient(gain=50)"
    with pytest.raises(redopt.ConfigError, match=r"reference: resolver 'gradient' has 2 settings, name one"):
        suite_from_dict({**base, **grid, "reference": "gradient"})
    with pytest.raises(redopt.ConfigError, match=r"reference: no resolver 'qp'; the labels: gradient\(gain=200\)"):
        suite_from_dict({**base, **grid, "reference": "qp"})


def _rows(label: str, times: dict[int, float], represented: int = 1, failed: tuple[int, ...] = ()) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "label": label,
            "seed": list(times),
            "status": ["failed" if s in failed else "ok" for s in times],
            "step_time_median_s": list(times.values()),
            "seeds_represented": represented,
        }
    )


def test_the_ratio_pairs_seeds_and_a_run_that_stands_for_every_seed():
    ga = _rows("ga", {0: 4.0, 1: 6.0, 2: 100.0})
    ref = _rows("qp", {0: 1.0, 1: 3.0, 2: 1.0}, failed=(2,))  # seed 2 failed: left out of both
    assert step_time_ratio(ga, ref) == pytest.approx(np.median([4.0, 6.0]) / np.median([1.0, 3.0]))
    once = _rows("qp", {0: 2.0}, represented=3)  # deterministic on an unperturbed scene
    assert step_time_ratio(ga, once) == pytest.approx(6.0 / 2.0)
    assert step_time_ratio(once, ga) == pytest.approx(2.0 / 6.0)
    assert np.isnan(step_time_ratio(ga, _rows("qp", {5: 1.0})))  # no shared seed


def test_a_report_column_is_one_row(tmp_path, monkeypatch):
    """A column of the main table is one SummaryColumn (and its definition): declared here, it is
    in every scene's table, with its cells from the results, and defined under Columns."""
    extra = SummaryColumn("track final [um]", "tracking_final_m", "mean", 1e6, "{:.4g}", "track final")
    monkeypatch.setattr(tables, "SUMMARY_COLUMNS", (*tables.SUMMARY_COLUMNS, extra))
    monkeypatch.setitem(tables.COLUMN_DEFINITIONS, "track final", "hand error at the end of the run [um]")
    legacy = ROOT / "tests" / "data" / "legacy_results"
    table = summary_table(load(legacy))
    df = load(legacy)
    pinv = df[(df["label"] == "pinv") & (df["status"] == "ok")]
    row = table[table["label"] == "pinv"].iloc[0]
    assert row["track final [um]"] == f"{pinv['tracking_final_m'].mean() * 1e6:.4g}"
    report = write_report(legacy, tmp_path).read_text()
    headers = [line for line in report.splitlines() if line.startswith("| label |")]
    assert headers and all("| track final [um] |" in line for line in headers)
    assert "- **track final**: hand error at the end of the run [um]" in report
