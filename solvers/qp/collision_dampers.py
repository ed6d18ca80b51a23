"""The QP's collision velocity dampers, three rows per link-body pair::

    n^T J_p q_dot <= xi (d - d_s) / (d_i - d_s)        [m/s], for rows with d < d_i

d [m]: the signed distance at a witness point p of the link's axis segment, n the unit normal
from p towards the body, J_p the position Jacobian of p [m/rad], so that n^T J_p = -d d / dq (the
kernel's ``distance_gradient``). Rows k, K + k and 2 K + k are pair k's closest axis point,
segment start and segment end (a capsule nearly parallel to a face has its closest point jump
between the ends). The bound is clipped below at -xi: a start inside a body gets a row that points out. Rows
with d >= d_i are inactive: G = 0, h = 1e9.

In a dynamic scene the bound also carries the body's measured velocity v_o (as NEO does): the
distance changes at -n^T J_p q_dot + n^T v_o, so a row reads
n^T J_p q_dot <= xi (d - d_s) / (d_i - d_s) + n^T v_o (a body moving away allows more approach
speed, one coming closer demands that the link retreat).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redopt.geometry import Geometry
from solvers.qp.problem import Inequalities

__all__ = ["CollisionDampers", "INACTIVE_BOUND"]

Array = NDArray[np.float64]

INACTIVE_BOUND = 1e9
"""[m/s] h of an inactive row (finite: some backends refuse infinite bounds)."""


class CollisionDampers:
    """G x <= h for x = (q_dot, delta), G's slack columns zero.

    Args:
        pairs: Number K of link-body pairs (3 K rows).
        dof: Number n of joints.
        slacks: Number m of task slacks.
        influence: d_i [m]: rows closer than this are active.
        safety: d_s [m]: the distance the damper keeps (< d_i).
        gain: xi [m/s]: approach speed allowed at d_i.
    """

    def __init__(self, pairs: int, dof: int, slacks: int, influence: float, safety: float, gain: float) -> None:
        self.influence, self.safety, self.gain = influence, safety, gain
        self._K, self._n = pairs, dof
        self._dist = np.zeros(3 * pairs)
        self._record = Inequalities(
            G=np.zeros((3 * pairs, dof + slacks)), h=np.zeros(3 * pairs), active=np.zeros(3 * pairs, dtype=bool)
        )

    @property
    def record(self) -> Inequalities:
        """The arrays :meth:`compute` fills (all rows zero and inactive before the first call)."""
        return self._record

    def compute(self, geo: Geometry, velocity: Array | None = None) -> Inequalities:
        """The rows at the configuration of ``geo`` (the kernel's distances and gradients);
        ``velocity`` (K, 3): each pair's body velocity [m/s] (a dynamic scene), else none."""
        K, n = self._K, self._n
        dist, (G, h, active) = self._dist, self._record
        dist[:K] = geo.distance
        dist[K:] = geo.end_distance.T.ravel()
        G[:K, :n] = geo.distance_gradient
        G[K:, :n] = geo.end_distance_gradient.transpose(1, 0, 2).reshape(2 * K, n)
        np.less(dist, self.influence, out=active)
        G[:, :n] *= np.where(active, -1.0, 0.0)[:, None]  # n^T J = -d distance / dq
        ratio = (dist - self.safety) / (self.influence - self.safety)
        h[:] = np.where(active, np.maximum(self.gain * ratio, -self.gain), INACTIVE_BOUND)
        if velocity is not None:
            v = np.asarray(velocity, dtype=float)
            normals = np.concatenate([geo.normal, geo.end_normal[:, 0], geo.end_normal[:, 1]])  # rows' order
            h += np.where(active, np.einsum("ki,ki->k", normals, np.concatenate([v, v, v])), 0.0)
        return self._record
