"""Peers: other libraries' differential IK behind our resolver interface, on models built from our
robot and world, tracking our task (docs/resolvers.md, "Peers").

- :mod:`.shared`: the settings they share (our ``qp``'s distances and gains), the mapping of our hand
  task onto a frame task, and the step's bookkeeping.
- :mod:`.pink`: ``pink`` (pin-pink on pinocchio, coal distances).
- :mod:`.mink`: ``mink`` (mink on MuJoCo).
- :mod:`.drake`: ``drake`` (pydrake's DoDifferentialInverseKinematics; no collision rows).

Their libraries are imported in ``reset`` only: without them ``redopt list`` still lists the peers
(with the install command, ``pip install "redopt[peers]"``) and running one is a one-line
ConfigError. ``all_resolvers = true`` leaves them out (``in_default_suite = False``);
benchmarks/peers.toml names them.
"""

from __future__ import annotations

from solvers.peers.drake import Drake
from solvers.peers.mink import Mink
from solvers.peers.pink import Pink

__all__ = ["Pink", "Mink", "Drake"]
