"""The QP resolver's problem, inspected without solving it, against independent truth (finite
differences of FK and of the world's distances, the dampers' closed forms); and its backend
adapters, which must agree on the same problem and fail the same way."""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import fd_jacobian, free_scene

import redopt
from redopt import registry
from redopt.fingerprint import source_files
from redopt.resolved_rate import ResolvedRateLaw
from redopt.simulate import observe
from solvers.qp import (
    NATIVE_BACKENDS,
    NO_SOLUTION,
    NON_FINITE,
    QP,
    RAISED,
    SOLVED,
    Backend,
    Problem,
    QpsolversBackend,
    installed_backends,
    make_backend,
)

# ProxQP runs at ProxSuite's default eps_abs (1e-5; qpsolvers passes no settings): on these
# problems its x is up to 4e-4 off the others' (with eps_abs=1e-9: 2e-8).
_TOLERANCE = {"proxqp": 1e-3}
_ATOL = 1e-6


def _problem(resolver, scenario, t, q):
    """The resolver's problem at (t, q), copied (the next call overwrites the buffers)."""
    return resolver.problem(observe(scenario, t, q, q)).copy()


def _reset(scenario, **params):
    r = registry.make("qp", **params)
    r.reset(scenario, np.random.default_rng(0))
    return r


# -- the formulation ---------------------------------------------------------------------------
def test_task_rows_are_the_hand_jacobian_and_the_feedback(cluttered, rng):
    sc, robot = cluttered, cluttered.robot
    r = _reset(sc)
    n, rows = robot.dof, list(robot.task_rows)
    for q in robot.random_configurations(rng, 4):
        obs = observe(sc, 2.5, q, q)
        p = r.problem(obs)
        J = fd_jacobian(robot.hand_position, q)[rows]
        np.testing.assert_allclose(p.A[:, :n], J, atol=1e-8)
        np.testing.assert_array_equal(p.A[:, n:], np.eye(len(rows)))
        rdot = obs.target_velocity + sc.kp * (obs.target - robot.hand_position(q))
        np.testing.assert_allclose(p.b, rdot[rows], atol=1e-12)


def _end_distances(world, q):
    """Signed distances (2 K,) of every pair's segment start, then end, sphere to its body."""
    robot = world.robot
    O = robot.fk(q)[:, :3, 3]
    out = np.empty((2, len(world.pairs)))
    for k in range(len(world.pairs)):
        li, bi = world.pairs[k]
        link = robot.links[li]
        for e, frame in enumerate((link.start, link.end)):
            out[e, k] = world.point_distances(O[frame][None], np.array([bi]))[0][0] - link.radius
    return out.ravel()


def test_collision_rows_are_minus_the_distance_gradients(cluttered, rng):
    sc, world = cluttered, cluttered.world
    K, n = len(world.pairs), sc.robot.dof
    r = _reset(sc, influence_distance=2.0)  # every row active
    for q in sc.robot.random_configurations(rng, 4):
        p = r.problem(observe(sc, 1.0, q, q))
        assert p.active.all()
        # against central differences of the kernel's own distances (its closed forms are exact)
        # and, looser, of the numpy ones (their golden-section search is within about 1e-11 m of
        # the exact minimum: noise of a few 1e-6 in a difference quotient)
        kernel_distance = lambda x: r._kernel(x, None, r._params).distance.copy()  # noqa: E731
        np.testing.assert_allclose(p.G[:K, :n], -fd_jacobian(kernel_distance, q), atol=1e-7)  # n^T J = -d d / dq
        grad = fd_jacobian(lambda x: world.distances(x).distance, q, h=1e-5)
        np.testing.assert_allclose(p.G[:K, :n], -grad, atol=1e-5)
        np.testing.assert_allclose(p.G[K:, :n], -fd_jacobian(lambda x: _end_distances(world, x), q), atol=2e-6)
        assert not p.G[:, n:].any()  # no slack in the collision rows


