"""The figures in docs/figures show what the current code does: benchmarks/docs_figures.py made
them, figures.json holds the numbers of every run they draw, and two of those runs, simulated
again here, give the same numbers (drift is checked on the data behind a figure, not on pixels)."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt.perturb import Perturbation
from redopt.scenario import load_instance, scenario_file

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
RECORD = json.loads((FIGURES / "figures.json").read_text())


def _script():  # noqa: ANN202
    spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "benchmarks" / "docs_figures.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_figure_in_docs_has_its_numbers():
    pngs = sorted([p.name for p in FIGURES.glob("*.png")] + ["viewer/viewer.png"])  # problems/: docs/problems.md
    assert pngs == sorted(RECORD["figures"]), "docs/figures and figures.json list different figures"
    assert RECORD["settings"] == {"duration": None, "seeds": None}, "the docs' figures come from full runs"
    for name, figure in RECORD["figures"].items():
        assert figure["runs"], name
        assert all(key in RECORD["runs"] for key in figure["runs"]), name
    assert all(run["status"] == "ok" for run in RECORD["runs"].values())


def _key(suite: str, scenario: str, resolver: str, seed: int, **params: float) -> str:
    (key,) = (
        k
        for k, r in RECORD["runs"].items()
        if k.startswith(f"{suite}:")
        and (r["scenario"], r["resolver"], r["seed"]) == (scenario, resolver, seed)
        and all(r["params"].get(p) == v for p, v in params.items())
    )
    return key


@pytest.mark.parametrize(
    "key",
    [
        _key("default", "cluttered", "qp", 0),  # drawn in both report figures
        _key("paper", "straight", "predictive", 0, interval=1.2),  # the velocity, angle, omega and AMSIP figures
        _key("default", "cluttered", "multipreview", 0),  # the viewer picture
    ],
)
def test_the_committed_figures_show_what_the_code_does(key):
    """The run, simulated now, gives the numbers figures.json recorded when the figures were drawn.
    On a mismatch: ``python benchmarks/docs_figures.py`` and commit docs/figures."""
    entry = RECORD["runs"][key]
    assert entry["plant"] == "ideal"
    file = scenario_file(entry["scenario"])
    scenario, _ = load_instance(file.read_text(), str(file), entry["seed"], Perturbation(**entry["perturb"]))
    run = redopt.simulate(scenario, redopt.registry.make(entry["resolver"], **entry["params"]), seed=entry["seed"])
    now = _script().run_numbers(run)
    for name, value in now.items():
        np.testing.assert_allclose(value, entry[name], rtol=1e-6, atol=1e-12, err_msg=f"{key}: {name}")
    if "viewer" in entry:  # the period the picture shows and its closest pair
        shown = entry["viewer"]
        k = int(np.searchsorted(run["t"], shown["time_s"], side="right")) - 1
        pair = int(np.argmin(run["distance"][k]))
        assert (k, run.pair_names[pair]) == (shown["step"], f"{shown['closest_link']}/{shown['closest_body']}")
        np.testing.assert_allclose(run["distance"][k, pair], shown["closest_distance_m"], rtol=1e-6, atol=1e-9)


def test_the_viewer_caption_says_what_the_record_shows():
    """docs/viewer.md's caption and the README's picture state the shown run's numbers as
    figures.json records them (a regenerated picture with other numbers fails here)."""
    (key,) = RECORD["figures"]["viewer/viewer.png"]["runs"]
    entry = RECORD["runs"][key]
    shown = entry["viewer"]
    caption = (ROOT / "docs" / "viewer.md").read_text()
    assert f"at t = {shown['time_s']:g} s" in caption
    depth = f"{-shown['closest_distance_m'] * 1000:.1f} mm inside the {shown['closest_body']}"
    assert shown["closest_distance_m"] < 0 and f"the {shown['closest_link']} (red) is {depth}" in caption
    assert f"{entry['collision_steps']} collision steps" in caption


@pytest.mark.filterwarnings("ignore:redopt.compiled. no C compiler found")
def test_the_script_draws_every_figure_from_short_runs(tmp_path, monkeypatch):
    # CasADi's virtual machine instead of compiled kernels: the same figures and record (no number
    # is checked here), without about a minute of compiles of every resolver's kernels on a cold
    # cache; test_the_committed_figures_show_what_the_code_does checks numbers, compiled
    monkeypatch.setenv("REDOPT_COMPILE", "0")
    out = tmp_path / "figures"
    args = ["--duration", "0.3", "--seeds", "1", "--out", str(out), "--executor", "inline"]
    assert _script().main(args) == 0
    record = json.loads((out / "figures.json").read_text())
    assert set(record["figures"]) <= set(RECORD["figures"])
    assert set(RECORD["figures"]) - set(record["figures"]) <= {"viewer/viewer.png"}  # without a browser
    assert record["settings"] == {"duration": 0.3, "seeds": 1}
    for name in record["figures"]:
        assert (out / name).stat().st_size > 1000, name


def test_the_script_refuses_short_runs_into_docs():
    with pytest.raises(SystemExit, match="not the docs'"):
        _script().main(["--duration", "1"])


def test_the_metrics_page_ranges_are_those_of_the_recorded_default_runs():
    """docs/metrics.md's By scene table states, for every metric figures.json records, the min /
    median / max of the recorded default-suite runs (which the test above ties to the code)."""
    script = _script()
    page = (ROOT / "docs" / "metrics.md").read_text()
    table = page[page.index(script.RANGES_BEGIN) : page.index(script.RANGES_END)]
    rows = {line.split("|")[1].strip(" `"): line for line in table.splitlines() if line.startswith("| `")}
    header = next(line for line in table.splitlines() if line.startswith("| column"))
    scenes = [c.strip() for c in header.split("|")[3:-1]]
    default = {k: r for k, r in RECORD["runs"].items() if k.startswith("default:")}
    stated = re.search(r"over the (\d+) rows of each scene", table)
    assert stated is not None, "the page states how many runs each range is over"
    checked = 0
    for column, _, scale in script.RANGE_COLUMNS:
        if column not in script.NUMBERS:
            continue  # not recorded per run (the times, the limits)
        cells = [c.strip() for c in rows[column].split("|")[3:-1]]
        for scene, cell in zip(scenes, cells, strict=True):
            values = [r[column] for r in default.values() if r["scenario"] == scene]
            assert len(values) == int(stated.group(1)), scene
            assert cell == script.range_cell(values, scale), (
                f"{column} on {scene}: run python benchmarks/docs_figures.py"
            )
            checked += 1
    assert checked == 3 * 7
