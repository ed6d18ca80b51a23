"""redopt IK: a qpbenchmark test set of the QPs that redopt's QP resolver solved, one per control
period of one logged run (``redopt export-qps RUN_DIR OUT`` copies this file into OUT, beside the
problems).

Self-contained (numpy and qpbenchmark only): it reads ``manifest.json`` and the ``.npz`` problems
of its own folder. Each ``.npz`` holds P, q, G, h, A, b, lb, ub of min 1/2 x^T P x + q^T x
s.t. G x <= h, A x = b, lb <= x <= ub, with x = (q_dot [rad/s], delta [m/s]); G and h have no
rows when no collision damper was active. Run it with::

    qpbenchmark OUT/redopt_ik.py --results-path OUT/results.csv run --author NAME
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import qpbenchmark

FOLDER = Path(__file__).resolve().parent
"""The folder of this file, where its problems are."""
KEYS = ("P", "q", "G", "h", "A", "b", "lb", "ub")
"""The arrays of a problem file, in qpsolvers' order."""


def load_problem(path: Path) -> Any:
    """The ``qpbenchmark.Problem`` of one ``.npz`` file, named for the file."""
    with np.load(path, allow_pickle=False) as data:
        arrays: dict[str, Any] = {key: np.array(data[key], dtype=float) for key in KEYS}
    if arrays["G"].shape[0] == 0:  # no active collision damper this period
        arrays["G"] = arrays["h"] = None
    return qpbenchmark.Problem(**arrays, name=path.stem)


class RedoptIk(qpbenchmark.TestSet):
    """The periods of one redopt run, in order (``manifest.json`` says which run)."""

    def __init__(self) -> None:
        self.manifest: dict[str, Any] = json.loads((FOLDER / "manifest.json").read_text())
        super().__init__()

    @property
    def title(self) -> str:
        return f"redopt IK test set: {self.manifest['title']}"

    @property
    def description(self) -> str:
        return str(self.manifest["description"])

    @property
    def sparse_only(self) -> bool:
        return False

    def __iter__(self) -> Iterator[Any]:
        for entry in self.manifest["problems"]:
            yield load_problem(FOLDER / entry["file"])
