"""Receding-horizon redundancy resolution with CasADi (multiple shooting), built once per scenario.

State q [rad], control u = q_dot [rad/s], N steps of length dt (a multiple of h) [s]::

    min  sum_k  w_track |r(q_k) - r_d(t + k dt)|^2 - w_index I(q_k) + w_u |u_k|^2 + w_du |u_k - u_{k-1}|^2
                + rho_1 sum S + rho_2 |S|^2
    s.t. q_{k+1} = q_k + dt u_k,  q_0 = q(t),  joint limits on q_k,  speed limits on u_k,
         d_p(q_k) ~ d_p(q^_k) + grad d_p(q^_k) (q_k - q^_k) + S_pk >= d_s,  S >= 0,
         for pairs within d_i at q^_k

The clearance rows can be soft (``soft_clearance``; by default with ``solver="rti"``): a slack
S_k >= 0 per stage, shared by the stage's rows (S_pk = S_k above), under an exact L1 penalty rho_1
(above the rows' multipliers they hold exactly whenever they can; the penalty falls on each
stage's largest violation) and a small quadratic term rho_2, so that a feasible point always
exists; ``Command.info`` ``clearance_slack`` logs the plan's largest slack [m] (the
``slack_steps`` metric).

A pose task (``Robot.orientation_rows``) adds the orientation residual of each stage,
``+ w_orientation |R(q_k) - R_d(t + k dt)|_F^2 / 2`` (the chordal distance, 2 (1 - cos theta) of the
angle theta between the rotations: about w_orientation theta^2 when small, smooth everywhere and
increasing on [0, pi]; see ``orientation_residual``); a task with only some angular rows (e.g. a
planar arm's yaw) penalises those rows of 1/2 vee(R_d R^T - R R_d^T) (sin theta times the world
rotation axis, the rotation vector to first order) instead. The stage targets R_d are those of the
same previewed times as r_d.

I is AMSIP by default (docs/method.md section 3): the smooth AMSI of ``redopt.symbolic`` times the
potential g(d_l) of each link's closest pair, d_l linearised like the constraints; or AMSI, or
omega (Eq. (14)). The targets r_d are the previewed path points the measurement block sees
(beyond the window: its edge).

Distances: linearised about the shifted previous plan q^ (the distance [m] and d d / dq =
-n^T J_axis [m/rad], passed as parameters), all N stages in one call of the compiled geometry
kernel (``redopt.geometry.kernel``, the numbers of ``World.distances_batch(method="analytic")``). The
model's error is second order in |q_k - q^_k|, and the plan moves little between periods.

Solver: IPOPT (default) with a Gauss-Newton Hessian (2 w_track J^T J of the tracking residuals, and
2 w_orientation J_o^T J_o of the orientation residuals of a pose task,
the exact quadratic effort terms; the index's curvature is left out, the constraints are
linear) plus a Levenberg-Marquardt damping lambda I on the stage configurations X_1..X_N
(``hessian_damping``: the Gauss-Newton Hessian is nearly flat along the task's null space, where
full steps oscillated; the solution is the same, the iterates fewer), warm-started with the
shifted plan and its multipliers (barrier mu_init 1e-5; MUMPS without its scaling).
``early_stop`` ends a solve at IPOPT's "acceptable" level (tol 1e-4) once the dynamics and
constraints hold to 1e-9: a truncated, real-time solve. ``solver="sqpmethod"``: CasADi's SQP with
its active-set QP solver qrqp and the same Gauss-Newton Hessian. ``solver="rti"``: the real-time
iteration (Diehl et al.): ``rti_iterations`` (1) full SQP steps per period from the shifted plan,
each one sparse QP of the Gauss-Newton model (positive semi-definite: the index enters through
its gradient only) solved by ProxQP (docs/resolvers.md compares the QP solvers); its iterate is
applied unless a QP failed; ``hessian_damping`` defaults to 1 there. ``compile=True`` (the default)
compiles the NLP's functions to C (``redopt.compiled``: once per robot, horizon and pair structure,
cached per machine, announced on stderr); the weights are NLP parameters, so perturbed instances of
a scene and a grid over the weights share one compile. ``compile=False``: CasADi's virtual machine.
The solver is called through CasADi's buffer API (``redopt.compiled.FastFunction``): no conversion
of its arguments.
A solve that fails, or is stopped by ``time_limit`` (off by default: a wall-clock limit makes
results depend on the machine's load), applies the shifted previous plan's next control (or, at
the first step, the damped pseudo-inverse tracking step) and is counted in ``Command.info``.
Every period's control then passes the period guard (``redopt.period_guard``, ``guard``): where
the states RK4 visits under it would fall below d_s (or deeper, for a link already inside), it is
scaled back, to a stop at worst, so that a fallback stops or holds instead of driving on.

``MPC.reset`` builds the NLP in named parts: ``_variables``, ``_objective``, ``_dynamics``,
``_clearance``, then ``_solver_options``, ``_hessian_options``, ``_build_solver`` and ``_bounds``.
Speeds, iteration counts and the linearisation's measured error: docs/resolvers.md.
"""

from __future__ import annotations

