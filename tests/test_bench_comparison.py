"""redopt.bench.compare (in redopt/bench/comparison.py): two results tables side by side on the
case key, with what differs (the timing columns never count). On the stored results directory of
tests/data/legacy_results and copies of its table changed by hand: nothing is simulated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import redopt
from redopt.bench import TIMING_COLUMNS, compare, load
from redopt.bench.comparison import COMPARED_COLUMNS, KEY_COLUMNS
from redopt.metrics import METRICS

LEGACY = Path(__file__).parent / "data" / "legacy_results"


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return load(LEGACY)


def test_a_directory_against_itself_differs_nowhere(table):
    out = compare(LEGACY, LEGACY)
    assert len(out) == len(table) == 3
    assert list(out.columns[: len(KEY_COLUMNS)]) == list(KEY_COLUMNS)
    assert not out["differs"].any() and (out["differing"] == "").all() and (out["in"] == "both").all()
    assert list(out[["label", "seed"]].itertuples(index=False, name=None)) == [
        ("gradient(gain=50)", 1),
        ("pinv", 0),
        ("pinv", 1),
    ]  # sorted by the key
    shown = [c for c in out.columns if c.endswith("_a")]
    assert shown == [f"{m}_a" for m in COMPARED_COLUMNS]
    assert not set(TIMING_COLUMNS) & set(COMPARED_COLUMNS)
    np.testing.assert_array_equal(out["tracking_rms_m_a"], out["tracking_rms_m_b"])


def test_timing_columns_are_shown_on_request_and_never_count(table):
    other = table.copy()
    other["step_time_median_s"] *= 2  # another machine, another load
    out = compare(table, other, timing=True)
    timing = [m.name for m in METRICS if m.timing]
    assert {f"{m}_{side}" for m in timing for side in "ab"} <= set(out.columns)
    assert not out["differs"].any()


def test_a_moved_metric_is_flagged_and_named(table):
    other = table.copy()
    other.loc[other["label"] == "pinv", "tracking_rms_m"] *= 1 + 1e-12
    other.loc[(other["label"] == "pinv") & (other["seed"] == 1), "collision_steps"] = 3
    out = compare(table, other, names=("before", "after"))
    pinv = out[out["label"] == "pinv"]
    assert pinv["differs"].all() and not out.loc[out["label"] != "pinv", "differs"].any()
    assert list(pinv["differing"]) == ["tracking_rms_m", "tracking_rms_m, collision_steps"]
    assert "tracking_rms_m_before" in out.columns and "tracking_rms_m_after" in out.columns
    loose = compare(table, other, rtol=1e-9)  # a tolerance of floats; the count still differs
    assert list(loose.loc[loose["label"] == "pinv", "differing"]) == ["", "collision_steps"]


def test_a_case_on_one_side_only(table):
    out = compare(table, table[table["label"] == "pinv"], names=("all", "pinv"))
    only = out[out["in"] != "both"]
    assert list(only["in"]) == ["all"] and list(only["label"]) == ["gradient(gain=50)"]
    assert only["differs"].all() and only["tracking_rms_m_pinv"].isna().all()


def test_nan_equals_nan_and_failed_rows_compare(table):
    first, other = table.copy(), table.copy()
    for t in (first, other):
        t.loc[0, "tracking_rms_m"] = np.nan
    assert not compare(first, other)["differs"].any()
    other.loc[0, "status"], other.loc[0, "reason"] = "failed", "step at t = 0.3 s: ResolverError: nan"
    out = compare(first, other)
    assert out.loc[out["differs"], "differing"].tolist() == ["status, reason"]


def test_refusals(table, tmp_path):
    with pytest.raises(redopt.ConfigError, match=r"names: expected two different non-empty suffixes"):
        compare(table, table, names=("x", "x"))
    with pytest.raises(redopt.ConfigError, match=r"rtol: expected a finite number >= 0"):
        compare(table, table, rtol=-1.0)
    with pytest.raises(redopt.ConfigError, match=r"no results.parquet here"):
        compare(tmp_path, table)
    with pytest.raises(redopt.ConfigError, match=r"side 'b' holds 2 rows of one case key, e\.g\. smoke/pinv/seed 0"):
        compare(table, pd.concat([table, table[table["seed"] == 0]]))
    with pytest.raises(redopt.ConfigError, match=r"side 'a' has no column\(s\) amsi_mean"):
        compare(table.drop(columns=["amsi_mean"]), table)
