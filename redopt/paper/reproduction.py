"""The tables of the reproduction of Hou et al. for the four claims of docs/method.md section 8,
each against the readings of what the paper leaves open, and ``reproduction.md`` with them and the
figures (``redopt reproduce DIR [DIR ...]``).

Conventions. For the predictive runs, ``q^_i(t)`` is the prediction made at t of q(t + i t~)
(``info/q_hat``); its error is ``|q^_i(t) - q(t + i t~)|`` (2-norm over the joints [rad]) over the t
where t + i t~ is inside the run. The *lead* of a prediction is the shift s in [0, 2 i t~] that
minimises the RMS of ``q^_i(t) - q(t + s)``: s > 0 means the prediction runs ahead of the arm.
Comparisons of the controllers pair runs with the same seed (the GA's draws differ between the
two controllers, so the pairing controls only for the seed). A verdict is "predictive higher" or
"Multi-Preview higher" where the paired t-test gives p < 0.05 (two-sided) after Holm's correction
across the family of claim 4's verdicts (:func:`claim_tables`), else "no difference"; the effect is
the mean paired difference relative to Multi-Preview's mean, with its 95 % t interval.
The *velocity event* of a run is the largest period-to-period change of the commanded joint
velocity (the largest over the joints) after t = 1 s (before it the GA settles).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..bench.report import markdown_table
from ..errors import UnknownNameError
from ..files import make_dirs, no_links, write_text
from ..manipulability import omega
from ..metrics import METRIC_NAMES
from ..plot import save_figure
from ..run import Run
from .figures import angle_figure, event_figure, omega_figure, paper_figures, velocity_figure
from .results import DEFAULT_BUNDLE, INTERVALS, MOST_LIKELY, READING_FIELDS, PaperResults, Reading, load_paper
from .statistics import holm, mean_interval, paired_tests

__all__ = [
    "prediction_table",
    "horizon_table",
    "error_exponent",
    "comparison_table",
    "jump_table",
    "readings_table",
    "claim_tables",
    "verdict_table",
    "event_table",
    "gain_table",
    "write_reproduction",
    "reproduction_text",
    "SIGNIFICANCE",
]

Array = NDArray[np.float64]
SIGNIFICANCE = 0.05
"""Two-sided paired-t p below which a difference is a verdict."""
SETTLE = 1.0
"""[s] Velocity events before this are the GA settling, not counted."""

CLAIM_METRICS = (("straight", "amsip_mean"), ("curve", "amsi_mean"), ("straight", "amsi_mean"), ("curve", "amsip_mean"))
"""(scene, metric) of claim 4: the paper's two first, then the other index of each scene."""


def _future(run: Run, interval: float, i: int) -> tuple[Array, Array, Array]:
    """(q^_i(t), q(t + i t~), q(t)) over the t where t + i t~ lies inside the run."""
    shift = int(round(i * interval / run.h))
    q, q_hat = run["q"], run.info["q_hat"][:, i - 1]
    n = max(len(q) - shift, 0)  # 0: the run ends before t + i t~
    return q_hat[:n], q[shift:], q[:n]


def _mean_sd(x: Array) -> str:
    """Mean ± standard deviation over seeds, or "mean (n < 2)" when one value has no spread."""
    if len(x) < 2:
        return f"{x.mean():.4g} (n < 2)" if len(x) else "n/a"
    return f"{x.mean():.4g} ± {x.std(ddof=1):.2g}"


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=-1)))) if len(x) else float("nan")


def _lead(run: Run, interval: float, i: int) -> float:
    q, q_hat = run["q"], run.info["q_hat"][:, i - 1]
    best, best_s = np.inf, 0
    for s in range(0, int(round(2 * i * interval / run.h)) + 1):
        n = len(q) - s
        if n < len(q) // 3:
            break
        e = _rms(q_hat[:n] - q[s:])
        if e < best:
            best, best_s = e, s
    return best_s * run.h


