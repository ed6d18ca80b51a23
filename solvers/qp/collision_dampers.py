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

from typing import Any

import casadi as ca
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
        self._record = Inequalities(
            G=np.zeros((3 * pairs, dof + slacks)), h=np.zeros(3 * pairs), active=np.zeros(3 * pairs, dtype=bool)
        )

    @property
    def record(self) -> Inequalities:
        """The arrays :meth:`compute` fills (all rows zero and inactive before the first call)."""
        return self._record

    @property
    def params(self) -> tuple[float, float, float]:
        """(d_i [m], d_s [m], xi [m/s]), the parameters of :meth:`symbolic`."""
        return self.influence, self.safety, self.gain

    @staticmethod
    def symbolic(sym: dict[str, Any], influence: Any, safety: Any, gain: Any) -> tuple[Any, Any, Any]:
        """SX (rows (3 K x dof) n^T J_p, 0 where inactive; bounds (3 K) [m/s]; active (3 K), 1 or 0)
        from a geometry kernel's expressions ``sym`` (``KernelTerms``) and the settings (numbers
        or symbols)."""
        n = sym["distance_gradient"].shape[1]
        dist = ca.vertcat(sym["distance"], sym["end_distance"][:, 0], sym["end_distance"][:, 1])
        grads = ca.vertcat(sym["distance_gradient"], sym["start_gradient"], sym["end_gradient"])
        active = ca.if_else(dist < influence, 1.0, 0.0)
        rows = -grads * ca.repmat(active, 1, n)  # n^T J = -d distance / dq
        ratio = (dist - safety) / (influence - safety)
        bound = ca.if_else(dist < influence, ca.fmax(gain * ratio, -gain), INACTIVE_BOUND)
        return rows, bound, active

    def compute(
        self, rows: Array, bound: Array, active: Array, geo: Geometry | None = None, velocity: Array | None = None
    ) -> Inequalities:
        """The rows from :meth:`symbolic`'s values; in a dynamic scene ``velocity`` (K, 3), each
        pair's body velocity [m/s], adds n^T v_o to the active bounds (the normals from ``geo``)."""
        G, h, act = self._record
        G[:, : self._n] = rows
        h[:] = bound
        np.greater(active, 0.5, out=act)
        if velocity is not None:
            if geo is None:
                raise ValueError("CollisionDampers.compute: a body's velocity needs the geometry's normals")
            v = np.asarray(velocity, dtype=float)
            normals = np.concatenate([geo.normal, geo.end_normal[:, 0], geo.end_normal[:, 1]])  # rows' order
            h += np.where(act, np.einsum("ki,ki->k", normals, np.concatenate([v, v, v])), 0.0)
        return self._record
