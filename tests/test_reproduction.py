"""The reproduction tables and figures, on a small paper-like suite of 2 s runs."""

from __future__ import annotations

import dataclasses
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

import redopt
from redopt.bench import run_suite
from redopt.paper import (
    DEFAULT_BUNDLE,
    PaperResults,
    comparison_table,
    event_table,
    jump_table,
    load_paper,
    prediction_table,
    readings_table,
    write_reproduction,
)

# one pytest-xdist worker runs this module: the module's paper suites (`paper_dir`, `one_seed_dir`) run once
pytestmark = pytest.mark.xdist_group("test_reproduction")

SCENARIOS = Path(__file__).resolve().parents[1] / "redopt" / "scenarios"


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    for name in ("straight", "curve"):
        data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
        data["duration"] = 2.0
        (d / f"{name}.toml").write_text(tomli_w.dumps(data))
    suite = {
        "name": "mini_paper",
        "scenarios": ["straight.toml", "curve.toml"],
        "seeds": 2,
        "resolvers": [
            {"name": n, "params": {"count": 3}, "grid": {"interval": [0.3, 0.15]}}
            for n in ("multipreview", "predictive")
        ],
    }
    (d / "suite.toml").write_text(tomli_w.dumps(suite))
    run_suite(d / "suite.toml", d / "out", executor="process", workers=2, progress=False)
    return d / "out"


def test_tables(paper_dir):
    res = load_paper(paper_dir)
    assert len(res.table) == 16 and (res.table["status"] == "ok").all()
    pred = prediction_table(res, "straight")
    assert sorted(set(pred["t~ [s]"])) == [0.15, 0.3] and set(pred["i"]) == {1, 2, 3}
    assert np.all(pred["RMS q^ error [rad]"] > 0) and np.all(np.isfinite(pred["lead [s]"]))
    comp = comparison_table(res, "straight", "amsip_mean")
    assert list(comp["seeds"]) == [2, 2]
    assert jump_table(res).empty  # 2 s runs never reach t = 9 s


def test_write_reproduction(paper_dir, tmp_path):
    path = write_reproduction(paper_dir, tmp_path / "rep")
    text = path.read_text()
    assert "## Claim 4: Multi-Preview against predictive, per reading" in text and "### straight: amsip_mean" in text
    assert "| mask printed, preview_end hold, tool 0 m, Kv 0.3, plant ideal (default bundle) | 16 |" in text
    figures = ("angles_straight_q1.png", "amsip_straight.png", "omega_curve.png", "amsi_curve.png")
    for f in figures + ("scene_straight.png", "scene_curve.png", "amsip_difference_straight.png"):
        assert (tmp_path / "rep" / f).stat().st_size > 1000


def test_each_run_is_analysed_with_its_own_robot(paper_dir):
    res = load_paper(paper_dir)
    run = res.run(str(res.table["case_id"].iloc[0]))
    assert run.scenario_source.endswith(f"{run.scenario}.toml")
    robot = res.robot(run)
    assert robot is res.robot(run)  # loaded once
    assert robot.dof == redopt.load_scenario(run.scenario_source).robot.dof
    lost = dataclasses.replace(run, scenario_source="/nowhere/gone.toml", scenario="gone")
    with pytest.raises(redopt.ConfigError, match=r"of the gone/.* runs \('/nowhere/gone.toml'\) does not load"):
        res.robot(lost)


@pytest.fixture(scope="module")
def one_seed_dir(tmp_path_factory):
    """Two 1.5 s cases, one seed, t~ = 1.2 s: every spread has n < 2 and the previews of i = 2, 3
    (2.4 s, 3.6 s) end after the run."""
    d = tmp_path_factory.mktemp("one_seed")
    data = tomllib.loads((SCENARIOS / "straight.toml").read_text())
    data["duration"] = 1.5
    (d / "straight.toml").write_text(tomli_w.dumps(data))
    suite = {
        "name": "one_seed_paper",
        "scenarios": ["straight.toml"],
        "seeds": 1,
        "resolvers": [{"name": n, "params": {"count": 3, "interval": 1.2}} for n in ("multipreview", "predictive")],
    }
    (d / "suite.toml").write_text(tomli_w.dumps(suite))
    run_suite(d / "suite.toml", d / "out", executor="inline", progress=False)
    return d / "out"


def _table_blocks(text: str) -> list[list[str]]:
    blocks: list[list[str]] = [[]]
    for line in text.splitlines():
        if line.startswith("|"):
            blocks[-1].append(line)
        elif blocks[-1]:
            blocks.append([])
    return [b for b in blocks if b]