def _one(res: PaperResults, plant: str, reading: Reading | None) -> PaperResults:
    """``res`` on one reading: ``reading``, else the printed one (or the nearest there is) on ``plant``."""
    return res.only(reading if reading is not None else res.main_reading(plant))


def prediction_table(
    res: PaperResults, scenario: str, plant: str = "ideal", reading: Reading | None = None
) -> pd.DataFrame:
    """Per t~ and i: prediction error of q^ [rad] and of omega(q^), against the error of not
    predicting (q(t) for q(t + i t~)), and the lead [s]; means over the seeds (one reading:
    ``reading``, else the printed one)."""
    res = _one(res, plant, reading)
    rows = []
    for tt in INTERVALS:
        sel = res.select(scenario, "predictive", plant, tt)
        for i in (1, 2, 3):
            e_pred, e_hold, e_om, lead = [], [], [], []
            for cid in sel["case_id"]:
                run = res.run(str(cid))
                robot = res.robot(run)
                q_hat, q_future, q_now = _future(run, tt, i)
                if not len(q_future):  # the run ends before t + i t~: nothing to compare
                    continue
                e_pred.append(_rms(q_hat - q_future))
                e_hold.append(_rms(q_now - q_future))
                e_om.append(float(np.sqrt(np.mean((omega(robot, q_hat) - omega(robot, q_future)) ** 2))))
                lead.append(_lead(run, tt, i))
            if not e_pred:
                continue
            rows.append(
                {
                    "t~ [s]": tt,
                    "i": i,
                    "i t~ [s]": round(i * tt, 3),
                    "runs": len(e_pred),
                    "RMS q^ error [rad]": np.mean(e_pred),
                    "RMS hold error [rad]": np.mean(e_hold),
                    "ratio": np.mean(e_pred) / np.mean(e_hold),
                    "RMS omega error": np.mean(e_om),
                    "lead [s]": np.mean(lead),
                }
            )
    return pd.DataFrame(rows)


def horizon_table(prediction: pd.DataFrame) -> pd.DataFrame:
    """Claim 2 at equal look-ahead: the rows of a :func:`prediction_table` whose look-ahead i t~ is
    reached by more than one t~ (a smaller t~ reaches it in more first-order steps), side by side."""
    rows = []
    if not prediction.empty:
        for look, group in prediction.groupby("i t~ [s]"):
            if group["t~ [s]"].nunique() > 1:
                for _, r in group.sort_values("t~ [s]", ascending=False).iterrows():
                    rows.append(
                        {
                            "look-ahead [s]": float(look),
                            "t~ [s]": float(r["t~ [s]"]),
                            "i": int(r["i"]),
                            "RMS q^ error [rad]": float(r["RMS q^ error [rad]"]),
                        }
                    )
    return pd.DataFrame(rows)


def error_exponent(prediction: pd.DataFrame) -> float:
    """The exponent a of the first prediction's error e(t~) ~ t~^a: the least-squares slope of
    log e against log t~ over a :func:`prediction_table`'s rows with i = 1 (a first-order Taylor
    error has a = 2); NaN with fewer than two."""
    first = prediction[prediction["i"] == 1] if not prediction.empty else prediction
    if len(first) < 2:
        return float("nan")
    x, y = np.log(first["t~ [s]"].to_numpy(float)), np.log(first["RMS q^ error [rad]"].to_numpy(float))
    return float(np.polyfit(x, y, 1)[0])


