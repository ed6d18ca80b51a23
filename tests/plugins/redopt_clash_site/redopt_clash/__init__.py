"""A test plug-in that declares the resolver name ``qp`` a second time (a name clash)."""

from __future__ import annotations

from solvers.pinv import Pinv


class OtherQP(Pinv):
    """Not the built-in QP: tracks like pinv."""

    name = "qp"