@pytest.mark.parametrize("near_start", [True, False])
def test_collision_bounds_and_activity_follow_the_damper(near_start, cluttered, rng):
    # the start is not the subject: the forearm starts 9.3 mm from the box, inside the 10 mm below
    sc = dataclasses.replace(cluttered, allow_start_in_collision=True)
    world = sc.world
    # near the start: the default damper (the forearm is 9 mm from the box); at random
    # configurations (some links inside bodies): a thin one, whose bound is clipped at -xi
    d_i, d_s, xi = (0.1, 0.005, 0.2) if near_start else (0.02, 0.01, 0.3)
    r = _reset(sc, influence_distance=d_i, safety_distance=d_s, collision_gain=xi)
    Q = sc.q0 + 0.05 * rng.standard_normal((4, 7)) if near_start else sc.robot.random_configurations(rng, 6)
    seen, clipped = 0, 0
    for q in Q:
        p = r.problem(observe(sc, 0.0, q, q))
        d = np.r_[world.distances(q).distance, _end_distances(world, q)]
        active = d < d_i
        np.testing.assert_array_equal(p.active, active)
        np.testing.assert_allclose(p.h[active], np.maximum(xi * (d[active] - d_s) / (d_i - d_s), -xi), atol=1e-9)
        assert np.all(p.h[~active] == 1e9) and not p.G[~active].any()
        seen += int(active.sum())
        clipped += int(np.sum(p.h[active] == -xi))
    assert seen > 0 and (near_start or clipped > 0)


@pytest.fixture(scope="module")
def free():
    return free_scene()


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_joint_bounds_follow_the_damper_near_a_limit(side, free):
    robot = free.robot
    ri, rs, xi = 0.3, 0.05, 1.0
    r = _reset(free, objective="none", joint_influence=ri, joint_margin=rs, joint_gain=xi)
    v, n = robot.velocity_limit, robot.dof
    for rho in (0.5, 0.301, 0.299, 0.175, 0.05, 0.0, -0.05, -1.0):
        for j in (1, 3):
            q = free.q0.copy()
            q[j] = robot.upper[j] - rho if side == "upper" else robot.lower[j] + rho
            p = r.problem(observe(free, 0.0, q, q))
            gap = robot.upper[j] - q[j] if side == "upper" else q[j] - robot.lower[j]  # rho as computed
            toward = v[j] if gap >= ri else max(min(v[j], xi * (gap - rs) / (ri - rs)), -v[j])  # closed form
            lb, ub = (-v[j], toward) if side == "upper" else (-toward, v[j])
            assert (p.lb[j], p.ub[j]) == (pytest.approx(lb, abs=1e-12), pytest.approx(ub, abs=1e-12)), rho
            others = np.arange(n) != j  # q0 is far from every other limit
            np.testing.assert_array_equal(p.ub[:n][others], v[others])
            np.testing.assert_array_equal(p.lb[:n][others], -v[others])
            np.testing.assert_array_equal(p.ub[n:], 1e3)
            np.testing.assert_array_equal(p.lb[n:], -1e3)
            speed = p.ub[j] if side == "upper" else -p.lb[j]  # allowed speed toward the limit
            if rho == 0.175:
                assert speed == pytest.approx(0.5)  # halfway between rho_s and rho_i: xi / 2
            if rho == 0.05:
                assert speed == pytest.approx(0.0, abs=1e-12)  # at rho_s: no approach
            if rho < 0:
                assert speed < 0  # beyond the limit: driven back


def test_objective_is_the_weighted_pull_toward_l(cluttered):
    r = _reset(cluttered, velocity_weight=2.0, slack_weight=1e5, posture_gain=0.5)
    q = cluttered.q0 + 0.01
    p = r.problem(observe(cluttered, 0.0, q, q))
    n, m = p.n, p.m
    np.testing.assert_array_equal(p.P, np.diag(np.r_[np.full(n, 2.0), np.full(m, 1e5)]))
    np.testing.assert_array_equal(p.c[:n], -2.0 * p.l)
    np.testing.assert_array_equal(p.c[n:], 0.0)
    # l = gain grad AMSIP capped at max_speed, plus the posture pull
    assert np.linalg.norm(p.l - 0.5 * (cluttered.q0 - q)) <= r.max_speed + 1e-12
    flat = _reset(cluttered, objective="none", posture_gain=0.5).problem(observe(cluttered, 0.0, q, q))
    np.testing.assert_allclose(flat.l, 0.5 * (cluttered.q0 - q), atol=1e-15)