def comparison_table(
    res: PaperResults, scenario: str, metric: str, plant: str = "ideal", reading: Reading | None = None
) -> pd.DataFrame:
    """Multi-Preview against predictive on ``metric`` (e.g. amsip_mean), paired by seed, per t~:
    means, spreads, mean paired difference, wins of predictive, Wilcoxon and paired-t p-values
    (one reading: ``reading``, else the printed one)."""
    if metric not in METRIC_NAMES:
        raise UnknownNameError(f"metric: unknown name {metric!r}; valid: {', '.join(METRIC_NAMES)}")
    res = _one(res, plant, reading)
    rows = []
    for tt in INTERVALS:
        mp = res.select(scenario, "multipreview", plant, tt).set_index("seed")[metric]
        pr = res.select(scenario, "predictive", plant, tt).set_index("seed")[metric]
        seeds = sorted(set(mp.index) & set(pr.index))
        if not seeds:
            continue
        a, b = mp.loc[seeds].to_numpy(float), pr.loc[seeds].to_numpy(float)
        d = b - a
        wil, tt_p = paired_tests(a, b)
        rows.append(
            {
                "t~ [s]": tt,
                "seeds": len(seeds),
                "Multi-Preview": _mean_sd(a),
                "predictive": _mean_sd(b),
                "mean diff": d.mean(),
                "rel diff": d.mean() / a.mean() if a.mean() != 0 else float("nan"),
                "predictive wins": f"{int(np.sum(d > 0))}/{len(d)}",
                "Wilcoxon p": wil,
                "paired t p": tt_p,
            }
        )
    return pd.DataFrame(rows)


def jump_table(
    res: PaperResults,
    scenario: str = "straight",
    plant: str = "ideal",
    around: float = 9.0,
    reading: Reading | None = None,
) -> pd.DataFrame:
    """Largest period-to-period change of the commanded velocity of joints 1 and 2 [rad/s] and of
    the prediction q^_1 of joint 1 [rad], within 0.5 s of ``around`` and over the rest of the run
    (seed-wise maxima, averaged over seeds), per controller and t~ (one reading)."""
    res = _one(res, plant, reading)
    rows = []
    for name in ("multipreview", "predictive"):
        for tt in INTERVALS:
            near_v, far_v, near_p, far_p, when = [], [], [], [], []
            for cid in res.select(scenario, name, plant, tt)["case_id"]:
                run = res.run(str(cid))
                t = run["t"][1:]
                dv = np.abs(np.diff(run["qdot"][:, :2], axis=0)).max(axis=1)
                win = np.abs(t - around) <= 0.5
                if not win.any() or win.all():
                    continue  # the run does not reach the window
                near_v.append(dv[win].max())
                far_v.append(dv[~win].max())
                when.append(t[np.argmax(dv)])
                if "q_hat" in run.info:
                    dp = np.abs(np.diff(run.info["q_hat"][:, 0, 0]))
                    near_p.append(dp[win].max())
                    far_p.append(dp[~win].max())
            if not near_v:
                continue
            rows.append(
                {
                    "controller": name,
                    "t~ [s]": tt,
                    "max |dqdot| near 9 s": np.mean(near_v),
                    "max |dqdot| elsewhere": np.mean(far_v),
                    "time of largest [s]": np.median(when),
                    "max |dq^1| near 9 s": np.mean(near_p) if near_p else np.nan,
                    "max |dq^1| elsewhere": np.mean(far_p) if far_p else np.nan,
                }
            )
    return pd.DataFrame(rows)


def _interval_text(d: Array, base: float) -> str:
    """The 95 % interval of the mean of ``d`` relative to ``base``, in percent."""
    lo, hi = mean_interval(d)
    if not np.isfinite(lo) or base == 0:
        return "n/a"
    return f"{100 * lo / base:+.1f} to {100 * hi / base:+.1f} %"


def _verdict(diff: float, p: float) -> str:
    if not np.isfinite(p) or p >= SIGNIFICANCE:
        return "no difference"
    return "predictive higher" if diff > 0 else "Multi-Preview higher"


def _reading_cells(r: Reading, varying: list[str]) -> dict[str, object]:
    names = {
        "joints": "mask",
        "preview_end": "preview_end",
        "tool_length": "tool [m]",
        "kv": "Kv",
        "plant": "plant",
        "duration": "path [s]",
    }
    return {names[k]: getattr(r, k) for k in varying}


def _key(r: Reading) -> dict[str, object]:
    """The reading's fields but the plant, as :meth:`PaperResults.select` takes them."""
    return {k: getattr(r, k) for k in READING_FIELDS if k != "plant"}


