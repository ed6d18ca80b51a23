"""The tables of the reproduction of Hou et al. for the four claims of docs/method.md section 8,
and ``reproduction.md`` with them and the figures (``redopt reproduce DIR``).

Conventions. For the predictive runs, ``q^_i(t)`` is the prediction made at t of q(t + i t~)
(``info/q_hat``); its error is ``|q^_i(t) - q(t + i t~)|`` (2-norm over the joints [rad]) over the t
where t + i t~ is inside the run. The *lead* of a prediction is the shift s in [0, 2 i t~] that
minimises the RMS of ``q^_i(t) - q(t + s)``: s > 0 means the prediction runs ahead of the arm.
Comparisons of the controllers pair runs with the same seed (the GA's draws differ between the
two controllers, so the pairing controls only for the seed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from ..bench.report import markdown_table
from ..errors import UnknownNameError
from ..manipulability import omega
from ..metrics import METRIC_NAMES
from ..run import Run
from .figures import paper_figures
from .results import INTERVALS, PaperResults, load_paper

__all__ = ["prediction_table", "comparison_table", "jump_table", "write_reproduction"]

Array = NDArray[np.float64]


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


def prediction_table(res: PaperResults, scenario: str, plant: str = "ideal") -> pd.DataFrame:
    """Per t~ and i: prediction error of q^ [rad] and of omega(q^), against the error of not
    predicting (q(t) for q(t + i t~)), and the lead [s]; means over the seeds."""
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


def comparison_table(res: PaperResults, scenario: str, metric: str, plant: str = "ideal") -> pd.DataFrame:
    """Multi-Preview against predictive on ``metric`` (e.g. amsip_mean), paired by seed, per t~:
    means, spreads, mean paired difference, wins of predictive, Wilcoxon and paired-t p-values."""
    if metric not in METRIC_NAMES:
        raise UnknownNameError(f"metric: unknown name {metric!r}; valid: {', '.join(METRIC_NAMES)}")
    rows = []
    for tt in INTERVALS:
        mp = res.select(scenario, "multipreview", plant, tt).set_index("seed")[metric]
        pr = res.select(scenario, "predictive", plant, tt).set_index("seed")[metric]
        seeds = sorted(set(mp.index) & set(pr.index))
        if not seeds:
            continue
        a, b = mp.loc[seeds].to_numpy(float), pr.loc[seeds].to_numpy(float)
        d = b - a
        wil = stats.wilcoxon(d).pvalue if len(d) > 1 and np.any(d != 0) else float("nan")
        tt_p = stats.ttest_rel(b, a).pvalue if len(d) > 1 and np.any(d != d[0]) else float("nan")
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
    res: PaperResults, scenario: str = "straight", plant: str = "ideal", around: float = 9.0
) -> pd.DataFrame:
    """Largest period-to-period change of the commanded velocity of joints 1 and 2 [rad/s] and of
    the prediction q^_1 of joint 1 [rad], within 0.5 s of ``around`` and over the rest of the run
    (seed-wise maxima, averaged over seeds), per controller and t~."""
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


def write_reproduction(directory: str | Path, out: str | Path | None = None) -> Path:
    """Write ``reproduction.md`` (the tables) and the paper's figures into ``out``
    (default DIRECTORY/reproduction); return the Markdown path."""
    res = load_paper(directory)
    out = Path(out) if out else Path(directory) / "reproduction"
    out.mkdir(parents=True, exist_ok=True)
    plants = sorted(res.table["plant"].unique())
    lines = ["# Reproduction tables", "", f"From `{directory}` ({len(res.table)} cases).", ""]
    for plant in plants:
        lines += [f"## Plant {plant}", ""]
        for scn, metric in (
            ("straight", "amsip_mean"),
            ("curve", "amsi_mean"),
            ("straight", "amsi_mean"),
            ("curve", "amsip_mean"),
        ):
            lines += [
                f"### {scn}: {metric}, Multi-Preview against predictive",
                "",
                markdown_table(comparison_table(res, scn, metric, plant)),
                "",
            ]
        for scn in ("straight", "curve"):
            lines += [f"### {scn}: prediction error", "", markdown_table(prediction_table(res, scn, plant)), ""]
        lines += [
            "### straight: velocity and prediction jumps",
            "",
            markdown_table(jump_table(res, "straight", plant)),
            "",
        ]
    figures = paper_figures(res, out)
    lines += ["## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figures] + [""]
    path = out / "reproduction.md"
    path.write_text("\n".join(lines))
    return path
