"""The record schemas (run log, metrics, results table, case) and their files: each is declared once,
and files written before that change still load (tests/data/legacy_results)."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import redopt
from redopt.bench import COLUMNS, ROW_COLUMNS, TIMING_COLUMNS, load, load_run, load_suite, run_suite
from redopt.bench.case import Case, Job
from redopt.bench.columns import PANDAS_DTYPES
from redopt.bench.worker import failed_row
from redopt.metrics import METRIC_NAMES, METRICS
from redopt.resolver import Command, Resolver
from redopt.run import STEP_ARRAY_NAMES, STEP_ARRAYS, Run

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "benchmarks" / "smoke.toml"
SCENE = ROOT / "benchmarks" / "smoke_scene.toml"
LEGACY = Path(__file__).parent / "data" / "legacy_results"
LEGACY_RUN = "938cb29942b4e65e"  # pinv, seed 0: in the table and with its run folder
LEGACY_JOURNALLED = "98fcb51fb85d0c60"  # gradient(gain=50), seed 1: in the journal only
ADDED_ARRAYS = ("orientation_error", "latency", "joint_limit_hit")  # step arrays added since the legacy version


def _case(**over) -> Case:
    fixed = {
        "scenario": "straight",
        "scenario_hash": "0123456789abcdef",
        "resolver": "pinv",
        "params": {"kp": 5.0},
        "effective": {"kp": 5.0},
        "fingerprint": "fedcba9876543210",
        "version": "0.1.0",
        "seed": 3,
        "plant": {"type": "servo_lag", "tau": 0.05, "order": 1},
        "time_limit": 600.0,
        "perturb": {"q0_deg": 2.0, "bodies_m": 0.01},
    }
    return Case(**{**fixed, **over})


# -- case ids ------------------------------------------------------------------------------------


def test_case_id_of_a_fixed_case_is_pinned():
    """The literal ids of a fixed case: a change of the id scheme (what is hashed, how) fails here,
    and would make every stored results directory stale."""
    case = _case()
    assert case.case_id == "18d71bf19ce1c141"
    assert case.case_key == "f140d7946a06871a"
    assert case.label == "pinv(kp=5)" and case.plant_label == "servo_lag(order=1,tau=0.05)"
    # what the id leaves out: the time limit, the scenario text and file, the load-time bounds
    same = _case(time_limit=5.0, scenario_text="x", scenario_source="elsewhere.toml", max_steps=9)
    assert same.case_id == case.case_id


def test_case_goes_to_plain_data_and_back():
    case = _case(scenario_text="name = 'x'", seeds_represented=3, max_steps=100)
    data = case.to_dict()
    assert json.loads(json.dumps(data)) == data  # plain data, for records and JSON
    assert Case.from_dict({**data, "timing": "isolated"}) == case  # entries that are not fields left out


def test_a_job_travels_to_a_worker_as_itself_and_its_timing_reaches_the_row():
    case = load_suite(SMOKE).cases()[0]
    job = Job(case, "shared", 3)
    assert pickle.loads(pickle.dumps(job)) == job  # what a worker process or a Dask worker receives
    row = failed_row(job, "no run", 0.5)
    assert (row["timing"], row["workers"], row["case_id"]) == ("shared", 3, case.case_id)
    assert failed_row(case, "no run")["timing"] == "inline"  # a bare case is timed in this process


# -- the run log -----------------------------------------------------------------------------------


def test_simulate_logs_exactly_the_step_arrays():
    run = redopt.simulate(redopt.load_scenario(SCENE), redopt.registry.make("pinv"), max_periods=3)
    assert list(run.arrays) == list(STEP_ARRAY_NAMES)
    dof, pairs = run.q_final.size, len(run.pair_names)
    widths = {"dof": dof, "pairs": pairs}
    for a in STEP_ARRAYS:
        expected = (3,) if a.width is None else (3, widths.get(str(a.width), a.width))
        assert run[a.name].shape == expected, a.name


def test_a_run_without_steps_has_empty_arrays_of_the_right_widths():
    class Refuses(Resolver):
        name = "refuses"

        def reset(self, scenario, rng):
            raise RuntimeError("no")

        def step(self, obs):
            return Command(qdot=np.zeros(obs.robot.dof))

    run = redopt.simulate(redopt.load_scenario(SCENE), Refuses())
    assert run.status == "failed" and run.steps == 0 and list(run.arrays) == list(STEP_ARRAY_NAMES)
    assert run["q"].shape == (0, 7) and run["distance"].shape == (0, len(run.pair_names)) and run["t"].shape == (0,)
    m = redopt.metrics(run)
    assert all(m[x.name] == 0 for x in METRICS if x.kind == "int")


def test_a_run_folder_of_the_earlier_version_loads_and_saves_the_same(tmp_path):
    run = load_run(LEGACY, LEGACY_RUN)
    assert run.steps == 50 and run.status == "ok" and run.resolver == "pinv"
    assert list(run.arrays) == [a for a in STEP_ARRAY_NAMES if a not in ADDED_ARRAYS] and run.q_final.shape == (7,)
    m = redopt.metrics(run)  # a log without the orientation error is a position task's: 0
    assert m["orientation_rms_rad"] == 0.0 and m["orientation_max_rad"] == 0.0
    assert isinstance(run.pair_names, tuple) and run.scenario_source.endswith("smoke_scene.toml")
    run.save(tmp_path / "again")
    folder = LEGACY / "runs" / LEGACY_RUN
    # the same record, plus the fields added since, at their defaults ("geometry": the backend)
    again, old_meta = (
        json.loads((tmp_path / "again" / "run.json").read_text()),
        json.loads((folder / "run.json").read_text()),
    )
    assert list(again)[: len(old_meta)] == list(old_meta) and {k: again[k] for k in old_meta} == old_meta
    added = {
        "scenario_text": "",
        "files": {},
        "geometry": "",
        "sampling": "continuous",
        "latency": "none",
        "late": "apply",
        "perturb": None,
    }
    assert {k: again[k] for k in again if k not in old_meta} == added
    with np.load(folder / "run.npz") as old, np.load(tmp_path / "again" / "run.npz") as new:
        assert old.files == new.files
        for k in old.files:
            assert old[k].dtype == new[k].dtype and np.array_equal(old[k], new[k]), k


@pytest.mark.parametrize(
    "text, match",
    [
        ("{", r"run.json: not JSON"),
        ("[1, 2]", r"run.json: expected a JSON object, got list"),
        ('{"scenario": "s"}', r"run.json: resolver: required field is missing"),
        ('{"scenario": "s", "colour": 1}', r"run.json: unknown field\(s\) \['colour'\]"),
    ],
)
def test_a_malformed_run_json_is_a_config_error(tmp_path, text, match):
    folder = tmp_path / "r"
    shutil.copytree(LEGACY / "runs" / LEGACY_RUN, folder)
    (folder / "run.json").write_text(text)
    with pytest.raises(redopt.ConfigError, match=match):
        Run.load(folder)


# -- metrics and the results table -----------------------------------------------------------------


def test_metrics_come_in_the_declared_order(pinv_runs):
    run = pinv_runs["cluttered"]
    m = redopt.metrics(run)
    assert list(m)[: len(METRICS)] == list(METRIC_NAMES)
    assert list(m)[len(METRICS) :] == [f"min_clearance_{run.link_names[i]}_m" for i in sorted(set(run.pair_links))]
    for metric in METRICS:
        kind = {"str": str, "int": int, "float": float}[metric.kind]
        assert isinstance(m[metric.name], kind), metric.name


def test_columns_are_declared_once_and_documented():
    assert len(set(ROW_COLUMNS)) == len(ROW_COLUMNS) == len(COLUMNS)
    assert [c for c in ROW_COLUMNS if c in METRIC_NAMES] == list(METRIC_NAMES)
    assert set(TIMING_COLUMNS) == {c.name for c in COLUMNS if c.timing}
    # each column's definition: docs/metrics.md (tests/test_docs.py, test_metrics_page_reads_every_column_and_score)


def test_a_failed_row_has_every_column_and_no_steps():
    case = load_suite(SMOKE).cases()[0]
    row = failed_row(case, "worker died", 1.5)
    assert list(row) == list(ROW_COLUMNS)
    assert row["status"] == "failed" and row["reason"] == "worker died" and row["wall_time_s"] == 1.5
    for metric in METRICS:
        if metric.kind == "int":
            assert row[metric.name] == 0
        elif metric.kind == "float":
            assert np.isnan(row[metric.name])


def test_a_results_directory_of_the_earlier_version_loads():
    df = load(LEGACY)
    assert list(df.columns) == list(ROW_COLUMNS)
    assert {c.name: str(df[c.name].dtype) for c in COLUMNS} == {c.name: PANDAS_DTYPES[c.kind] for c in COLUMNS}
    assert sorted(df["case_id"]) == sorted(["938cb29942b4e65e", "8d053418bcffc8ed", LEGACY_JOURNALLED])
    assert (df["status"] == "ok").all() and (df["steps"] == 50).all()
    table = pd.read_parquet(LEGACY / "results.parquet")
    # the table as written, plus the columns added since, empty ("geometry", the orientation errors)
    pd.testing.assert_frame_equal(df.iloc[: len(table)][list(table.columns)], table, check_exact=True)
    assert set(table.columns) <= set(ROW_COLUMNS)  # no column of the earlier version was dropped
    added = set(df.columns) - set(table.columns)
    assert {"geometry", "orientation_rms_rad", "success"} <= added  # columns that came later
    assert all(df[c].isna().all() for c in added)  # read back empty, whatever was added since


def test_resume_of_a_results_directory_of_the_earlier_version(tmp_path):
    out = tmp_path / "legacy"
    shutil.copytree(LEGACY, out)
    df = run_suite(SMOKE, out, executor="inline", resume=True, only="smoke/pinv/*", progress=False)
    assert len(df) == 2 and (df["status"] == "ok").all()
    everything = load(out)
    assert LEGACY_JOURNALLED in set(everything["case_id"])  # the journalled row was consolidated, not lost
    assert not (out / "results.jsonl").exists()
    segments = json.loads((out / "provenance.json").read_text())
    assert [s["suite_name"] for s in segments] == ["smoke", "smoke"]


def test_a_run_records_the_distance_backend_its_resolver_optimised_on():
    from redopt.geometry import BACKENDS

    sc = redopt.load_scenario(SCENE)
    for name, backend in (("pinv", ""), ("gradient", "sdf"), ("qp", "kernel")):
        run = redopt.simulate(sc, redopt.registry.make(name), max_periods=2)
        assert run.geometry == backend == redopt.registry.get(name).geometry
    for name in redopt.registry.available():
        cls = redopt.registry.get(name)
        assert cls.geometry in ("", *BACKENDS) or cls.requires, name  # a peer names its library's backend


def test_link_clearance_is_the_minimum_over_each_links_pairs(pinv_runs):
    run = pinv_runs["cluttered"]
    clearance = run.link_clearance()
    d = run["distance"]
    by_name: dict[str, list[int]] = {}
    for k, pair in enumerate(run.pair_names):  # "link/body"
        by_name.setdefault(pair.split("/")[0], []).append(k)
    assert list(clearance) == [n for n in run.link_names if n in by_name]
    for name, cols in by_name.items():
        np.testing.assert_array_equal(clearance[name], d[:, cols].min(axis=1))
    scores = redopt.metrics(run)
    assert all(scores[f"min_clearance_{n}_m"] == clearance[n].min() for n in clearance)


def test_a_bench_run_records_its_perturbation_and_its_figure_rebuilds_that_instance(tmp_path):
    from redopt.plot import run_scenario

    df = run_suite(SMOKE, tmp_path / "out", executor="inline", only="smoke/pinv/*", progress=False)
    row = df[df["seed"] == 1].iloc[0]
    run = load_run(tmp_path / "out", str(row["case_id"]))
    assert run.perturb == json.loads(row["perturb"]) == {"q0_deg": 2.0, "bodies_m": 0.01}
    drawn = run_scenario(run)  # no argument: the instance the run recorded
    np.testing.assert_allclose(drawn.q0, run["q"][0], atol=1e-12)  # the start it ran from
    plain = run_scenario(run, {})
    assert any(a.position != b.position for a, b in zip(drawn.world.bodies, plain.world.bodies, strict=True))


def test_a_run_opens_from_any_folder_and_after_its_file_changed(tmp_path, monkeypatch):
    """A run records its scenario's text and the file's absolute path: made from a relative path
    in one folder (a URDF beside it), it rebuilds from another folder, and from its recorded text
    after the file was edited; ``--scenario``-style ``source`` still reads the file."""
    from redopt.replay import rebuild_scenario
    from redopt.scenario import load_instance, scenario_file

    folder = tmp_path / "scene"
    folder.mkdir()
    shutil.copy(Path(__file__).parent / "data" / "gantry" / "gantry.urdf", folder / "gantry.urdf")
    text = (
        'name = "rel"\nrobot = { urdf = "gantry.urdf" }\nq0_deg = [0, 0, 0]\nstart = "as_is"\n'
        '[path]\ntype = "segment"\nstart = [0, 0, 0.5]\nend = [0.1, 0, 0.5]\nduration = 1.0\n'
    )
    (folder / "rel.toml").write_text(text)
    monkeypatch.chdir(folder)
    file = scenario_file("rel.toml")
    sc, _ = load_instance(file.read_text(), str(file), 0)
    run = redopt.simulate(sc, redopt.registry.make("pinv"), max_periods=3)
    assert run.scenario_source == str(folder / "rel.toml") and run.scenario_text == text
    run.save(tmp_path / "run")
    monkeypatch.chdir(tmp_path)
    loaded = Run.load(tmp_path / "run")
    again = rebuild_scenario(loaded)
    np.testing.assert_array_equal(again.q0, sc.q0)
    assert again.robot.name == "gantry"
    (folder / "rel.toml").write_text(text.replace("0.1, 0, 0.5", "0.2, 0, 0.5"))
    np.testing.assert_array_equal(rebuild_scenario(loaded).trajectory.position(1.0), [0.1, 0, 0.5])
    np.testing.assert_array_equal(rebuild_scenario(loaded, folder / "rel.toml").trajectory.position(1.0), [0.2, 0, 0.5])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"seed": "zero"}, r"run.json: seed: expected a whole number, got str"),
        ({"h": -1}, r"run.json: h: expected a control period > 0"),
        ({"pair_links": [99]}, r"run.json: pair_links: expected one link index"),
        ({"link_names": [1, 2]}, r"run.json: link_names: expected a list of str"),
        ({"perturb": {"q0_deg": "a lot"}}, r"run.json: perturb.q0_deg: expected a number"),
        ({"params": []}, r"run.json: params: expected a table, got list"),
        ({"perturb": {"bogus": 1.0}}, r"run.json: unknown key\(s\) \['bogus'\] in perturb"),
        ({"seed": -1}, r"run.json: seed: expected a whole number from 0"),
        ({"sampling": "x" * 10**6}, r"run.json: sampling: expected one of continuous, held, got 'x{40}'$"),
        ({"latency": -5}, r"run.json: latency: expected a number of seconds in \[0, 10\]"),
        ({"late": "queue"}, r"run.json: late: expected one of apply, drop"),
    ],
)
def test_run_json_values_of_the_wrong_type_are_refused_at_load(tmp_path, change, match):
    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("pinv"), max_periods=3)
    folder = run.save(tmp_path / "run")
    meta = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**meta, **change}))
    with pytest.raises(redopt.ConfigError, match=match):
        Run.load(folder)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda a: a.update(qdot=a["qdot"][:, :3]), r"run.npz: qdot: expected numbers of shape \(3, 7\)"),
        (lambda a: a.update(distance=a["distance"][:2]), r"run.npz: distance: expected numbers of shape \(3, \d+\)"),
        (lambda a: a.update(t=a["t"][:, None]), r"run.npz: t: expected the step times"),
        (lambda a: a.update(amsi=np.array(["x", "y", "z"])), r"run.npz: amsi: expected numbers"),
        (lambda a: a.update({"info/x": np.zeros(5)}), r"run.npz: info/x: expected one row"),
        (lambda a: a.update(q_final=np.zeros(2)), r"run.npz: q_final: expected 7 joint values"),
        (lambda a: a["t"].__setitem__(-1, np.nan), r"run.npz: t: expected the period starts 0, h, 2 h"),
        (lambda a: a["t"].__setitem__(-1, 1e5), r"run.npz: t: expected the period starts"),
        (lambda a: a.update(latency=np.zeros((3, 4))), r"run.npz: latency: expected numbers of shape \(3,\)"),
        (lambda a: a.update(latency=np.full(3, -1.0)), r"run.npz: latency: expected latencies in \[0, 1000\] s"),
    ],
)
def test_run_npz_arrays_that_do_not_fit_the_steps_are_refused_at_load(tmp_path, edit, match):
    """One check of shapes and types against the run's steps, joints and pairs, before any use."""
    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("pinv"), max_periods=3)
    folder = run.save(tmp_path / "run")
    with np.load(folder / "run.npz") as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    np.savez(folder / "run.npz", **arrays)
    with pytest.raises(redopt.ConfigError, match=match):
        Run.load(folder)