def _varying(readings: list[Reading]) -> list[str]:
    """The reading fields that take more than one value among ``readings`` (at least "mask")."""
    out = [k for k in READING_FIELDS if len({getattr(r, k) for r in readings}) > 1]
    return out or ["joints"]


def readings_table(res: PaperResults, scenario: str, metric: str) -> pd.DataFrame:
    """Claim 4 against every reading with runs of both controllers: per reading and t~, the two
    means, the relative paired difference (predictive - Multi-Preview) with its 95 % interval,
    predictive's wins, the p-values and the verdict of this table alone (paired-t p <
    :data:`SIGNIFICANCE`, uncorrected; :func:`claim_tables` corrects across the family); the
    default bundle (the project's default for each reading) first."""
    if metric not in METRIC_NAMES:
        raise UnknownNameError(f"metric: unknown name {metric!r}; valid: {', '.join(METRIC_NAMES)}")
    readings = res.readings(scenario)
    varying = _varying(readings)
    rows = []
    for r in readings:
        for tt in INTERVALS:
            key = _key(r)
            mp = res.select(scenario, "multipreview", r.plant, tt, **key).set_index("seed")[metric]
            pr = res.select(scenario, "predictive", r.plant, tt, **key).set_index("seed")[metric]
            seeds = sorted(set(mp.index) & set(pr.index))
            if not seeds:
                continue
            a, b = mp.loc[seeds].to_numpy(float), pr.loc[seeds].to_numpy(float)
            wil, tp = paired_tests(a, b)
            d = b - a
            rows.append(
                _reading_cells(r, varying)
                | {
                    "t~ [s]": tt,
                    "seeds": len(seeds),
                    "Multi-Preview": _mean_sd(a),
                    "predictive": _mean_sd(b),
                    "rel diff": d.mean() / a.mean() if a.mean() != 0 else float("nan"),
                    "95 % interval": _interval_text(d, float(a.mean())),
                    "predictive wins": f"{int(np.sum(d > 0))}/{len(d)}",
                    "Wilcoxon p": wil,
                    "paired t p": tp,
                    "verdict": _verdict(float(d.mean()), tp),
                }
            )
    return pd.DataFrame(rows)


def _corrected(tables: list[pd.DataFrame]) -> list[pd.DataFrame]:
    """``tables`` (of :func:`readings_table`) with Holm's adjusted p across all their rows ("Holm
    p") and the verdict at it; the verdict of each table alone kept as "verdict, uncorrected"."""
    adjusted = holm(np.concatenate([t["paired t p"].to_numpy(float) for t in tables if len(t)] or [np.empty(0)]))
    out, start = [], 0
    for t in tables:
        t = t.copy()
        if len(t):
            p = adjusted[start : start + len(t)]
            start += len(t)
            t["verdict, uncorrected"] = t["verdict"]
            t["Holm p"] = p
            t["verdict"] = [_verdict(float(d), float(q)) for d, q in zip(t["rel diff"], p, strict=True)]
        out.append(t)
    return out


def claim_tables(res: PaperResults) -> dict[tuple[str, str], pd.DataFrame]:
    """:func:`readings_table` of each (scene, metric) of :data:`CLAIM_METRICS`, corrected together:
    the family is every verdict of claim 4 (every reading, t~, scene and index), its paired-t p
    adjusted by Holm's method ("Holm p"), the verdict at the adjusted p ("verdict") beside the
    uncorrected one ("verdict, uncorrected")."""
    tables = _corrected([readings_table(res, scn, metric) for scn, metric in CLAIM_METRICS])
    return dict(zip(CLAIM_METRICS, tables, strict=True))


_MARK = {"predictive higher": "+", "Multi-Preview higher": "-", "no difference": "="}


def _mark(verdict: str, uncorrected: str) -> str:
    """The verdict's sign; a sign in parentheses where it holds uncorrected but not after Holm."""
    if verdict == "no difference" and uncorrected != verdict:
        return f"({_MARK[uncorrected]})"
    return _MARK[verdict]