import contextlib
import io
import os
import types
from collections.abc import Iterator, Mapping
from typing import Any, Literal, NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from redopt import symbolic
from redopt.amsip_gradient import potential_groups
from redopt.compiled import FastFunction, compiled_nlpsol, warn_uncompiled
from redopt.errors import ConfigError, ShapeError, UnknownNameError
from redopt.geometry import GeometryKernel
from redopt.period_guard import PeriodGuard
from redopt.resolved_rate import ResolvedRateLaw
from redopt.resolver import Command, Observation, Resolver, setting
from redopt.robot import Robot
from redopt.scenario import Scenario, require_start_clear
from redopt.settings import Parameter, require_less

__all__ = ["MPC", "SOLVER_OPTIONS", "check_solver_options", "orientation_residual", "predicted_poses"]

Array = NDArray[np.float64]

_YES_NO = ("yes", "no")
# The keys of ``solver_options`` a suite file may set: tolerances, iteration and time limits, print
# levels and a few algorithmic choices, each with its kind ("float" >= 0, "int" >= 0, "bool") or
# its allowed strings. Anything else (jit, compiler, jit_options, output_file, linear_solver,
# qpsol, ...) could name a compiler, a command, a file or a library: refused.
_COMMON_OPTIONS: dict[str, Any] = {"print_time": "bool", "expand": "bool"}
_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.tol": "float",
    "ipopt.max_iter": "int",
    "ipopt.print_level": "int",
    "ipopt.sb": _YES_NO,
    "ipopt.acceptable_tol": "float",
    "ipopt.acceptable_iter": "int",
    "ipopt.acceptable_constr_viol_tol": "float",
    "ipopt.acceptable_dual_inf_tol": "float",
    "ipopt.acceptable_compl_inf_tol": "float",
    "ipopt.acceptable_obj_change_tol": "float",
    "ipopt.constr_viol_tol": "float",
    "ipopt.dual_inf_tol": "float",
    "ipopt.compl_inf_tol": "float",
    "ipopt.max_wall_time": "float",
    "ipopt.max_cpu_time": "float",
    "ipopt.mu_strategy": ("monotone", "adaptive"),
    "ipopt.mu_init": "float",
    "ipopt.warm_start_init_point": _YES_NO,
    "ipopt.warm_start_bound_push": "float",
    "ipopt.warm_start_mult_bound_push": "float",
    "ipopt.warm_start_slack_bound_push": "float",
    "ipopt.bound_push": "float",
    "ipopt.bound_frac": "float",
    "ipopt.hessian_approximation": ("exact", "limited-memory"),
    "ipopt.limited_memory_max_history": "int",
    "ipopt.nlp_scaling_method": ("gradient-based", "none"),
}
_SQP_OPTIONS: dict[str, Any] = {
    "max_iter": "int",
    "tol_pr": "float",
    "tol_du": "float",
    "min_step_size": "float",
    "max_iter_ls": "int",
    "print_header": "bool",
    "print_iteration": "bool",
    "print_status": "bool",
    "hessian_approximation": ("exact", "limited-memory"),
    "lbfgs_memory": "int",
}
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "ipopt": {**_COMMON_OPTIONS, **_IPOPT_OPTIONS},
    "sqpmethod": {**_COMMON_OPTIONS, **_SQP_OPTIONS},
}
"""Per solver, the ``solver_options`` keys a user may set and their kinds."""
_MAX_OPTION_INT = 10**7
_PLUGIN = {"ipopt": "ipopt", "sqpmethod": "sqpmethod", "rti": "sqpmethod"}  # a solver setting's nlpsol plugin
# an RTI step's iterate is its answer (a step too small to take: converged)
_RTI_ACCEPTED = ("Solve_Succeeded", "Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small")


class _Symbols(NamedTuple):
    """The NLP's CasADi symbols: decision variables X, U; parameters q(t), the previous control,
    the targets R and the linearisation (D, G about Xbar; DL, GL of the potential's links); for a
    pose task the target rotations RD (9, N), each column a rotation flattened column-major; the
    weights W (w_track, w_index, w_orientation, w_u, w_du, the Hessian's damping lambda, and the
    clearance slacks' penalties rho_1, rho_2), parameters so that a grid over them shares one
    compiled NLP; the clearance rows' slacks S (K, N) >= 0 (None with hard rows or no rows)."""

    X: Any
    U: Any
    x0: Any
    u_prev: Any
    R: Any
    Dlin: Any
    Glin: Any
    Xbar: Any
    DL: Any
    GL: Any
    RD: Any = None
    W: Any = None
    S: Any = None


