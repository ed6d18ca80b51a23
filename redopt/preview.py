"""What the measurement block returns for a preview it cannot see: past the path's end, or
beyond the view window (docs/method.md, Readings).

The paper's controllers weigh their p previews with k_i (Eq. 7). A preview time t + i t~ after
the path's end (or beyond ``window``) has no target in view. The scenario's ``preview_end``
decides what happens to it:

- ``"hold"`` (default): the target is the path's end point (the window's edge), full weight k_i;
- ``"drop"``: weight 0, the others unchanged (sum k_i falls, so does the pull);
- ``"renormalise"``: weight 0, the others rescaled to keep sum k_i (none left: all 0).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["PREVIEW_END", "PreviewEnd", "preview_weights"]

PreviewEnd = Literal["hold", "drop", "renormalise"]
PREVIEW_END: tuple[str, ...] = ("hold", "drop", "renormalise")

Array = NDArray[np.float64]


def preview_weights(k: Array, in_view: NDArray[np.bool_], rule: str) -> Array:
    """The weights k_i (p,) of previews with ``in_view`` (p,) under ``rule`` (see the module)."""
    k = np.asarray(k, dtype=np.float64)
    if rule == "hold" or bool(np.all(in_view)):
        return k
    if rule not in PREVIEW_END:
        raise ValueError(f"preview_end: expected one of {', '.join(PREVIEW_END)}, got {rule!r}")
    kept = np.where(in_view, k, 0.0)
    if rule == "drop":
        return kept
    total = float(kept.sum())
    return kept * (float(k.sum()) / total) if total != 0.0 else kept