def verdict_table(res: PaperResults, scenario: str, metric: str) -> pd.DataFrame:
    """:func:`readings_table` in one row per reading: per t~ the relative paired difference
    (predictive - Multi-Preview), predictive's wins and the verdict's sign after Holm's correction
    (+ predictive higher, - Multi-Preview higher, = no difference; (+) or (-) where the difference
    is significant alone but not after the correction). The family is claim 4's
    (:func:`claim_tables`) where (``scenario``, ``metric``) is one of :data:`CLAIM_METRICS`, else
    this table's rows."""
    key = (scenario, metric)
    table = claim_tables(res)[key] if key in CLAIM_METRICS else _corrected([readings_table(res, scenario, metric)])[0]
    if table.empty:
        return table
    keys = [c for c in table.columns if c not in _PER_INTERVAL]
    rows = []
    for values, g in table.groupby(keys, sort=False):
        row = dict(zip(keys, values if isinstance(values, tuple) else (values,), strict=True))
        row["seeds"] = int(g["seeds"].max())
        for _, r in g.iterrows():
            sign = _mark(r["verdict"], r["verdict, uncorrected"])
            cell = f"{100 * r['rel diff']:+.1f} % ({r['predictive wins']}) {sign}"
            row[f"t~ = {r['t~ [s]']:g} s"] = cell
        rows.append(row)
    return pd.DataFrame(rows)


_PER_INTERVAL = (
    "t~ [s]",
    "seeds",
    "Multi-Preview",
    "predictive",
    "rel diff",
    "95 % interval",
    "predictive wins",
    "Wilcoxon p",
    "paired t p",
    "verdict",
    "verdict, uncorrected",
    "Holm p",
)


def _event(run: Run) -> tuple[float, float, float]:
    """(time [s], size [rad/s], the largest change elsewhere [rad/s]) of ``run``'s velocity event
    after :data:`SETTLE`; elsewhere: more than 0.5 s from the event, after SETTLE."""
    t = run["t"][1:]
    dv = np.abs(np.diff(run["qdot"], axis=0)).max(axis=1)
    late = t > SETTLE
    if not late.any():
        return float("nan"), float("nan"), float("nan")
    i = int(np.argmax(np.where(late, dv, -np.inf)))
    rest = late & (np.abs(t - t[i]) > 0.5)
    return float(t[i]), float(dv[i]), float(dv[rest].max()) if rest.any() else float("nan")


def _omega_event(res: PaperResults, run: Run) -> float:
    """The time [s] of the largest period-to-period change of omega(q^_1(t)), the manipulability of
    the first predicted configuration (the paper's Fig. 11), after :data:`SETTLE`; NaN for a run
    without predictions (Multi-Preview)."""
    if "q_hat" not in run.info:
        return float("nan")
    t = run["t"][1:]
    dw = np.abs(np.diff(omega(res.robot(run), run.info["q_hat"][:, 0])))
    late = t > SETTLE
    return float(t[int(np.argmax(np.where(late, dw, -np.inf)))]) if late.any() else float("nan")


def _count_near(when: Array, at: float, near: float) -> str:
    """ "k/n": how many of the finite times ``when`` lie within ``near`` of ``at``; "n/a" if none is finite."""
    ok = np.isfinite(when)
    return f"{int(np.sum(np.abs(when[ok] - at) <= near))}/{int(ok.sum())}" if ok.any() else "n/a"


def _median(x: Array) -> float:
    """Median of the finite values (NaN if none)."""
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


