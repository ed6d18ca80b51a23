"""Two results directories side by side: the metric columns of the same cases, joined on what the
suite asks for, and whether the numbers differ.

``compare(a, b)`` answers "did my change move any number?" (an edited resolver, another machine,
another executor): every column except the timing ones (``TIMING_COLUMNS``) is identical on every
executor and machine for the same case, so a difference there is a change of behaviour. The timing
metrics (step times, ``cpu_share``, ``deadline_misses``) can be shown beside them, never counted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..metrics import METRICS
from .columns import TIMING_COLUMNS
from .results import load

__all__ = ["compare", "KEY_COLUMNS", "COMPARED_COLUMNS"]

KEY_COLUMNS = ("scenario", "resolver", "label", "params", "seed", "plant")
"""What a row of the comparison is: the case as the suite asks for it (not its id, which changes
with the code)."""
COMPARED_COLUMNS = tuple(m.name for m in METRICS if m.name not in TIMING_COLUMNS)
"""The metric columns that ``differs`` looks at: every metric that does not depend on the timing."""


def compare(
    a: str | Path | pd.DataFrame,
    b: str | Path | pd.DataFrame,
    names: tuple[str, str] = ("a", "b"),
    timing: bool = False,
    rtol: float = 0.0,
) -> pd.DataFrame:
    """The cases of two results directories (or tables of ``redopt.bench.load``) side by side.

    One row per case key (:data:`KEY_COLUMNS`), sorted by it: the key, ``in`` ("both", or the name
    of the only side that has the case), then for each metric of :data:`COMPARED_COLUMNS` the two
    values as ``<metric>_<name>`` (``tracking_rms_m_a``, ``tracking_rms_m_b``), the timing metrics
    too with ``timing=True``, and last ``differs`` (some compared metric differs, or the case is
    on one side only) and ``differing`` (those metrics' names, comma-separated).

    Args:
        a, b: Results directories or tables.
        names: The suffixes of the two sides.
        timing: Also show the timing metrics (never counted in ``differs``).
        rtol: Relative tolerance of a float metric; 0 (the default): exactly equal, as the same
            case gives on every executor. NaN equals NaN.
    """
    if len(names) != 2 or names[0] == names[1] or not all(isinstance(n, str) and n for n in names):
        raise ConfigError(f"names: expected two different non-empty suffixes, got {names!r}")
    if not (np.isfinite(rtol) and rtol >= 0):
        raise ConfigError(f"rtol: expected a finite number >= 0, got {rtol!r}")
    left, right = (_table(x, n) for x, n in zip((a, b), names, strict=True))
    shown = [m.name for m in METRICS if timing or m.name in COMPARED_COLUMNS]
    keys = list(KEY_COLUMNS)
    first, second = (
        t[keys + shown].rename(columns={c: f"{c}_{n}" for c in shown}) for t, n in ((left, names[0]), (right, names[1]))
    )
    merged = first.merge(second, on=keys, how="outer", indicator="in", sort=True)
    merged["in"] = (
        merged["in"].astype(str).map({"both": "both", "left_only": names[0], "right_only": names[1]}).astype("string")
    )
    differing = pd.DataFrame(
        {c: ~_same(merged[f"{c}_{names[0]}"], merged[f"{c}_{names[1]}"], rtol) for c in COMPARED_COLUMNS},
        index=merged.index,
    )
    differing[merged["in"] != "both"] = False
    order = keys + ["in"] + [f"{c}_{n}" for c in shown for n in names]
    out = merged[order].copy()
    out["differs"] = differing.any(axis=1) | (out["in"] != "both")
    out["differing"] = pd.Series(
        [", ".join(c for c in COMPARED_COLUMNS if row[c]) for row in differing.to_dict("records")],
        index=out.index,
        dtype="string",
    )
    return out.reset_index(drop=True)


def _table(x: str | Path | pd.DataFrame, name: str) -> pd.DataFrame:
    df = x if isinstance(x, pd.DataFrame) else load(x)
    missing = [c for c in (*KEY_COLUMNS, *COMPARED_COLUMNS) if c not in df.columns]
    if missing:
        raise ConfigError(f"compare: side {name!r} has no column(s) {', '.join(missing)}: not a results table")
    twice = df[df.duplicated(list(KEY_COLUMNS), keep=False)]
    if len(twice):
        first = twice.iloc[0]
        raise ConfigError(
            f"compare: side {name!r} holds {len(twice)} rows of one case key, e.g. "
            f"{first['scenario']}/{first['label']}/seed {first['seed']}/{first['plant']}: one row per case expected"
        )
    return df


def _same(x: pd.Series, y: pd.Series, rtol: float) -> pd.Series:
    """Elementwise equality of two columns, NA equal to NA (and NaN to NaN), floats within ``rtol``."""
    both_na = x.isna() & y.isna()
    if pd.api.types.is_float_dtype(x) and pd.api.types.is_float_dtype(y):
        xv, yv = x.to_numpy(dtype=float), y.to_numpy(dtype=float)
        close = np.isclose(xv, yv, rtol=rtol, atol=0.0, equal_nan=True) if rtol else (xv == yv)
        return pd.Series(close, index=x.index) | both_na
    equal = (x == y).astype("boolean").fillna(False).astype(bool)
    return equal | both_na