def orientation_residual(R: Any, R_d: Any, rows: tuple[int, ...] = (0, 1, 2)) -> Any:
    """The MPC's orientation residual e (a CasADi column) of the hand rotation R against its target
    R_d (3x3 each, world-aligned), for the task's angular rows ``rows`` (``Robot.orientation_rows``).

    All three rows: vec(R - R_d) / sqrt(2) (9 entries), |e|^2 = |R - R_d|_F^2 / 2 = 2 (1 - cos theta)
    with theta the angle between R and R_d: theta^2 (1 - theta^2 / 12 + ...) [rad^2], smooth and
    increasing on [0, pi] (no spurious minimum at a half turn). Some rows only: those rows of
    1/2 vee(E - E^T), E = R_d R^T, i.e. sin theta times the world rotation axis of
    ``redopt.orientation.orientation_error`` (equal to it to first order)."""
    if tuple(rows) == (0, 1, 2):
        return (ca.vec(R) - ca.vec(R_d)) / np.sqrt(2.0)
    E = ca.mtimes(R_d, R.T)
    vee = ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]) / 2
    return vee[list(rows)]


def _flatten(options: dict[str, Any]) -> dict[str, Any]:
    """{"ipopt": {"tol": 1e-8}} (TOML's dotted keys) as {"ipopt.tol": 1e-8}; other keys as they are."""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key == "ipopt" and isinstance(value, dict):
            for sub, v in value.items():
                out[f"ipopt.{sub}"] = v
        else:
            out[str(key)] = value
    return out


def _option(key: str, kind: Any) -> Parameter:
    """The declaration of solver option ``key`` of kind "float" (>= 0), "int" (>= 0), "bool" or its allowed strings."""
    name = f"solver_options: {key}"
    if kind == "float":
        return Parameter(name, float, None, low=0.0, high=1e20)
    if kind == "int":
        return Parameter(name, int, None, low=0, high=_MAX_OPTION_INT)
    if kind == "bool":
        return Parameter(name, bool, None)
    return Parameter(name, str, None, choices=tuple(kind))


