"""The figures in docs/figures show what the current code does: benchmarks/docs_figures.py made
them, figures.json holds the numbers of every run they draw, and two of those runs, simulated
again here, give the same numbers (drift is checked on the data behind a figure, not on pixels)."""

from __future__ import annotations

import importlib.util
import json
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
    pngs = sorted(p.name for p in FIGURES.glob("*.png"))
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
    assert sorted(record["figures"]) == sorted(RECORD["figures"])
    assert record["settings"] == {"duration": 0.3, "seeds": 1}
    for name in record["figures"]:
        assert (out / name).stat().st_size > 1000, name


def test_the_script_refuses_short_runs_into_docs():
    with pytest.raises(SystemExit, match="not the docs'"):
        _script().main(["--duration", "1"])