def event_table(res: PaperResults, scenario: str = "straight", near: float = 0.25) -> pd.DataFrame:
    """Claim 3 against every reading: per reading, controller and t~, the median time of the
    velocity event, the time the previews leave the path (its end - t~: the last preview that
    sees the path), how many seeds have their event within ``near`` [s] of it and within 0.5 s of
    the paper's t = 9 s, and the median event size against the largest change elsewhere; for
    predictive control also the event of the predicted manipulability omega(q^_1) (Fig. 11): its
    median time and how many seeds have it within ``near`` of end - t~."""
    readings = res.readings(scenario)
    varying = _varying(readings)
    rows = []
    for r in readings:
        key = _key(r)
        for name in ("multipreview", "predictive"):
            for tt in INTERVALS:
                sel = res.select(scenario, name, r.plant, tt, **key)
                if not len(sel):
                    continue
                events, end = [], float("nan")
                for cid in sel["case_id"]:
                    run = res.run(str(cid))
                    end = float(res.scenario(run).trajectory.duration)
                    events.append((*_event(run), _omega_event(res, run)))
                when, size, rest, w_when = (np.array(x, dtype=float) for x in zip(*events, strict=True))
                if not np.isfinite(when).any():
                    continue
                leave = end - tt
                rows.append(
                    _reading_cells(r, varying)
                    | {
                        "controller": name,
                        "t~ [s]": tt,
                        "seeds": len(when),
                        "event at [s] (median)": _median(when),
                        "end - t~ [s]": leave,
                        f"within {near:g} s of end - t~": f"{int(np.sum(np.abs(when - leave) <= near))}/{len(when)}",
                        "within 0.5 s of 9 s": f"{int(np.sum(np.abs(when - 9.0) <= 0.5))}/{len(when)}",
                        "event size [rad/s]": _median(size),
                        "largest elsewhere [rad/s]": _median(rest),
                        "omega^ event at [s] (median)": _median(w_when),
                        f"omega^ within {near:g} s of end - t~": _count_near(w_when, leave, near),
                    }
                )
    return pd.DataFrame(rows)


def _tau(row: pd.Series) -> float:
    """tau = t~ sum_i i k_i of a row's effective parameters [s]."""
    p = json.loads(row["effective_params"])
    count = int(p.get("count", 3))
    w = p.get("weights", "normalised")
    k = (
        np.full(count, 1.0 / count)
        if w == "normalised"
        else np.ones(count)
        if w in ("unit", "printed")
        else np.asarray(w)
    )
    return float(row["interval"]) * float(np.sum(np.arange(1, count + 1) * k))


_LABEL = {"multipreview": "Multi-Preview", "predictive": "predictive"}