def test_reproduce_of_one_seed_warns_of_nothing_and_says_n_lt_2(one_seed_dir, tmp_path, capsys):
    """`redopt reproduce` on one seed: no numpy warning (each turned into an error here), no
    "± nan", and every Markdown table has as many cells in each row as in its header."""
    from redopt.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["reproduce", str(one_seed_dir), "--out", str(tmp_path / "rep")]) == 0
    captured = capsys.readouterr()
    assert "Warning" not in captured.err and "nan" not in captured.out
    text = (tmp_path / "rep" / "reproduction.md").read_text()
    assert "nan" not in text and "(n < 2)" in text
    pred = prediction_table(load_paper(one_seed_dir), "straight")
    assert list(pred["i"]) == [1]  # i = 2, 3 look past the end of a 1.5 s run: no row
    for block in _table_blocks(text):
        widths = {len(re.split(r"(?<!\\)\|", row)) for row in block}
        assert len(widths) == 1, block


def test_markdown_tables_escape_the_pipe():
    from redopt.bench.report import markdown_table

    table = markdown_table(pd.DataFrame({"max |dq| near 9 s": ["a|b"], "n": [1.0]}))
    header, _, row = table.splitlines()
    assert header == "| max \\|dq\\| near 9 s | n |" and row == "| a\\|b | 1 |"


def test_paper_figures_keep_legends_off_the_data_and_name_missing_intervals(one_seed_dir):
    from redopt.paper import angle_figure, index_figure
    from redopt.plot import pyplot

    res = load_paper(one_seed_dir)
    for fig in (angle_figure(res, "straight", 0), index_figure(res, "straight", "amsip")):
        assert fig.legends and not any(ax.get_legend() for ax in fig.axes)  # one legend, beside the panels
        empty = [ax for ax in fig.axes if any("no run with t~" in t.get_text() for t in ax.texts)]
        assert len(empty) == 3  # only t~ = 1.2 s has runs
        assert all(ax.get_xlabel() == "t [s]" for ax in fig.axes[2:])
        pyplot().close(fig)


def _two_readings(res: PaperResults, factor: float) -> PaperResults:
    """``res`` and a copy of its rows as if run on all joints, predictive's AMSIP scaled by ``factor``
    (the same run logs: the tables group by reading, the logs are looked up by case id)."""
    t = res.table
    other = t.copy()
    other["joints"] = "all"
    other.loc[other["resolver"] == "predictive", "amsip_mean"] *= factor
    return PaperResults(pd.concat([t, other], ignore_index=True), res.directories)


def test_readings_table_gives_each_reading_its_verdict(paper_dir):
    res = _two_readings(load_paper(paper_dir), 10.0)
    assert res.readings()[0] == DEFAULT_BUNDLE and [r.joints for r in res.readings()] == ["printed", "all"]
    table = readings_table(res, "straight", "amsip_mean")
    assert list(table["mask"]) == ["printed", "printed", "all", "all"] and list(table["seeds"]) == [2] * 4
    printed, everything = table[table["mask"] == "printed"], table[table["mask"] == "all"]
    # the scaled copy: predictive higher in every seed, by (10 b - a) / a
    assert (everything["predictive wins"] == "2/2").all()
    assert (everything["rel diff"] > printed["rel diff"].to_numpy() + 5).all()
    # two seeds: the paired t-test decides only where the paired differences agree closely
    assert set(table["verdict"]) <= {"predictive higher", "Multi-Preview higher", "no difference"}
    # one reading at a time for the old tables: the printed one unless told
    assert list(comparison_table(res, "straight", "amsip_mean")["seeds"]) == [2, 2]


def test_event_table_per_reading_and_controller(paper_dir):
    res = _two_readings(load_paper(paper_dir), 1.0)
    events = event_table(res, "straight")
    assert len(events) == 2 * 2 * 2  # readings x controllers x t~
    assert np.allclose(events["end - t~ [s]"], 10.0 - events["t~ [s]"])  # the path ends at 10 s (the runs at 2 s)
    assert events["event at [s] (median)"].between(1.0, 2.0).all()  # after SETTLE, within the run
    assert (events["seeds"] == 2).all()
    # the predicted manipulability's event (Fig. 11): predictive runs only, within the run, after SETTLE
    pred, mp = events[events["controller"] == "predictive"], events[events["controller"] == "multipreview"]
    assert pred["omega^ event at [s] (median)"].between(1.0, 2.0).all()
    assert mp["omega^ event at [s] (median)"].isna().all() and (mp["omega^ within 0.25 s of end - t~"] == "n/a").all()
    assert all(re.fullmatch(r"[0-2]/2", c) for c in pred["omega^ within 0.25 s of end - t~"])