@pytest.mark.parametrize("objective", ["amsip", "omega"])
def test_objective_pull_is_the_index_gradient(objective, cluttered, rng):
    """l = gain grad I from the compiled kernel: against central differences of the index and,
    for AMSIP, the numpy analytic gradient (redopt.amsip_gradient)."""
    from redopt.amsip import amsip
    from redopt.amsip_gradient import amsi_gradient_function, amsip_gradient
    from redopt.manipulability import omega

    sc = cluttered
    r = _reset(sc, objective=objective, gain=1.0, max_speed=100.0)
    index = (lambda x: amsip(sc.robot, x, sc.world, sc.potential)) if objective == "amsip" else None
    if index is None:
        index = lambda x: omega(sc.robot, x)  # noqa: E731
    grad_fn = amsi_gradient_function(sc)
    for q in [sc.q0, *(sc.q0 + 0.2 * rng.standard_normal((3, 7)))]:
        q = np.clip(q, sc.robot.lower, sc.robot.upper)
        l = r.problem(observe(sc, 0.0, q, q)).l.copy()
        fd = np.array([(index(q + e) - index(q - e)) / 2e-6 for e in np.eye(7) * 1e-6])
        np.testing.assert_allclose(l, fd, rtol=1e-4, atol=1e-4 * np.abs(fd).max())
        if objective == "amsip":  # numpy's closest points come from the golden-section search
            numpy_grad = amsip_gradient(sc, q, amsi_grad=grad_fn)
            np.testing.assert_allclose(l, numpy_grad, rtol=0, atol=1e-5 * np.abs(numpy_grad).max())


def test_problem_does_not_solve_and_step_solves_that_problem(cluttered, monkeypatch):
    r = _reset(cluttered, hold=True)
    obs = observe(cluttered, 0.0, cluttered.q0, cluttered.q0)
    monkeypatch.setattr(r._backend, "_solve", lambda problem: pytest.fail("problem() solved"))
    p = r.problem(obs).copy()
    assert isinstance(p, Problem) and (p.n, p.m, p.size) == (7, 3, 10) and p.active.any()
    monkeypatch.undo()
    x = make_backend("daqp", p).solve(p).x
    cmd = r.step(obs)
    v = cluttered.robot.velocity_limit
    np.testing.assert_array_equal(cmd.qdot, np.clip(x[: p.n], -v, v))
    assert cmd.info["qp_active_collisions"] == int(p.active.sum())


def test_problem_copy_is_not_overwritten(cluttered):
    r = _reset(cluttered)
    a = r.problem(observe(cluttered, 0.0, cluttered.q0, cluttered.q0))
    kept = a.copy()
    b = r.problem(observe(cluttered, 1.0, cluttered.q0 + 0.02, cluttered.q0))
    assert b is a  # the same buffers ...
    assert not np.array_equal(kept.b, b.b) and not np.array_equal(kept.A, b.A)  # ... but the copy kept its values


# -- the backends ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def problems(cluttered):
    """Seeded problems near the start of `cluttered` (2-7 active collision rows each), and one
    without any active row."""
    r = _reset(cluttered)
    rng = np.random.default_rng(7)
    out = [_problem(r, cluttered, 0.0, cluttered.q0 + 0.02 * rng.standard_normal(7)) for _ in range(3)]
    free = free_scene()
    out.append(_problem(_reset(free), free, 3.0, free.q0))
    assert all(p.active.any() for p in out[:3]) and not out[3].active.any()
    return out


@pytest.mark.parametrize("backend", installed_backends())
def test_every_backend_adapter_gives_the_same_x(backend, problems):
    for p in problems:
        ref = make_backend("daqp", p).solve(p)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # qpsolvers' notes on dense matrices
            sol = make_backend(backend, p).solve(p)
        assert sol.found and sol.status == SOLVED, f"{backend}: status {sol.status}"
        np.testing.assert_allclose(sol.x, ref.x, atol=_TOLERANCE.get(backend, _ATOL))
        # the solution satisfies the problem (to the backend's tolerance)
        tol = 10 * _TOLERANCE.get(backend, _ATOL)
        np.testing.assert_allclose(p.A @ sol.x, p.b, atol=tol)
        assert np.all(p.G @ sol.x <= p.h + tol) and np.all(sol.x >= p.lb - tol) and np.all(sol.x <= p.ub + tol)