def gain_table(res: PaperResults, scenario: str, metric: str, plant: str = "ideal") -> pd.DataFrame:
    """The gain equivalence against the data: per t~, each controller's best Kv (highest mean of
    ``metric`` over the seeds every Kv has; predictive control's below its stability bound) and that
    mean, whether the best lies inside the grid or at its end ("best at"), the two best compared
    paired by seed; and predictive control at Kv against Multi-Preview control at the matched gain
    Kv / (1 + Kv tau), where the runs have it (within 5e-4 1/s); and ``pinv`` (no null-space pull,
    Kv = 0 of both laws) where the runs have it. Rows of the default bundle's mask, preview_end,
    tool and path only."""
    rows = []
    base = {k: v for k, v in _key(DEFAULT_BUNDLE).items() if k != "kv"}
    pinv = res.select(scenario, "pinv", plant, None, **{k: v for k, v in base.items() if k != "joints"})
    for tt in INTERVALS:
        sel = {n: res.select(scenario, n, plant, tt, **base) for n in ("multipreview", "predictive")}
        if any(len(s) == 0 for s in sel.values()) or min(s["kv"].nunique() for s in sel.values()) < 2:
            continue
        # predictive control's best Kv: below its stability bound 1 / (tau + h/2) (beyond it the joints
        # oscillate at their speed limits, docs/method.md section 5)
        first = sel["predictive"].iloc[0]
        h = res.scenario(res.run(str(first["case_id"]))).h
        stable = sel["predictive"]["kv"] < 1.0 / (_tau(first) + h / 2)
        sel["predictive"] = sel["predictive"][stable]
        best, ends = {}, []
        for n, s in sel.items():
            # the seeds every Kv has (a directory with more seeds at one Kv must not tilt its mean)
            common = set.intersection(*(set(g["seed"]) for _, g in s.groupby("kv")))
            s = sel[n] = s[s["seed"].isin(common)]
            means = s.groupby("kv")[metric].mean()
            best[n] = (float(means.idxmax()), float(means.max()))
            if len(means) > 1 and best[n][0] in (means.index.min(), means.index.max()):
                end = "lowest" if best[n][0] == means.index.min() else "highest"
                ends.append(f"{_LABEL[n]}: {end} Kv")
        a = sel["multipreview"][np.isclose(sel["multipreview"]["kv"], best["multipreview"][0])].set_index("seed")
        b = sel["predictive"][np.isclose(sel["predictive"]["kv"], best["predictive"][0])].set_index("seed")
        seeds = sorted(set(a.index) & set(b.index))
        x, y = a.loc[seeds, metric].to_numpy(float), b.loc[seeds, metric].to_numpy(float)
        _, tp = paired_tests(x, y)
        row: dict[str, object] = {
            "t~ [s]": tt,
            "best Kv, Multi-Preview": best["multipreview"][0],
            "Multi-Preview at it": _mean_sd(x),
            "best Kv, predictive": best["predictive"][0],
            "predictive at it": _mean_sd(y),
            "best at": "; ".join(ends) or "inside both grids",
            "rel diff (best vs best)": (y.mean() - x.mean()) / x.mean() if len(seeds) else float("nan"),
            "95 % interval (best vs best)": _interval_text(y - x, float(x.mean())) if len(seeds) else "n/a",
            "p (best vs best)": tp,
            "verdict (best vs best)": _verdict(float((y - x).mean()), tp) if len(seeds) else "n/a",
        }
        pr = sel["predictive"][np.isclose(sel["predictive"]["kv"], DEFAULT_BUNDLE.kv)]
        if len(pr):
            kv_eq = DEFAULT_BUNDLE.kv / (1 + DEFAULT_BUNDLE.kv * _tau(pr.iloc[0]))
            mp = sel["multipreview"][np.abs(sel["multipreview"]["kv"] - kv_eq) <= 5e-4].set_index("seed")
            pr = pr.set_index("seed")
            seeds = sorted(set(mp.index) & set(pr.index))
            if seeds:
                u, v = mp.loc[seeds, metric].to_numpy(float), pr.loc[seeds, metric].to_numpy(float)
                row |= {
                    "matched Kv": kv_eq,
                    "predictive at 0.3 vs Multi-Preview at matched Kv": (v.mean() - u.mean()) / u.mean(),
                    "95 % interval (matched)": _interval_text(v - u, float(u.mean())),
                    "p (matched)": paired_tests(u, v)[1],
                    "largest paired rel diff": float(np.max(np.abs(v - u) / np.abs(u))),
                }
        if len(pinv):  # deterministic: the harness runs it once, whatever the seeds
            z = pinv[metric].to_numpy(float)
            row["pinv (no pull)"] = _mean_sd(z) if len(z) > 1 else f"{z[0]:.4g} (one run)"
        rows.append(row)
    return pd.DataFrame(rows)


