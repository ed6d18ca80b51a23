"""How compute time is taken: a warm-up compiles everything before the first timed case, no two
timed cases share a core, and every row says how its time was measured."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from redopt import compiled
from redopt.bench import run_suite
from redopt.bench.executors import default_workers, usable_cores

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "benchmarks" / "smoke_scene.toml")
PLANAR = """name = "planar"
robot = { preset = "planar", n = 3, lengths = [0.5, 0.4, 0.3] }
q0_deg = [20, 40, 30]
h = 0.03

[path]
type = "segment"
start = [0.55, 0.6, 0.0]
end = [0.45, 0.6, 0.0]
duration = 1.5

[[bodies]]
name = "ball"
shape = "sphere"
radius = 0.05
position = [0.1, 0.7, 0.0]
"""
"""The smoke scene's harness load (50 periods, an obstacle that the perturbation moves) on a planar
arm, whose kernels compile in a second or two (the PA10's in tens of seconds on a cold cache)."""


@pytest.fixture
def cold_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("REDOPT_CACHE", str(cache))  # inherited by the spawned workers
    monkeypatch.delenv("REDOPT_COMPILE", raising=False)
    return cache


def test_no_timed_case_overlaps_a_compile_or_another_case_on_its_core(cold_cache, tmp_path):
    if compiled.compiler() is None:
        pytest.skip("needs a C compiler (the compiled kernels), and REDOPT_COMPILE not 0")
    (tmp_path / "planar.toml").write_text(PLANAR)
    suite = tmp_path / "t.toml"
    suite.write_text(
        'name = "t"\nscenarios = ["planar.toml"]\nseeds = 2\n[perturb]\nbodies_m = 0.01\n'
        '[[resolvers]]\nname = "qp"\n[[resolvers]]\nname = "pinv"\n'
    )
    df = run_suite(suite, tmp_path / "out", progress=False)
    assert (df["status"] == "ok").all(), df["reason"].tolist()
    assert len(df) == 4  # two perturbed instances (different worlds: two kernels) x two resolvers
    libraries = list(cold_cache.rglob("*.so"))
    assert len(libraries) >= 2, "the warm-up compiled nothing"
    # every compile finished before the first timed step, and none happened inside a timed case
    assert max(p.stat().st_mtime for p in libraries) < df["started_at"].min()
    assert (df["compile_s"] == 0).all()
    # timed cases: never two at once on one core, and never more at once than the workers
    n = default_workers()
    assert (df["workers"] == n).all() and set(df["timing"]) == {"isolated"}
    spans = sorted(zip(df["started_at"], df["ended_at"], df["core"], strict=True))
    for i, (_, a1, core_a) in enumerate(spans):
        overlapping = [(b0, b1, c) for b0, b1, c in spans[i + 1 :] if b0 < a1]
        assert len(overlapping) < n
        assert all(c != core_a for _, _, c in overlapping)
    assert set(df["core"]) <= set(usable_cores())
    assert (df["cpu_count"] == os.cpu_count()).all()
    assert df["load_start"].notna().all() and df["cpu_share"].between(0, 2).all()


def test_rows_and_provenance_record_how_time_was_taken(tmp_path):
    import json

    suite = tmp_path / "s.toml"
    suite.write_text(f'name = "s"\nscenarios = ["{SCENE}"]\nseeds = [0]\n[[resolvers]]\nname = "pinv"\n')
    df = run_suite(suite, tmp_path / "out", executor="serial", progress=False)
    row = df.iloc[0]
    assert row["timing"] == "isolated" and row["workers"] == 1 and row["core"] in usable_cores()
    run_suite(suite, tmp_path / "out", executor="inline", progress=False, resume=True)
    segments = json.loads((tmp_path / "out" / "provenance.json").read_text())
    assert [s["executor"] for s in segments] == ["serial", "inline"]  # appended, not overwritten
    for s in segments:
        assert {"timing", "workers", "cpu_count", "load_start", "load_end", "git_commit", "date"} <= set(s)