def _make_infeasible(p):
    """Make collision rows 0 and 1 of ``p`` contradict: q_dot_0 <= -0.1 and -q_dot_0 <= -0.1."""
    p.G[:2] = 0.0
    p.G[0, 0], p.G[1, 0] = 1.0, -1.0
    p.h[:2] = -0.1
    p.active[:2] = True
    return p


@pytest.mark.parametrize("backend", installed_backends())
def test_every_backend_adapter_reports_an_infeasible_problem(backend, problems):
    bad = _make_infeasible(problems[0].copy())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = make_backend(backend, bad).solve(bad)
    assert (sol.x, sol.status, sol.found) == (None, NO_SOLUTION, False)


@pytest.mark.parametrize("backend", installed_backends())
def test_an_infeasible_step_falls_back_with_every_backend(backend, cluttered, monkeypatch):
    r = _reset(cluttered, backend=backend, hold=True)
    build = r.problem
    monkeypatch.setattr(r, "problem", lambda obs: _make_infeasible(build(obs)))
    obs = observe(cluttered, 0.0, cluttered.q0, cluttered.q0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cmd = r.step(obs)
    assert cmd.info["qp_fallback"] == 1 and cmd.info["qp_status"] == NO_SOLUTION and cmd.info["qp_fallbacks_total"] == 1
    l = build(obs).l.copy()
    fallback = ResolvedRateLaw(obs, cluttered.kp, lambda t, q: l)(obs.t, obs.q)
    v = cluttered.robot.velocity_limit
    np.testing.assert_array_equal(cmd.qdot, np.clip(fallback, -v, v))


class _Stub(Backend):
    name = "stub"

    def __init__(self, problem, answer):
        super().__init__(problem)
        self.answer = answer

    def _solve(self, problem):
        if isinstance(self.answer, Exception):
            raise self.answer
        return self.answer


@pytest.mark.parametrize(
    "answer, status",
    [
        (np.arange(10.0), SOLVED),
        (None, NO_SOLUTION),
        (np.r_[np.nan, np.zeros(9)], NON_FINITE),
        (RuntimeError("x"), RAISED),
    ],
)
def test_the_base_turns_every_failure_into_a_status(answer, status, problems):
    sol = _Stub(problems[0], answer).solve(problems[0])
    assert sol.status == status and sol.found == (status == SOLVED)
    assert (sol.x is None) == (status != SOLVED)


@pytest.mark.parametrize("backend", installed_backends())
def test_a_raising_backend_is_status_3(backend, problems, monkeypatch):
    adapter = make_backend(backend, problems[0])
    monkeypatch.setattr(adapter, "_solve", lambda problem: 1 / 0)
    assert adapter.solve(problems[0]).status == RAISED


def test_registry(problems):
    assert type(make_backend("daqp", problems[0])) is NATIVE_BACKENDS["daqp"]
    assert type(make_backend("osqp", problems[0])) is NATIVE_BACKENDS["osqp"]
    assert type(make_backend("quadprog", problems[0])) is QpsolversBackend
    with pytest.raises(
        redopt.UnknownNameError, match=r"'nope' is not installed; installed backends: .*daqp.*pip install"
    ):
        make_backend("nope", problems[0])


def test_the_code_fingerprint_covers_every_file_of_the_package():
    # the fingerprint follows the resolver module's own imports only (one level): the resolver
    # module imports from every module of the package, so that a change anywhere in it counts
    # (the QP export and its qpbenchmark test set read the resolver and change no result: not in it;
    # nor is the hierarchy, hqp's solver)
    package = Path(sys.modules["solvers.qp"].__file__).parent
    files = {f.resolve() for f in source_files(QP) if f.resolve().parent == package.resolve()}
    tools = {(package / name).resolve() for name in ("__init__.py", "export.py", "redopt_ik.py", "hierarchy.py")}
    assert files == {f.resolve() for f in package.glob("*.py")} - tools