def test_a_run_is_never_drawn_on_a_scenario_of_another_name(tmp_path):
    """run.json naming another scene's file (and no text of its own) is refused where figures and
    the viewer rebuild the scene (``redopt.plot.run_scenario``), not drawn on the wrong scene."""
    from redopt.plot import run_scenario
    from redopt.scenario import scenario_file

    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("pinv"), max_periods=3)
    folder = run.save(tmp_path / "run")
    meta = json.loads((folder / "run.json").read_text())
    meta.update(scenario_source=str(scenario_file("curve")), scenario_text="")
    (folder / "run.json").write_text(json.dumps(meta))
    with pytest.raises(redopt.ConfigError, match=r"curve.toml: holds scenario 'curve', the run is of 'straight'"):
        run_scenario(Run.load(folder))


def test_a_huge_integer_or_a_stray_member_is_a_one_line_refusal(tmp_path):
    import zipfile

    run = redopt.simulate(redopt.load_scenario("straight"), redopt.registry.make("pinv"), max_periods=3)
    folder = run.save(tmp_path / "run")
    text = (folder / "run.json").read_text()
    (folder / "run.json").write_text(text.replace('"seed": 0', '"seed": ' + "9" * 5000))
    with pytest.raises(redopt.ConfigError, match=r"run.json: not JSON a run can hold"):
        Run.load(folder)
    (folder / "run.json").write_text(text)
    with zipfile.ZipFile(folder / "run.npz", "a") as z:
        z.writestr("readme.txt", "hi")
    with pytest.raises(redopt.ConfigError, match=r"run.npz: member 'readme.txt' is not an array"):
        Run.load(folder)
