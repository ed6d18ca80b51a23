"""The reproduction of Hou et al. (docs/reproduction.md): tables and figures from results
directories of ``benchmarks/paper.toml`` and its sensitivity suites (``redopt reproduce DIR ...``).

``results`` loads the directories (:func:`load_paper`) with each case's :class:`Reading` (Eq. 8's
mask, preview_end, tool, Kv, plant), ``reproduction`` computes the tables of the claims against
the readings and writes ``reproduction.md``, ``figures`` draws the paper's figures. Each run is
analysed with its own scenario's robot.
"""

from __future__ import annotations

from .figures import (
    angle_figure,
    difference_figure,
    event_figure,
    index_figure,
    omega_figure,
    paper_figures,
    scene_figure,
    velocity_figure,
)
from .reproduction import (
    claim_tables,
    comparison_table,
    error_exponent,
    event_table,
    gain_table,
    horizon_table,
    jump_table,
    prediction_table,
    readings_table,
    reproduction_text,
    verdict_table,
    write_reproduction,
)
from .results import DEFAULT_BUNDLE, INTERVALS, MOST_LIKELY, PaperResults, Reading, load_paper

__all__ = [
    "INTERVALS",
    "MOST_LIKELY",
    "DEFAULT_BUNDLE",
    "PaperResults",
    "Reading",
    "angle_figure",
    "claim_tables",
    "comparison_table",
    "difference_figure",
    "event_figure",
    "event_table",
    "gain_table",
    "index_figure",
    "jump_table",
    "load_paper",
    "omega_figure",
    "paper_figures",
    "prediction_table",
    "horizon_table",
    "error_exponent",
    "readings_table",
    "reproduction_text",
    "scene_figure",
    "velocity_figure",
    "verdict_table",
    "write_reproduction",
]