def check_solver_options(options: Any, solver: str) -> dict[str, Any]:
    """The ``solver_options`` of ``solver`` ("ipopt" or "sqpmethod") as a flat dict; UnknownNameError
    for a refused key (listing the allowed ones) or string value, ValueRangeError for a number out of
    range, ConfigError for a value of the wrong type or options the solver itself refuses."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ConfigError(f"solver_options: expected a table of solver options, got {type(options).__name__}")
    allowed = SOLVER_OPTIONS[solver]
    out: dict[str, Any] = {}
    for key, value in _flatten(options).items():
        if key not in allowed:
            shown = key if len(key) <= 60 else key[:55] + "..."
            raise UnknownNameError(
                f"solver_options: key {shown!r} is not allowed with solver {solver!r} (options that name a "
                f"compiler, command, file or library are refused); allowed: {', '.join(sorted(allowed))}"
            )
        out[key] = _option(key, allowed[key]).check(value)
    _probe(out, solver)
    return out


@contextlib.contextmanager
def _silenced(text: io.StringIO) -> Iterator[None]:
    """What the solver prints, into ``text`` (CasADi prints through Python's sys.stdout) or, from
    native code, to /dev/null."""
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def _probe(options: dict[str, Any], solver: str) -> None:
    """ConfigError if ``solver`` itself refuses ``options`` (values outside its ranges): they are
    tried on a one-variable problem, so that this is a load-time error, not a failure per case."""
    if not options:
        return
    x = ca.SX.sym("x")
    quiet: dict[str, Any] = (
        {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False} if solver == "ipopt" else {}
    )
    said = io.StringIO()
    try:
        with _silenced(said):
            ca.nlpsol("probe", solver, {"x": x, "f": x**2}, {**quiet, **options})
    except RuntimeError as e:
        lines = [line.strip() for line in said.getvalue().splitlines() if "not a valid" in line or "Option" in line]
        detail = (lines[0] if lines else str(e).strip().splitlines()[-1])[:160]
        raise ConfigError(f"solver_options: {solver} refuses {sorted(options)}: {detail}") from e


def predicted_poses(obs: Observation, dt: float, n: int) -> Array:
    """A dynamic scene's body poses at ``n`` stages ``dt`` [s] apart (n, bodies, 3, 4): each seen
    body moved on from its pose at t with its measured velocity (rotations held), at t + k dt,
    k = 1..n."""
    ahead = dt * np.arange(1, n + 1)
    assert obs.body_poses is not None and obs.body_velocity is not None
    P = np.repeat(np.asarray(obs.body_poses)[None], n, axis=0)
    P[:, :, :, 3] += ahead[:, None, None] * np.asarray(obs.body_velocity)[None]
    return P


class MPC(Resolver):
    """CasADi receding-horizon resolver."""

    name = "mpc"
    geometry = "kernel"
    stochastic = False

    horizon: int = setting("Number N of steps", default=10, low=1, high=200)
    steps_per_interval: int = setting(
        "Periods per MPC step: dt = steps_per_interval * h [s]", default=1, low=1, high=100
    )
    track_weight: float = setting("w_track", default=1e4, unit="per m^2", low=0.0, high=1e12, low_open=True)
    objective: Literal["amsip", "amsi", "omega"] = setting(
        'The index pushed up: "amsip" (AMSI times the potential of each link\'s closest pair, its '
        'distance linearised about the previous plan), "amsi" or "omega"',
        default="amsip",
    )
    index_weight: float | None = setting(
        'w_index, weight of that index (0: pure tracking); none: 1 for "amsip" and "amsi", 0.1 for "omega" '
        "(whose values are larger; docs/resolvers.md)",
        default=None,
        low=0.0,
        high=1e6,
    )
    orientation_weight: float = setting(
        "w_orientation, weight of a pose task's orientation residual |R - R_d|_F^2 / 2 (about theta^2, theta the "
        "angle to the target rotation; position tasks ignore it)",
        default=1e4,
        unit="per rad^2",
        low=0.0,
        high=1e12,
    )
    effort_weight: float = setting("w_u", default=1e-3, unit="per (rad/s)^2", low=0.0, high=1e6)
    smooth_weight: float = setting("w_du", default=1e-2, unit="per (rad/s)^2", low=0.0, high=1e6)
    collisions: bool = setting("Whether to add the linearised clearance constraints", default=True)
    influence_distance: float = setting(
        "d_i: pairs within it at the previous plan get a constraint",
        default=0.1,
        unit="m",
        low=0.0,
        high=10.0,
        low_open=True,
    )
    safety_distance: float = setting("d_s (< influence_distance)", default=0.005, unit="m", low=0.0, high=10.0)
    soft_clearance: bool | None = setting(
        "Soften the clearance rows with a slack S_k >= 0 per stage under an exact L1 penalty (a feasible point "
        "always exists; the rows hold exactly whenever they can); false: hard rows; none: soft with rti, hard "
        "with ipopt and sqpmethod (an interior point warm-started at the slacks' bounds takes several times the "
        "iterations: docs/resolvers.md)",
        default=None,
    )
    slack_penalty: float = setting(
        "rho_1, the slacks' L1 weight (exact above the rows' multipliers)",
        default=1e5,
        unit="per m",
        low=0.0,
        high=1e12,
        low_open=True,
    )
    slack_quadratic: float = setting(
        "rho_2, the slacks' quadratic weight", default=1e5, unit="per m^2", low=0.0, high=1e12
    )
    guard: bool = setting(
        "Check each period's first control against the safety distance (redopt/period_guard.py) and scale it back "
        "where it would fall short: the fallback of a failed solve stops or holds instead of driving on",
        default=True,
    )
    solver: Literal["ipopt", "sqpmethod", "rti"] = setting(
        '"rti" (real-time iteration, the default), "ipopt" or "sqpmethod" (see the module docstring; '
        "docs/resolvers.md compares them)",
        default="rti",
    )
    rti_iterations: int = setting(
        'SQP iterations per period of solver "rti" (each one QP on the model linearised at the last iterate)',
        default=1,
        low=1,
        high=100,
    )
    max_iter: int = setting("Iteration limit of the solver", default=100, low=1, high=100_000)
    hessian: Literal["gauss-newton", "exact", "limited-memory"] = setting(
        'The NLP\'s Hessian: "gauss-newton", "exact" or "limited-memory" (docs/resolvers.md compares them)',
        default="gauss-newton",
    )
    hessian_damping: float | None = setting(
        "lambda, Levenberg-Marquardt damping added to the Gauss-Newton Hessian on the stage configurations "
        "X_1..X_N (changes the solver's path, not the solution; docs/resolvers.md); none: 0.03 for ipopt and "
        "sqpmethod, 1 for rti (whose one full step per period it regularises)",
        default=None,
        unit="per rad^2",
        low=0.0,
        high=1e6,
    )
    solver_options: Mapping[str, Any] = setting(
        'Options passed on to ``casadi.nlpsol`` (e.g. ``{"ipopt.tol": 1e-8}``; JSON on a command line); they '
        "override redopt's. Only the keys of ``SOLVER_OPTIONS`` (tolerances, iteration and time limits, print "
        "levels) are accepted: a file must not name a compiler, command, file or library",
        default=types.MappingProxyType({}),
    )
    early_stop: bool = setting('Stop at IPOPT\'s "acceptable" level (see the module docstring)', default=True)
    compile: bool = setting(
        "Compile the NLP to C (once per scene and horizon, cached per machine and announced; the weights are "
        "parameters, so a grid over them shares it); the default is yes unless the environment sets "
        "REDOPT_MPC_COMPILE=0 (the test suite does: CasADi's virtual machine gives the same numbers)",
        default=os.environ.get("REDOPT_MPC_COMPILE", "1") != "0",
    )
    time_limit: float | None = setting(
        "Wall-time limit of one solve (IPOPT), e.g. the period h for a real-time controller; none: no "
        "limit, reproducible results",
        default=None,
        unit="s",
        low=0.0,
        high=3600.0,
        low_open=True,
    )

    def check_settings(self) -> None:
        super().check_settings()
        require_less(self, "safety_distance", "influence_distance")
        self.solver_options = check_solver_options(self.solver_options, _PLUGIN[self.solver])

    # -- build once -----------------------------------------------------------------------------
    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        """Build the NLP of ``scenario`` once (variables, objective, rows, solver) and reset the plan."""
        super().reset(scenario, rng)
        if self.collisions:
            require_start_clear(scenario, self.safety_distance, self.name)
        robot, world = scenario.robot, scenario.world
        n, N, K = robot.dof, self.horizon, len(world.pairs)
        self._n, self._N, self._K = n, N, K
        soft = self.solver == "rti" if self.soft_clearance is None else self.soft_clearance
        self._soft = bool(self.collisions and K and soft)
        self._dt = self.steps_per_interval * scenario.h
        self._potential_links(scenario)
        # distances and their gradients at all N stages in one compiled call
        self._kernel = (
            GeometryKernel(world, batch=N, label=f"the MPC's {N}-stage geometry kernel for {scenario.name!r}")
            if K and (self.collisions or self._L)
            else None
        )
        f_hand, f_index = self._stage_functions(robot)
        self._pose = bool(robot.orientation_rows)
        v = self._variables()
        hands = [f_hand(v.X[:, k + 1]) for k in range(N)]  # the tracking residuals' hand positions
        orientations = self._orientation_residuals(robot, v) if self._pose else []
        cost, effort = self._objective(v, hands, f_index)
        if orientations:  # a pose task: its own NLP (and compiled code), position tasks' untouched
            cost = cost + v.W[2] * ca.sumsqr(ca.vertcat(*orientations))
        g = self._dynamics(v) + self._clearance(v)
        w = ca.veccat(v.X, v.U, *([v.S] if v.S is not None else []))
        p = ca.veccat(v.x0, v.u_prev, v.R, v.Dlin, v.Glin, v.Xbar, v.DL, v.GL, *([v.RD] if self._pose else []), v.W)
        gg = ca.vertcat(*g)
        nlp = {"x": w, "f": cost, "g": gg, "p": p}
        opts = self._solver_options()
        opts.update(self._hessian_options(w, p, gg, hands, effort, orientations, v.W))
        opts.update(self.solver_options)
        task = ", pose task" if self._pose else ""
        self._solve = self._build_solver(nlp, opts, f"the MPC's NLP for {scenario.name!r} (N = {N}{task})")
        self._nlp = FastFunction(self._solve, compiled=self._compiled)
        self._bounds(robot)
        self._weights = self.weights
        self._guard = PeriodGuard(world, self.safety_distance) if self.guard and K else None
        self._reset_plan(scenario)

    def _potential_links(self, scenario: Scenario) -> None:
        """The links whose closest pair enters AMSIP (L of them) and their pairs."""
        opts_p = scenario.potential
        if self.objective == "amsip" and opts_p.combine != "product":
            raise ConfigError("mpc: objective 'amsip' supports the AMSIP combine mode 'product' only")
        groups = potential_groups(scenario.world, opts_p.exempt_target_links)
        self._groups = groups
        self._L, self._sigma = len(groups) if self.objective == "amsip" else 0, opts_p.sigma

    def _stage_functions(self, robot: Robot) -> tuple[ca.Function, ca.Function]:
        """The hand position r(q) [m] and the index (smooth AMSI or omega) as CasADi functions of q."""
        qs = ca.SX.sym("q", self._n)
        f_hand = ca.Function("hand", [qs], [symbolic.hand_position(robot, qs)])
        if self.objective == "omega":
            index = symbolic.omega(robot, qs, sqrt_eps=1e-9)
        else:
            index = symbolic.amsi(robot, qs, sqrt_eps=1e-9, damping2=1e-8)
        return f_hand, ca.Function("index", [qs], [index])

    def _orientation_residuals(self, robot: Robot, v: _Symbols) -> list[Any]:
        """A pose task's orientation residuals, one per stage k = 1..N (``orientation_residual``)."""
        qs = ca.SX.sym("q", self._n)
        f_rot = ca.Function("hand_rotation", [qs], [symbolic.frames(robot, qs)[-1][:3, :3]])
        rows = robot.orientation_rows
        return [orientation_residual(f_rot(v.X[:, k + 1]), ca.reshape(v.RD[:, k], 3, 3), rows) for k in range(self._N)]

    def _variables(self) -> _Symbols:
        """The decision variables X (n, N+1), U (n, N) and the parameters, as CasADi symbols."""
        n, N, K, L = self._n, self._N, self._K, self._L
        X = ca.MX.sym("X", n, N + 1)
        U = ca.MX.sym("U", n, N)
        x0, u_prev = ca.MX.sym("x0", n), ca.MX.sym("u_prev", n)
        R = ca.MX.sym("R", 3, N)
        Dlin, Glin, Xbar = ca.MX.sym("D", K, N), ca.MX.sym("G", K * n, N), ca.MX.sym("Xbar", n, N)
        DL, GL = ca.MX.sym("DL", L, N), ca.MX.sym("GL", L * n, N)
        RD = ca.MX.sym("RD", 9, N) if self._pose else None
        S = ca.MX.sym("S", 1, N) if self._soft else None
        return _Symbols(X, U, x0, u_prev, R, Dlin, Glin, Xbar, DL, GL, RD, ca.MX.sym("W", 8), S)

    @property
    def weights(self) -> Array:
        """The NLP's weight parameters W: w_track, w_index, w_orientation, w_u, w_du, lambda, rho_1, rho_2."""
        w_index = self.index_weight if self.index_weight is not None else (0.1 if self.objective == "omega" else 1.0)
        return np.array(
            [
                self.track_weight,
                w_index,
                self.orientation_weight,
                self.effort_weight,
                self.smooth_weight,
                self.damping,
                self.slack_penalty,
                self.slack_quadratic,
            ],
            dtype=float,
        )

    @property
    def damping(self) -> float:
        """lambda [per rad^2]: ``hessian_damping``, or its default for the solver."""
        if self.hessian_damping is not None:
            return self.hessian_damping
        return 1.0 if self.solver == "rti" else 0.03

    def _objective(self, v: _Symbols, hands: list[Any], f_index: ca.Function) -> tuple[Any, Any]:
        """(cost, effort): tracking minus w_index times the index, plus effort and the slacks'
        penalty; effort alone (quadratic in U and S: its Hessian is exact in the Gauss-Newton one)."""
        n, L = self._n, self._L
        w_track, w_index, _, w_u, w_du = (v.W[i] for i in range(5))
        cost: Any = 0
        effort: Any = 0  # quadratic in U: its Hessian is exact in the Gauss-Newton one
        for k in range(self._N):
            e = hands[k] - v.R[:, k]
            value = f_index(v.X[:, k + 1])
            if L:  # AMSIP = AMSI * prod_l g(d_l), d_l linearised about the previous plan
                d = v.DL[:, k] + ca.mtimes(ca.reshape(v.GL[:, k], n, L).T, v.X[:, k + 1] - v.Xbar[:, k])
                pot = 1 - ca.exp(-(ca.fmax(d, 0) ** 2) / (2 * self._sigma**2))
                for i in range(L):
                    value = value * pot[i]
            cost += w_track * ca.sumsqr(e) - w_index * value
            du = v.U[:, k] - (v.u_prev if k == 0 else v.U[:, k - 1])
            effort += w_u * ca.sumsqr(v.U[:, k]) + w_du * ca.sumsqr(du)
        if v.S is not None:  # exact L1 penalty on the clearance slacks, plus a small quadratic term
            cost += v.W[6] * ca.sum1(ca.vec(v.S))
            effort += v.W[7] * ca.sumsqr(v.S)
        return cost + effort, effort

    def _dynamics(self, v: _Symbols) -> list[Any]:
        """The equality rows: X_0 = q(t), then X_{k+1} = X_k + dt U_k (N + 1 blocks of n)."""
        g = [v.X[:, 0] - v.x0]
        for k in range(self._N):
            g.append(v.X[:, k + 1] - v.X[:, k] - self._dt * v.U[:, k])
        return g

    def _clearance(self, v: _Symbols) -> list[Any]:
        """The linearised clearance rows d(X^_k) + grad d (X_k - X^_k) (+ S_k when soft) (N blocks
        of K; none if off)."""
        n, K = self._n, self._K
        if not (self.collisions and K):
            return []
        return [
            v.Dlin[:, k]
            + ca.mtimes(ca.reshape(v.Glin[:, k], n, K).T, v.X[:, k + 1] - v.Xbar[:, k])
            + (v.S[0, k] if v.S is not None else 0)
            for k in range(self._N)
        ]

    def _solver_options(self) -> dict[str, Any]:
        """redopt's options of IPOPT or sqpmethod: quiet, warm-started, tolerances, early stop."""
        opts: dict[str, Any] = {"print_time": False, "expand": True}
        if self.solver == "ipopt":
            opts.update(
                {
                    "ipopt.print_level": 0,
                    "ipopt.max_iter": self.max_iter,
                    "ipopt.sb": "yes",
                    "ipopt.tol": 1e-6,
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-8,
                    "ipopt.warm_start_mult_bound_push": 1e-8,
                    "ipopt.warm_start_slack_bound_push": 1e-8,
                    "ipopt.mu_init": 1e-5,  # warm-started: 1e-3 already loses the plan
                    "ipopt.mumps_scaling": 0,  # faster without MUMPS's scaling, same solutions (docs/benchmarks.md)
                    "ipopt.mumps_permuting_scaling": 0,
                }
            )
            if self.time_limit is not None:
                opts["ipopt.max_wall_time"] = self.time_limit
            if self.early_stop:  # a truncated, real-time solve: stop once "acceptable", dynamics exact
                opts.update({"ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 1})
                opts["ipopt.acceptable_constr_viol_tol"] = 1e-9
        elif self.solver == "rti":  # real-time iteration: sqpmethod's full steps, ProxQP's QPs
            opts.update(
                {
                    "qpsol": "proxqp",
                    "qpsol_options": {"error_on_fail": False},
                    "max_iter": self.rti_iterations,
                    "max_iter_ls": 0,
                    "print_header": False,
                    "print_iteration": False,
                    "print_status": False,
                    "tol_pr": 1e-8,
                    "tol_du": 1e-6,
                    "error_on_fail": False,
                }
            )
        else:  # sqpmethod with CasADi's own active-set QP solver
            opts.update(
                {
                    "qpsol": "qrqp",
                    "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                    "max_iter": self.max_iter,
                    "print_header": False,
                    "print_iteration": False,
                    "print_status": False,
                    "tol_pr": 1e-8,
                    "tol_du": 1e-4 if self.early_stop else 1e-6,
                    "error_on_fail": False,
                }
            )
        return opts

    def _hessian_options(
        self,
        w: Any,
        p: Any,
        gg: Any,
        hands: list[Any],
        effort: Any,
        orientations: list[Any],
        W: Any,
    ) -> dict[str, Any]:
        """The Hessian: a Gauss-Newton ``hess_lag`` function (with the damping lambda on X_1..X_N),
        or the solver's own approximation. ``W``: the weight parameters (``_Symbols.W``)."""
        w_track, w_orientation, damping = W[0], W[2], W[5]
        if self.hessian == "gauss-newton":
            # tracking: 2 w J^T J per stage (a pose task's orientation residuals alike); effort and
            # smoothness exact; the index term and the (linear) constraints add nothing
            sigma_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", gg.shape[0])
            Jt = ca.jacobian(ca.vertcat(*hands), w)
            gn = 2 * w_track * ca.mtimes(Jt.T, Jt)
            if orientations:
                Jo = ca.jacobian(ca.vertcat(*orientations), w)
                gn = gn + 2 * w_orientation * ca.mtimes(Jo.T, Jo)
            stages = list(range(self._n, self._n * (self._N + 1)))  # X_1..X_N in w = (X, U)
            damped = ca.DM(ca.Sparsity.triplet(w.shape[0], w.shape[0], stages, stages), 1.0)
            H = sigma_f * (gn + ca.hessian(effort, w)[0] + damping * damped)
            H = ca.triu(H) if self.solver == "ipopt" else H  # IPOPT takes the upper triangle
            return {"hess_lag": ca.Function("gn_hess", [w, p, sigma_f, lam_g], [H]).expand()}
        if self.solver == "ipopt":
            return {"ipopt.hessian_approximation": self.hessian}
        return {"hessian_approximation": self.hessian}

    def _build_solver(self, nlp: dict[str, Any], opts: dict[str, Any], label: str | None = None) -> Any:
        """The CasADi NLP solver, compiled to C when ``compile`` (uncompiled, with a warning, if it
        cannot be); ``_compiled`` says which."""
        solver = ca.nlpsol("mpc", _PLUGIN[self.solver], nlp, opts)
        self._compiled = False
        if self.compile:
            fast_solver = compiled_nlpsol(solver, _PLUGIN[self.solver], opts, label)
            if fast_solver is None:
                warn_uncompiled()
            else:
                solver, self._compiled = fast_solver, True
        return solver

    def _bounds(self, robot: Robot) -> None:
        """Bounds of the rows (dynamics = 0, clearance >= d_s) and of the variables (joint and speed limits)."""
        n, N, K = self._n, self._N, self._K
        n_eq = n * (N + 1)
        n_g = n_eq + (K * N if self.collisions and K else 0)
        self._lbg = np.zeros(n_g)
        self._ubg = np.zeros(n_g)
        if n_g > n_eq:
            self._lbg[n_eq:] = self.safety_distance
            self._ubg[n_eq:] = np.inf
        vmax = robot.velocity_limit
        slacks = N if self._soft else 0
        self._lbx = np.concatenate([np.tile(robot.lower, N + 1), np.tile(-vmax, N), np.zeros(slacks)])
        self._ubx = np.concatenate([np.tile(robot.upper, N + 1), np.tile(vmax, N), np.full(slacks, np.inf)])

    def _reset_plan(self, scenario: Scenario) -> None:
        """The plan to warm-start from: q0 held, zero controls, no multipliers, no failures."""
        n, N = self._n, self._N
        self._X = np.tile(scenario.q0[:, None], (1, N + 1))
        self._U = np.zeros((n, N))
        self._S = np.zeros((1, N)) if self._soft else np.zeros((0, N))
        self._lam_g: Any = None
        self._lam_x: Any = None
        self._u_last = np.zeros(n)
        self._failures = 0

    @property
    def plan(self) -> tuple[Array, Array]:
        """The last plan (X (n, N+1) [rad], U (n, N) [rad/s]), copies (after ``reset``)."""
        return self._X.copy(), self._U.copy()

    def warm_start(self, X: Array, U: Array) -> None:
        """Take the plan (X (n, N+1) [rad], U (n, N) [rad/s]) as the previous one: the next step
        warm-starts from it shifted, and falls back on it if its solve fails."""
        n, N = self._n, self._N
        X, U = np.array(X, dtype=float), np.array(U, dtype=float)
        if X.shape != (n, N + 1) or U.shape != (n, N):
            raise ShapeError(f"warm_start: expected X {(n, N + 1)} and U {(n, N)}, got {X.shape} and {U.shape}")
        self._X, self._U = X, U

    # -- each period ------------------------------------------------------------------------------
    def shifted_plan(self) -> tuple[Array, Array]:
        """The previous plan (X (n, N+1), U (n, N)) shifted by one period, its last step repeated:
        the warm start, and the plan the clearance is linearised about (X[:, 1:])."""
        X0 = np.concatenate([self._X[:, 1:], self._X[:, -1:]], axis=1)
        return X0, np.concatenate([self._U[:, 1:], self._U[:, -1:]], axis=1)

    def predicted_poses(self, obs: Observation) -> Array:
        """:func:`predicted_poses` at this plan's stages."""
        return predicted_poses(obs, self._dt, self._N)

    def _linearise(self, Xbar: Array, poses: Array | None = None) -> tuple[Array, Array, Array, Array]:
        """About the plan Xbar (n, N): per pair and stage the distance D (K, N) and its gradient G
        (K n, N) for pairs within the influence distance (others: D = 1, G = 0), and per potential
        link its closest pair's DL (L, N), GL (L n, N), from one batched kernel call; ``poses``: a
        dynamic scene's body poses at the stages (``predicted_poses``)."""
        n, N, K, L = self._n, self._N, self._K, self._L
        if self._kernel is None:
            return np.ones((K, N)), np.zeros((K * n, N)), np.zeros((L, N)), np.zeros((L * n, N))
        Xc = np.clip(Xbar.T, self.robot.lower, self.robot.upper)
        geo = self._kernel(Xc) if poses is None or not self._kernel.dynamic else self._kernel(Xc, poses)
        dist, grad = geo.distance, geo.distance_gradient  # (N, K), (N, K, n)
        near = dist < self.influence_distance
        D = np.where(near, dist, 1.0).T
        G = np.where(near[..., None], grad, 0.0).transpose(1, 2, 0).reshape(K * n, N)
        if not L:
            return D, G, np.zeros((0, N)), np.zeros((0, N))
        k = self._groups.closest(dist)  # (N, L)
        stage = np.arange(N)[:, None]
        DL = dist[stage, k].T
        GL = grad[stage, k].transpose(1, 2, 0).reshape(L * n, N)
        return D, G, DL, GL

    def step(self, obs: Observation) -> Command:
        n, N = self._n, self._N
        q = np.asarray(obs.q)
        # warm start: the previous plan shifted by one period
        X0, U0 = self.shifted_plan()
        X0[:, 0] = q
        times = np.minimum(obs.t + self._dt * np.arange(1, N + 1), obs.t + obs.window)
        R = obs.target_at(times)[0].T
        Xbar = X0[:, 1:]
        D, G, DL, GL = self._linearise(Xbar, self.predicted_poses(obs) if obs.dynamic else None)
        parts: tuple[Array, ...] = (R, D, G, Xbar, DL, GL)
        if self._pose:  # the target rotations at the same times, each flattened column-major
            parts += (obs.orientation_at(times)[0].transpose(0, 2, 1).reshape(N, 9).T,)
        p = np.concatenate([q, self._u_last, *(a.ravel(order="F") for a in parts), self._weights])
        S0 = np.concatenate([self._S[:, 1:], self._S[:, -1:]], axis=1)
        w0 = np.concatenate([X0.ravel(order="F"), U0.ravel(order="F"), S0.ravel(order="F")])
        lam_x0, lam_g0 = (self._lam_x, self._lam_g) if self._lam_g is not None else (0.0, 0.0)
        failed, iterations = False, -1
        try:  # inputs x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0; outputs x, f, g, lam_x, lam_g, lam_p
            x, _, _, lam_x, lam_g, _ = self._nlp(w0, p, self._lbx, self._ubx, self._lbg, self._ubg, lam_x0, lam_g0)
            stats = self._nlp.stats()
            iterations = int(stats.get("iter_count", -1))
            failed = not stats.get("success", False)
            if self.solver == "rti":  # a truncated SQP is the method: its iterate counts unless a QP failed
                failed = stats.get("return_status") not in _RTI_ACCEPTED
            wopt = x.copy()  # the outputs are the solver's buffers
            if not np.all(np.isfinite(wopt)):
                failed = True
        except Exception:  # a solver crash must not leave the control loop
            failed = True
        if failed:
            self._failures += 1
            u = U0[:, 0] if np.any(self._U) else ResolvedRateLaw(obs, self.hand_gain)(obs.t, q)
        else:
            nX, nU = n * (N + 1), n * N
            Xs = wopt[:nX].reshape((n, N + 1), order="F")
            Us = wopt[nX : nX + nU].reshape((n, N), order="F")
            self._X, self._U = Xs, Us
            self._S = wopt[nX + nU :].reshape((-1, N), order="F")
            self._lam_g, self._lam_x = lam_g.copy(), lam_x.copy()
            u = Us[:, 0]
        u = np.clip(u, -self.robot.velocity_limit, self.robot.velocity_limit)
        # within the joint limits at the period's end (a QP's tolerance may overshoot the plan's bound)
        u = np.clip(u, (self.robot.lower - q + 1e-12) / obs.h, (self.robot.upper - q - 1e-12) / obs.h)
        scale = 1.0
        if self._guard is not None:
            held, _, scale = self._guard.guarded(obs, None, u, self._guard.distances_now(obs))
            u = u if held is None else held
        self._u_last = u
        info = {
            "mpc_failed": int(failed),
            "mpc_failures_total": self._failures,
            "mpc_iterations": iterations,
            "clearance_slack": float(self._S.max()) if self._S.size and not failed else 0.0,
            "mpc_guard_scale": scale,
        }
        return Command(qdot=u, info=info)