def test_event_figure_has_a_panel_per_preview_end_reading(paper_dir):
    from redopt.paper import event_figure

    res = load_paper(paper_dir)
    other = res.table.copy()
    other["preview_end"] = "renormalise"
    both = PaperResults(pd.concat([res.table, other], ignore_index=True), res.directories)
    fig = event_figure(both, "straight", tt=0.3)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ['preview_end = "hold"', 'preview_end = "renormalise"']
    assert all(len(ax.lines) == 4 for ax in fig.axes)  # two controllers, end - t~, t = 9 s


def test_load_paper_of_several_directories(paper_dir, one_seed_dir):
    res = load_paper(paper_dir, one_seed_dir)
    assert len(res.table) == 18 and set(res.table["directory"]) == {str(paper_dir), str(one_seed_dir)}
    cid = str(res.table.loc[res.table["directory"] == str(one_seed_dir), "case_id"].iloc[0])
    assert res.run(cid).steps == 50  # a 1.5 s run, found in its own directory


def test_reproduce_cli_prints_the_tables_of_several_directories(paper_dir, one_seed_dir, tmp_path, capsys):
    from redopt.cli import main

    assert main(["reproduce", str(paper_dir), str(one_seed_dir), "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "## Claim 3: velocity events" in out and "## Claim 4: Multi-Preview against predictive, per reading" in out
    assert f"`{paper_dir}`, `{one_seed_dir}` (18 cases)" in out
    assert out.rstrip().endswith(f"reproduction: {tmp_path / 'rep' / 'reproduction.md'}")


def test_the_equal_horizon_table_and_the_error_exponent_on_a_constructed_power_law():
    from redopt.paper import error_exponent, horizon_table

    rows = [
        {
            "t~ [s]": tt,
            "i": i,
            "i t~ [s]": round(i * tt, 3),
            "RMS q^ error [rad]": 0.03 * (i * tt) ** 1.7 * (1 + 0.1 * (i - 1)),
        }
        for tt in (1.2, 0.6, 0.3, 0.15)
        for i in (1, 2, 3)
    ]
    pred = pd.DataFrame(rows)
    assert error_exponent(pred) == pytest.approx(1.7, abs=1e-12)
    table = horizon_table(pred)
    looks = sorted(set(table["look-ahead [s]"]))
    assert looks == [0.3, 0.6, 1.2]  # reached by two t~ each (0.15 x 2 = 0.3 x 1, ...)
    at = table[table["look-ahead [s]"] == 1.2]
    assert list(at["t~ [s]"]) == [1.2, 0.6] and list(at["i"]) == [1, 2]
    assert at["RMS q^ error [rad]"].iloc[1] > at["RMS q^ error [rad]"].iloc[0]  # more steps, more error here
    assert np.isnan(error_exponent(pred[pred["i"] == 2]))


def _synthetic_family(effects: dict[tuple[str, float], float], seeds: int = 15) -> PaperResults:
    """A results table without runs: Multi-Preview's index 1.0 + seed noise, predictive's the same
    plus a paired difference of exactly the standardised shape z (mean 0, sd 1) scaled to
    mean effect and sd 1 % (``effects``: (scene, t~) -> mean/sd of the difference)."""
    rng = np.random.default_rng(0)
    z = rng.normal(size=seeds)
    z = (z - z.mean()) / z.std(ddof=1)
    rows = []
    for scene in ("straight", "curve"):
        for tt in (1.2, 0.6, 0.3, 0.15):
            base = 1.0 + 0.05 * rng.normal(size=seeds)
            diff = 0.01 * (effects.get((scene, tt), 0.0) + z)
            for name, value in (("multipreview", base), ("predictive", base + diff)):
                for seed in range(seeds):
                    rows.append(
                        {"scene": scene, "resolver": name, "status": "ok", "seed": seed, "interval": tt,
                         "amsip_mean": value[seed], "amsi_mean": value[seed],
                         "case_id": f"{scene}-{name}-{tt}-{seed}"}
                        | dataclasses.asdict(DEFAULT_BUNDLE)
                    )  # fmt: skip
    return PaperResults(pd.DataFrame(rows))


def test_claim_verdicts_are_corrected_across_the_family():
    from scipy import stats

    from redopt.paper import claim_tables, verdict_table

    # t = 3.0 alone at 14 degrees of freedom (p ~ 0.01), and t = 20 (p ~ 1e-11)
    border, strong = 3.0 / np.sqrt(15), 20.0 / np.sqrt(15)
    res = _synthetic_family({("straight", 1.2): strong, ("straight", 0.6): border})
    tables = claim_tables(res)
    assert sum(len(t) for t in tables.values()) == 16  # 4 (scene, index) x 4 t~, one reading
    t = tables[("straight", "amsip_mean")].set_index("t~ [s]")
    assert t.loc[0.6, "paired t p"] == pytest.approx(2 * stats.t.sf(3.0, 14), rel=1e-6)
    assert (t["Holm p"] >= t["paired t p"]).all()
    # the strong difference survives 16 tests, the one at p ~ 0.01 does not (16 x 0.01 > 0.05) and says so
    assert t.loc[1.2, "verdict"] == t.loc[1.2, "verdict, uncorrected"] == "predictive higher"
    assert t.loc[0.6, "verdict, uncorrected"] == "predictive higher" and t.loc[0.6, "verdict"] == "no difference"
    cells = verdict_table(res, "straight", "amsip_mean").iloc[0]
    assert cells["t~ = 1.2 s"].endswith(") +") and cells["t~ = 0.6 s"].endswith("(+)")
    assert cells["t~ = 0.3 s"].endswith("=")
    # the effect's interval: mean diff 0.01 x border (relative to a mean of about 1), +- t_0.975 x 1 % / sqrt(15)
    lo, hi = (float(v.strip(" %")) for v in t.loc[0.6, "95 % interval"].split(" to "))
    half = stats.t.ppf(0.975, 14) / np.sqrt(15)
    assert hi - lo == pytest.approx(2 * half, rel=0.1) and lo < 100 * 0.01 * border / 1.0 < hi


@pytest.fixture(scope="module")
def gain_dir(tmp_path_factory):
    """2 s runs of `straight`: each controller at two Kv (Multi-Preview's first 0, no pull), and pinv."""
    d = tmp_path_factory.mktemp("gain")
    data = tomllib.loads((SCENARIOS / "straight.toml").read_text())
    data["duration"] = 2.0
    (d / "straight.toml").write_text(tomli_w.dumps(data))
    common = {"count": 3, "interval": 0.3, "joints": "printed"}
    suite = {
        "name": "mini_gain",
        "scenarios": ["straight.toml"],
        "seeds": 2,
        "resolvers": [
            {"name": "multipreview", "params": common, "grid": {"kv": [0.0, 0.3]}},
            {"name": "predictive", "params": common, "grid": {"kv": [0.1, 0.3]}},
            {"name": "pinv"},
        ],
    }
    (d / "suite.toml").write_text(tomli_w.dumps(suite))
    run_suite(d / "suite.toml", d / "out", executor="process", workers=2, progress=False)
    return d / "out"


def test_gain_table_sets_pinv_beside_each_controllers_best_kv(gain_dir):
    from redopt.paper import gain_table

    res = load_paper(gain_dir)
    assert all(np.isfinite(r.kv) for r in res.readings())  # pinv is a baseline, not a reading
    t = res.table
    pinv = t[t["resolver"] == "pinv"]
    assert len(pinv) == 1  # deterministic: run once whatever the seeds
    mp0 = t[(t["resolver"] == "multipreview") & np.isclose(t["kv"], 0.0)]
    # Multi-Preview at Kv = 0 is the pseudo-inverse law (the GA's shapes pull with weight 0)
    np.testing.assert_allclose(mp0["amsip_mean"], pinv["amsip_mean"].iloc[0], rtol=1e-9)
    g = gain_table(res, "straight", "amsip_mean")
    assert list(g["t~ [s]"]) == [0.3]
    row = g.iloc[0]
    assert row["pinv (no pull)"] == f"{pinv['amsip_mean'].iloc[0]:.4g} (one run)"
    for name, grid in (("Multi-Preview", (0.0, 0.3)), ("predictive", (0.1, 0.3))):
        means = t[t["resolver"] == name.lower().replace("-", "")].groupby("kv")["amsip_mean"].mean()
        assert row[f"best Kv, {name}"] == float(means.idxmax()) and row[f"best Kv, {name}"] in grid
        end = "lowest" if means.idxmax() == min(grid) else "highest"
        assert f"{name}: {end} Kv" in row["best at"]  # two grid values: the best is always at an end