def reproduction_text(res: PaperResults) -> list[str]:
    """The Markdown lines of the claims' tables (what ``redopt reproduce`` prints)."""
    dirs = ", ".join(f"`{d}`" for d in res.directories)
    lines = ["# Reproduction tables", "", f"From {dirs} ({len(res.table)} cases).", ""]
    lines += ["## Readings", "", "| reading | cases |", "| --- | --- |"]
    ok = res.table[res.table["status"] == "ok"]
    for r in res.readings():
        n = int(len(res.only(r, every_plant=False).table.query("status == 'ok'")))
        mark = " (default bundle)" if r == DEFAULT_BUNDLE else " (most likely)" if r == MOST_LIKELY else ""
        lines.append(f"| {r.text()}{mark} | {n} |")
    lines += ["", f"{len(ok)} of {len(res.table)} cases ok.", ""]
    main = res.main_reading()
    if main is not None:
        lines += [f"## Claims 1 and 2: prediction error ({main.text()})", ""]
        for scn in ("straight", "curve"):
            pred = prediction_table(res, scn, main.plant, main)
            lines += [f"### {scn}", "", markdown_table(pred), ""]
            a = error_exponent(pred)
            grows = f"; the i = 1 error grows as t~^{a:.2f}" if np.isfinite(a) else " (too few t~ for an exponent)"
            lines += [f"At equal look-ahead ({scn}){grows}:", ""]
            lines += [markdown_table(horizon_table(pred)), ""]
    lines += ["## Claim 3: velocity events", ""]
    for scn in ("straight", "curve"):
        lines += [f"### {scn}", "", markdown_table(event_table(res, scn)), ""]
    claims = claim_tables(res)
    family = sum(len(t) for t in claims.values())
    lines += [
        "## Claim 4: Multi-Preview against predictive, per reading",
        "",
        "Per t~: (predictive - Multi-Preview) / Multi-Preview, paired by seed, predictive's wins, and the verdict"
        f" (+ predictive higher, - Multi-Preview higher, = no difference; paired t, p < {SIGNIFICANCE:g} after"
        f" Holm's correction across the {family} verdicts below; (+) or (-): significant alone, not after it).",
        "",
    ]
    for scn, metric in CLAIM_METRICS:
        lines += [f"### {scn}: {metric}", "", markdown_table(verdict_table(res, scn, metric)), ""]
    lines += ["## Claim 4 in detail", ""]
    for (scn, metric), table in claims.items():
        lines += [f"### {scn}: {metric}", "", markdown_table(table), ""]
    gains = [(scn, metric, gain_table(res, scn, metric)) for scn, metric in CLAIM_METRICS[:2]]
    if any(len(g) for _, _, g in gains):
        lines += ["## Gain equivalence: each controller at its best Kv, and at matched gain", ""]
        for scn, metric, g in gains:
            lines += [f"### {scn}: {metric}", "", markdown_table(g), ""]
    return lines


def write_reproduction(directory: str | Path, out: str | Path | None = None, *more: str | Path) -> Path:
    """Write ``reproduction.md`` (the tables) and the paper's figures (of the default bundle, or
    the nearest one there is) into ``out`` (default DIRECTORY/reproduction), from ``directory``
    and any ``more``; return the Markdown path."""
    res = load_paper(directory, *more)
    if out:
        out = root = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    else:  # inside a results directory: nothing followed out of it
        root = Path(directory)
        no_links("reproduction", root)
        out = make_dirs("reproduction", root)
    no_links(os.path.abspath(out), root)  # a link planted among its files is refused before any is written
    lines = reproduction_text(res)
    main = res.main_reading()
    figures = paper_figures(res.only(main), out, root=root) if main is not None else []
    if MOST_LIKELY in res.readings("straight") and MOST_LIKELY != main:  # Figs. 7-9, 11 under claim 3's reading
        likely = res.only(MOST_LIKELY)
        jobs = {
            "angles_straight_q1": lambda: angle_figure(likely, "straight", 0),
            "angles_straight_q2": lambda: angle_figure(likely, "straight", 1),
            "velocity_straight": lambda: velocity_figure(likely, "straight"),
            "omega_straight": lambda: omega_figure(likely, "straight"),
        }
        for name, make in jobs.items():
            figures.append(save_figure(make(), out / f"{name}_{MOST_LIKELY.preview_end}.png", root, dpi=90))
    if len({r.preview_end for r in res.readings("straight")}) > 1:  # claim 3 against preview_end
        figures.append(save_figure(event_figure(res, "straight"), out / "events_straight.png", root, dpi=90))
    lines += ["## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figures] + [""]
    write_text(os.path.abspath(out / "reproduction.md"), "\n".join(lines), root)
    return out / "reproduction.md"
