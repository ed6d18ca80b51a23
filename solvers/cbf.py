"""``cbf``: a control-barrier-function safety filter over any resolver's command (Ames et al. 2017).

Each period the nominal resolver (``nominal``: a name, or a label such as ``gradient(gain=50)``)
gives its command u_nom = q_dot_nom(t, q); the filter commands the joint velocity nearest to it that
keeps every link-body pair's barrier h_k = d_k - d_s from falling faster than a linear class-K
function allows::

    min  |u - u_nom|^2
    s.t. dh_k/dt = grad d_k . u + n_k . v_k >= -alpha h_k     for pairs with d_k < d_i
         -v_max <= u <= v_max

by default (``keep_task``) as priorities: the barriers and speed limits, then the nominal hand
velocity J u = J u_nom, then u = u_nom, so that the filter changes the null-space motion first
and the hand's only where the barriers leave no other way (``keep_task = false``: the plain
filter above, every direction alike);

with d_k the signed distance of pair k at its closest axis point, grad d_k = -n_k^T J_k its
gradient [m/rad] (the compiled geometry kernel's), v_k the pair's body velocity in a dynamic scene
(0 in a static one). Where no pair is within d_i and u_nom is within the speed limits, the nominal
command passes unchanged (its feedback law included). The rows are one priority level (DAQP's
hierarchical least squares, as ``solvers.qp.hierarchy``): when they cannot all be met (a start
inside d_s between two bodies), their violation is minimised in least squares and u is the nearest
such velocity. A filtered command is the nominal one plus the correction u - u_nom, held over the
period (a nominal law keeps its feedback at the RK4 stages; at t it equals u).
"""

from __future__ import annotations

import re
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray

from redopt import registry
from redopt.errors import ConfigError, RedoptError
from redopt.geometry import Geometry, GeometryKernel
from redopt.resolver import Command, Observation, Resolver, setting
from redopt.scenario import Scenario
from redopt.settings import require_less
from solvers.qp.hierarchy import PRIMAL_TOL

__all__ = ["CBF", "parse_nominal"]

Array = NDArray[np.float64]
_NONE = -1e30  # DAQP's "no bound"
_EQUALITY = 5
_LABEL = re.compile(r"^\s*([A-Za-z0-9_.+-]+)\s*(?:\((.*)\))?\s*$")


def parse_nominal(text: str) -> tuple[str, dict[str, Any]]:
    """A nominal resolver given as a suite label: ``"pinv"`` or ``"gradient(gain=50, kp=10)"`` ->
    (name, its parameters, checked against its declarations); ConfigError naming what is wrong."""
    m = _LABEL.match(text)
    if m is None:
        raise ConfigError(f"cbf: nominal: expected a resolver name or a label like gradient(gain=50), got {text!r}")
    name, inside = m.group(1), m.group(2)
    if name == CBF.name:
        raise ConfigError("cbf: nominal: the filter cannot filter itself")
    cls = registry.get(name)
    params: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in (inside or "").split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        spec = cls.parameters().get(key)
        if not sep or spec is None:
            settings = ", ".join(cls.parameters())
            raise ConfigError(
                f"cbf: nominal {text!r}: {item!r}: expected key=value with a setting of {name}: {settings}"
            )
        params[key] = registry.coerce_param(name, spec, value.strip())
    return name, params


