"""The reproduction of Hou et al. (docs/reproduction.md): tables and figures from a results
directory of ``benchmarks/paper.toml`` (``redopt reproduce DIR``).

``results`` loads the directory (:func:`load_paper`), ``reproduction`` computes the tables and
writes ``reproduction.md``, ``figures`` draws the paper's figures. Each run is analysed with its
own scenario's robot.
"""

from __future__ import annotations

from .figures import angle_figure, index_figure, omega_figure, paper_figures, velocity_figure
from .reproduction import comparison_table, jump_table, prediction_table, write_reproduction
from .results import INTERVALS, PaperResults, load_paper

__all__ = [
    "INTERVALS",
    "PaperResults",
    "angle_figure",
    "comparison_table",
    "index_figure",
    "jump_table",
    "load_paper",
    "omega_figure",
    "paper_figures",
    "prediction_table",
    "velocity_figure",
    "write_reproduction",
]