class CBF(Resolver):
    """A safety filter: the velocity nearest the nominal resolver's with h_dot >= -alpha h per pair."""

    name = "cbf"
    geometry = "kernel"

    nominal: str = setting('The resolver filtered: a name or a label such as "gradient(gain=50)"', default="pinv")
    alpha: float = setting(
        "alpha of the linear class-K function: dh/dt >= -alpha h",
        default=5.0,
        unit="1/s",
        low=0.0,
        high=1e3,
        low_open=True,
    )
    safety_distance: float = setting("d_s: the barrier is h = d - d_s", default=0.005, unit="m", low=0.0, high=10.0)
    influence_distance: float = setting(
        "d_i: pairs closer than this get a barrier row", default=0.2, unit="m", low=0.0, high=10.0, low_open=True
    )
    keep_task: bool = setting(
        "Keep the nominal hand velocity J u = J u_nom where the barriers allow, changing the null-space "
        "motion first (true), or change u as little as possible in every direction alike (false)",
        default=True,
    )

    def check_settings(self) -> None:
        super().check_settings()
        require_less(self, "safety_distance", "influence_distance")
        name, params = parse_nominal(self.nominal)
        registry.get(name).check_requirements()  # a nominal whose modules are missing: refused with the install line
        try:
            registry.make(name, **params)
        except RedoptError:
            raise
        except Exception as e:  # a plug-in's constructor that fails
            raise ConfigError(f"cbf: nominal {self.nominal!r}: {type(e).__name__}: {e}") from e

    def check_scenario(self, scenario: Scenario) -> None:
        name, params = parse_nominal(self.nominal)
        registry.make(name, **params).check_scenario(scenario)

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        name, params = parse_nominal(self.nominal)
        self._nominal = registry.make(name, **params)
        self._nominal.reset(scenario, rng)
        world, n = scenario.world, scenario.robot.dof
        K = len(world.pairs)
        self._K, self._n = K, n
        self._kernel = (
            GeometryKernel(world, label=f"the CBF filter's geometry kernel for {scenario.name!r}") if K else None
        )
        self._vmax = scenario.robot.velocity_limit.copy()
        m = len(scenario.robot.task_rows) if self.keep_task else 0
        self._m, self._rows = m, list(scenario.robot.task_rows)
        # level 1: speed bounds and barrier rows; (keep_task) level 2: J u = J u_nom; last: u = u_nom
        rows = n + K + m + n
        self._A = np.zeros((rows, n))
        self._A[:n] = np.eye(n)
        self._A[n + K + m :] = np.eye(n)
        self._up = np.zeros(rows)
        self._lo = np.full(rows, _NONE)
        self._up[:n], self._lo[:n] = self._vmax, -self._vmax
        self._sense = np.zeros(rows, dtype=np.int32)
        self._sense[n + K :] = _EQUALITY
        levels = [0, n + K, n + K + m, rows] if m else [0, n + K, rows]
        self._breaks = np.array(levels, dtype=np.int32)

    def barrier_rows(self, obs: Observation) -> tuple[Array, Array, NDArray[np.bool_]]:
        """(G, b, active) at ``obs``: the rows G u <= b of every pair (K, n), (K,), and which pairs are
        within the influence distance (the others' rows are 0 <= 1e9)."""
        return self._barriers(obs, self._geometry_at(obs))

    def _geometry_at(self, obs: Observation) -> Geometry:
        """The compiled kernel at q(t), with a dynamic scene's bodies where they are seen."""
        kernel = self._kernel
        assert kernel is not None
        return kernel(obs.q, obs.body_poses if kernel.dynamic and obs.dynamic else None)

    def _barriers(self, obs: Observation, geo: Geometry) -> tuple[Array, Array, NDArray[np.bool_]]:
        d, grad = geo.distance, geo.distance_gradient  # (K,), (K, n): d d / dq
        active = d < self.influence_distance
        b = self.alpha * (d - self.safety_distance)
        velocity = obs.pair_velocity()
        if velocity is not None:  # a body moving away adds to dh/dt: n . v
            b = b + np.einsum("ki,ki->k", geo.normal, velocity)
        G = np.where(active[:, None], -grad, 0.0)
        return G, np.where(active, b, 1e9), active

    def step(self, obs: Observation) -> Command:
        nominal = self._nominal.step(obs)
        u_nom = np.asarray(nominal.evaluate(obs.t, obs.q), dtype=float)
        info: dict[str, float] = {"cbf_active": 0, "cbf_change": 0.0, "cbf_status": 0}
        info.update({f"nominal_{k}": v for k, v in nominal.info.items() if isinstance(v, int | float)})
        if self._kernel is None or not np.isfinite(u_nom).all():
            return Command(qdot=nominal.qdot, law=nominal.law, info=info)
        geo = self._geometry_at(obs)  # one kernel call: the rows and, for keep_task, the hand Jacobian
        G, b, active = self._barriers(obs, geo)
        n, K = self._n, self._K
        if not active.any() and np.all(np.abs(u_nom) <= self._vmax):
            return Command(qdot=nominal.qdot, law=nominal.law, info=info)  # nothing near: unchanged
        A, up, lo, m = self._A, self._up, self._lo, self._m
        A[n : n + K] = G
        up[n : n + K] = b
        if m:
            J = geo.task_jacobian if geo.task_jacobian is not None else geo.jacobian[self._rows]
            A[n + K : n + K + m] = J
            up[n + K : n + K + m] = lo[n + K : n + K + m] = J @ u_nom
        up[n + K + m :] = lo[n + K + m :] = u_nom
        u, _, exitflag, _ = daqp.solve(None, None, A, up, lo, self._sense, self._breaks, primal_tol=PRIMAL_TOL)
        info["cbf_status"] = int(exitflag)
        if exitflag < 1:  # no answer: the nominal command, clipped to the speed limits
            u = np.clip(u_nom, -self._vmax, self._vmax)
        u = np.asarray(u, dtype=float)
        info["cbf_active"] = int(np.count_nonzero(active))
        info["cbf_change"] = float(np.linalg.norm(u - u_nom))
        if nominal.law is None:
            return Command(qdot=u, info=info)
        law, correction = nominal.law, u - u_nom
        return Command(law=lambda t, q: law(t, q) + correction, info=info)
