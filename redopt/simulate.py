"""Closed-loop simulation: one resolver call per control period h, RK4 integration of the plant
over the period, and a per-step log (:class:`~redopt.run.Run`).

Within a period the command is held, or, when the resolver returns a feedback law, the law is
re-evaluated at the four RK4 stages (planner outputs stay held inside the law): the sampling rule
"continuous", the default. Under "held" (``Scenario.sampling``, or ``simulate(sampling="held")``)
every command is evaluated once, at (t, q(t)), and held over the period, as a digital controller's
zero-order hold does; the run records the rule (``Run.sampling``). Under a latency rule
(``Scenario.latency``: seconds, or "measured", the step's own compute time; :mod:`redopt.loop`) a
command takes effect that long after its sample, the previous one holding until then (one RK4 step
per piece of the period); a command later than h is applied late or dropped (``Scenario.late``),
and the controller samples again only on the period grid once it is free. The command is
clipped to the joint speed limits at every stage; joint angles are clipped into their limits after
each period. Timing: ``step()`` plus one evaluation of its law at (t, q(t)) (what a real controller
must compute to issue the command at t), measured as wall time (``time.perf_counter``) and as the
CPU time of the calling thread (``time.thread_time``); their ratio tells whether the step had its
core to itself.

A resolver that raises anything (``SystemExit`` included; only a real Ctrl-C passes, see
``redopt.interrupt``), returns a non-finite or wrongly shaped command, or logs ``info`` whose names
or shapes change between steps, ends the run with status ``failed`` and the reason; the log up to
the failing step is kept.

A dynamic scene (``Scenario.dynamic``: a body moves or emerges) is placed per step: the log, the
metrics and the truth use the bodies at their poses at t (``World.at``), while the resolver gets
only what is visible (``redopt.sensing``): ``reset`` receives the scenario with the world a
resolver sees at t = 0, each ``Observation`` the world it sees at t, the poses and the measured
velocities. The run then also logs ``body/visible`` (steps, N), ``body/position`` (steps, N, 3),
``body/names`` and ``body/dynamic`` (N,: whether it moves, emerges or is covered by the sensing
rule). A static scene takes exactly the code path it always had.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .amsip import amsip_from_distances
from .errors import ResolverError, UnknownNameError
from .interrupt import is_real
from .loop import LATE_POLICIES, SAMPLINGS, check_latency
from .manipulability import amsi as amsi_fn
from .manipulability import omega as omega_fn
from .orientation import orientation_error
from .plant import Plant
from .resolver import Command, Observation, Resolver
from .run import STEP_ARRAYS, Run
from .scenario import Scenario
from .sensing import observed_poses, visible_now

__all__ = ["simulate", "rk4_step", "observe"]

Array = NDArray[np.float64]


def rk4_step(f: Callable[[float, Array], Array], t: float, x: Array, h: float) -> Array:
    """One classical Runge-Kutta step of x' = f(t, x) from t to t + h."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _checked(u: Any, dof: int, where: str) -> Array:
    if np.iscomplexobj(u):
        raise ResolverError(f"{where}: joint velocity is complex, expected real numbers")
    arr = np.asarray(u, dtype=float)
    if arr.shape != (dof,):
        raise ResolverError(f"{where}: expected a joint velocity of shape ({dof},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ResolverError(f"{where}: joint velocity is not finite: {arr.tolist()}")
    return arr


def simulate(
    scenario: Scenario,
    resolver: Resolver,
    seed: int = 0,
    plant: Plant | None = None,
    progress: bool = False,
    time_limit: float | None = None,
    max_periods: int | None = None,
    sampling: str | None = None,
    latency: str | float | NDArray[np.float64] | None = None,
    late: str | None = None,
) -> Run:
    """Run ``resolver`` on ``scenario`` and return the log.

    Args:
        scenario: What to simulate.
        resolver: A resolver instance (``reset`` is called here with a Generator seeded by ``seed``).
        seed: Seed of every random draw of the run.
        plant: Overrides the scenario's plant.
        progress: Show a progress bar over the periods.
        time_limit: Wall-clock limit [s]; past it the run stops as ``failed``.
        max_periods: Stop after this many periods (e.g. 1 to build and warm a resolver).
        sampling: Overrides the scenario's sampling rule: "continuous" (a feedback law is
            re-evaluated at the RK4 stages) or "held" (every command is evaluated once, at
            (t, q(t)), and held over the period; a law and its value at t give the same run).
        latency: Overrides the scenario's latency (:mod:`redopt.loop`): "none", "measured", seconds,
            or an array of one latency per period [s] (another run's ``latency`` log: a replay).
        late: Overrides the scenario's policy for a command later than the period: "apply" or "drop".
    """
    robot, world = scenario.robot, scenario.world
    plant = plant or scenario.plant
    sampling = scenario.sampling if sampling is None else sampling
    if sampling not in SAMPLINGS:
        raise UnknownNameError(f"sampling: unknown value {sampling!r}; allowed: {', '.join(SAMPLINGS)}")
    late = scenario.late if late is None else late
    if late not in LATE_POLICIES:
        raise UnknownNameError(f"late: unknown value {late!r}; allowed: {', '.join(LATE_POLICIES)}")
    clock = _Latency(scenario.latency if latency is None else latency)
    held = sampling == "held"
    dof, h, K = robot.dof, scenario.h, scenario.steps
    if max_periods is not None:
        K = min(K, int(max_periods))
    vmax = robot.velocity_limit
    run = Run(
        scenario=scenario.name,
        resolver=getattr(resolver, "name", type(resolver).__name__),
        params=_params(resolver),
        seed=int(seed),
        plant=plant.name,
        h=h,
        pair_names=world.pairs.names,
        link_names=tuple(l.name for l in robot.links),
        pair_links=tuple(world.pairs.link.tolist()),
        scenario_source=os.path.abspath(scenario.source) if os.path.isfile(scenario.source) else scenario.source,
        scenario_text=scenario.text,
        files=dict(robot.files),
        geometry=str(getattr(resolver, "geometry", "")),
        sampling=sampling,
        latency=clock.rule,
        late=late,
    )
    log: dict[str, list[Any]] = {a.name: [] for a in STEP_ARRAYS}
    info_log: dict[str, list[Any]] = {}
    x = plant.initial_state(scenario.q0.copy())
    q_prev = scenario.q0.copy()
    scene = _Scene(scenario) if scenario.dynamic else None
    handed = scenario if scene is None else scene.resolver_scenario()
    wall0 = time.perf_counter()
    try:
        resolver.reset(handed, np.random.default_rng(seed))
    except BaseException as e:  # a resolver's own failure (even SystemExit) becomes the run's reason
        if is_real(e):
            raise
        run.status, run.reason = "failed", f"reset raised {type(e).__name__}: {e}"
        return _finish(run, log, info_log, x[:dof])
    bar = _progress(K, f"{scenario.name}/{run.resolver}") if progress else None
    active = _ClosedLoop(None, plant, 0.0, x, np.zeros(dof), vmax, True)  # rest, until a command arrives
    arrivals: list[tuple[int, float, _ClosedLoop]] = []  # (period, offset [s], stage) of commands in flight
    next_sample = 0
    info: dict[str, NDArray[Any]] = {}
    for k in range(K):
        t = k * h
        q = x[:dof].copy()
        obs = observe(scenario, t, q, q_prev) if scene is None else scene.observe(t, q, q_prev)
        elapsed = cpu = tau = float("nan")
        try:
            if k >= next_sample:  # the controller is free: it samples and computes
                c0 = time.thread_time()
                t0 = time.perf_counter()
                cmd = resolver.step(obs)
                if not isinstance(cmd, Command):
                    raise ResolverError(f"step returned {type(cmd).__name__}, expected a Command")
                u0 = cmd.evaluate(t, q)
                elapsed = time.perf_counter() - t0
                cpu = time.thread_time() - c0
                u0 = _checked(u0, dof, "command")
                info = _checked_info(cmd.info, info_log, k)
                tau = clock.of(k, elapsed)
                stage = _ClosedLoop(cmd, plant, t, x, u0, vmax, held)
                periods, offset = divmod(tau, h) if tau > 0 else (0.0, 0.0)
                if tau > h and late == "drop":
                    next_sample = k + 1
                else:
                    arrivals.append((k + int(periods), offset, stage))
                    next_sample = k + 1 + (int(periods) if tau > h else 0)
            x_next, active, limited = _period(x, t, h, active, arrivals, k)
            unclipped = x_next[:dof].copy()
            x_next, pos_hit = plant.apply_limits(x_next, robot.lower, robot.upper, vmax)
            joint_hit = bool(np.any(x_next[:dof] != unclipped))
            if not np.all(np.isfinite(x_next)):
                raise ResolverError("the state became non-finite during the period")
        except BaseException as e:
            if is_real(e):
                raise
            run.status, run.reason = "failed", f"step at t = {t:.3f} s: {type(e).__name__}: {e}"
            break
        truth = world if scene is None else scene.world_t
        record = _step_record(
            scenario, obs, np.clip(active.u0, -vmax, vmax), elapsed, cpu, pos_hit or limited, truth, joint_hit
        )
        record["latency"] = tau
        for a in STEP_ARRAYS:
            log[a.name].append(record[a.name])
        if scene is not None:
            scene.log_step()
        for name, value in info.items():  # a period without a sample repeats the last command's info
            info_log.setdefault(name, []).append(value)
        q_prev, x = q, x_next
        if bar is not None:
            bar.update(1)
        if time_limit is not None and time.perf_counter() - wall0 > time_limit:
            run.status, run.reason = "failed", f"time limit of {time_limit} s exceeded at t = {t + h:.3f} s"
            break
    if bar is not None:
        bar.close()
    if scene is not None:
        scene.finish(run)
    return _finish(run, log, info_log, x[:dof])


class _Latency:
    """The latency rule of a run: each sample's latency [s] from its compute time."""

    def __init__(self, latency: str | float | NDArray[np.float64]) -> None:
        self.replayed: NDArray[np.float64] | None = None
        if isinstance(latency, np.ndarray | list | tuple):
            self.rule: str | float = "replay"
            self.replayed = np.asarray(latency, dtype=float)
        else:
            self.rule = check_latency(latency, "latency")

    def of(self, k: int, elapsed: float) -> float:
        if self.replayed is not None:
            if k >= self.replayed.size or not np.isfinite(self.replayed[k]):
                raise ResolverError(
                    f"the replayed log has no latency for period {k} (it took no sample there): the re-simulation "
                    "took another course"
                )
            return float(self.replayed[k])
        if self.rule == "none":
            return 0.0
        return float(elapsed) if self.rule == "measured" else float(self.rule)


def _period(
    x: Array, t: float, h: float, active: _ClosedLoop, arrivals: list[tuple[int, float, _ClosedLoop]], k: int
) -> tuple[Array, _ClosedLoop, bool]:
    """Integrate one period from (t, x): the ``active`` command until each command that arrives in
    period ``k`` takes over (at its offset [s]; one RK4 step per piece). Returns the state at
    t + h, the command then active and whether a speed limit acted."""
    due = sorted((a for a in arrivals if a[0] == k), key=lambda a: a[1])
    arrivals[:] = [a for a in arrivals if a[0] != k]
    limited = False
    start = 0.0
    for _, offset, stage in due:
        if offset > start:
            active.speed_limited = False
            x = rk4_step(active, t + start, x, offset - start)
            limited |= active.speed_limited
            start = offset
        active = stage
    active.speed_limited = False
    x = rk4_step(active, t + start, x, h - start)
    return x, active, limited | active.speed_limited


class _Scene:
    """The per-step state of a dynamic scene: the true world at t, which bodies have become
    visible (they stay so) and what the resolver is shown (``redopt.sensing``)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario, self.world = scenario, scenario.world
        n = len(self.world.bodies)
        self.seen = np.zeros(n, dtype=bool)
        self.world_t = self.world.at(0.0)
        self._visible: list[Array] = []
        self._position: list[Array] = []

    def _update(self, t: float, q: Array) -> tuple[Array, Array]:
        """Place the bodies at t, update the visible set from the hand at q; (true poses, shown poses)."""
        self.world_t = self.world.at(t)
        poses = self.world.poses_at(t)
        visible_now(self.world, self.world_t, t, self.scenario.robot.hand_position(q), self.seen, self.scenario.sensing)
        return poses, observed_poses(poses, self.seen)

    def resolver_scenario(self) -> Scenario:
        """The scenario ``reset`` gets: its world is what a resolver sees at t = 0 (no motions)."""
        _, shown = self._update(0.0, self.scenario.q0)
        return replace(self.scenario, world=self.world.placed(shown, dynamic=True))

    def observe(self, t: float, q: Array, q_prev: Array) -> Observation:
        """The observation at t: the visible bodies at their poses, the others parked; velocities
        measured over the last period (the displacement divided by h) for visible bodies."""
        poses, shown = self._update(t, q)
        h = self.scenario.h
        before = self.world.poses_at(t - h)[:, :, 3]
        velocity = np.where(self.seen[:, None], (poses[:, :, 3] - before) / h, 0.0)
        base = observe(self.scenario, t, q, q_prev)
        visible = self.seen.copy()
        for a in (shown, velocity, visible):
            a.setflags(write=False)
        return replace(
            base,
            world=self.world.placed(shown, dynamic=True),
            body_poses=shown,
            body_velocity=velocity,
            visible=visible,
        )

    def log_step(self) -> None:
        self._visible.append(self.seen.copy())
        self._position.append(np.array([b.position for b in self.world_t.bodies], dtype=float).reshape(-1, 3))

    def finish(self, run: Run) -> None:
        n = len(self.world.bodies)
        run.arrays["body/visible"] = np.array(self._visible, dtype=bool).reshape(-1, n)
        run.arrays["body/position"] = np.array(self._position, dtype=float).reshape(-1, n, 3)
        run.arrays["body/names"] = np.array([b.name for b in self.world.bodies], dtype=str)
        sensed = self.scenario.sensing.covers(self.world) if self.scenario.sensing is not None else np.zeros(n, bool)
        moving = np.array([b.dynamic for b in self.world.bodies], dtype=bool).reshape(n)
        run.arrays["body/dynamic"] = moving | sensed  # moves, emerges at visible_from, or waits to be sensed


class _ClosedLoop:
    """dx/dt over one period: the command (held, or its law re-evaluated; ``held``: u0 at every
    stage, the sampling rule "held") clipped to the speed limits, through the plant. The first
    stage reuses the already evaluated (and timed) u0."""

    def __init__(
        self, cmd: Command | None, plant: Plant, t0: float, x0: Array, u0: Array, vmax: Array, held: bool = False
    ) -> None:
        self.cmd, self.plant, self.t0, self.x0, self.u0, self.vmax = cmd, plant, t0, x0, u0, vmax
        self.held = held
        self.speed_limited = False

    def __call__(self, t: float, x: Array) -> Array:
        dof = self.vmax.size
        if self.cmd is None or self.held or (t == self.t0 and np.array_equal(x, self.x0)):
            u = self.u0
        else:
            u = _checked(self.cmd.evaluate(t, x[:dof]), dof, f"command at t = {t:.4f} s")
        uc = np.clip(u, -self.vmax, self.vmax)
        self.speed_limited |= bool(np.any(uc != u))
        return self.plant.derivative(x, uc)


def _checked_info(info: Any, info_log: dict[str, list[Any]], k: int) -> dict[str, NDArray[Any]]:
    """``Command.info`` as arrays, with the names and shapes of the first step (else ResolverError)."""
    try:
        arrays = {str(name): np.asarray(value) for name, value in dict(info).items()}
    except Exception as e:
        raise ResolverError(f"info: not a mapping of names to arrays ({type(e).__name__}: {e})") from e
    objects = sorted(name for name, value in arrays.items() if value.dtype.kind == "O")
    if objects:
        raise ResolverError(f"info {objects[0]!r} at step {k}: not a numeric or text array")
    if k == 0 or not info_log:
        if k and arrays:
            raise ResolverError(f"info: names {sorted(arrays)} appeared at step {k}, after steps without info")
        return arrays
    if set(arrays) != set(info_log):
        raise ResolverError(f"info: names {sorted(arrays)} at step {k} differ from the first step's {sorted(info_log)}")
    for name, value in arrays.items():
        first = info_log[name][0]
        if value.shape != first.shape or value.dtype.kind != first.dtype.kind:
            raise ResolverError(
                f"info {name!r}: shape {value.shape} ({value.dtype}) at step {k} differs from the first "
                f"step's {first.shape} ({first.dtype})"
            )
    return arrays


def _params(resolver: Resolver) -> dict[str, Any]:
    try:
        return resolver.get_params()
    except Exception:
        return {}


def _progress(total: int, label: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="step", leave=False)


def observe(scenario: Scenario, t: float, q: Array, q_prev: Array) -> Observation:
    """The observation the simulator hands a resolver at time t [s], with joint angles q and the
    previous period's q_prev [rad] (read-only copies)."""
    q = q.copy()
    qp = q_prev.copy()
    q.setflags(write=False)
    qp.setflags(write=False)
    traj = scenario.trajectory
    r, v = traj.position(t), traj.velocity(t)
    r.setflags(write=False)
    v.setflags(write=False)
    R = w = None
    if traj.orientation is not None:
        R, w = traj.rotation(t), traj.angular_velocity(t)
        R.setflags(write=False)
        w.setflags(write=False)
    return Observation(
        t, scenario.h, q, qp, r, v, scenario.robot, scenario.world, scenario.window, traj, R, w, scenario.preview_end
    )


def _step_record(
    scenario: Scenario,
    obs: Observation,
    u: Array,
    elapsed: float,
    cpu: float,
    limit_hit: bool,
    world: Any = None,
    joint_limit_hit: bool = False,
) -> dict[str, Any]:
    """One step's entry of every STEP_ARRAYS array; ``world``: the true scene at t (default: the
    scenario's, static, world); ``joint_limit_hit``: a joint position was clipped into its limits."""
    robot, q = scenario.robot, obs.q
    world = scenario.world if world is None else world
    T = robot.fk(q)
    d = world.distances(q, frames=T).distance  # exact for every pair: the log is the truth the metrics use
    a = float(amsi_fn(robot, q))
    angle = 0.0
    if obs.target_rotation is not None and robot.orientation_rows:
        e = orientation_error(obs.target_rotation, T[-1, :3, :3])[list(robot.orientation_rows)]
        angle = float(np.linalg.norm(e))
    return {
        "t": obs.t,
        "q": np.array(q),
        "qdot": u,
        "hand": T[-1, :3, 3].copy(),
        "target": np.array(obs.target),
        "orientation_error": angle,
        "compute_time": elapsed,
        "compute_cpu": cpu,
        "amsi": a,
        "amsip": float(amsip_from_distances(world, np.asarray(a), d, scenario.potential)),
        "omega": float(omega_fn(robot, q)),
        "distance": d,
        "limit_hit": limit_hit,
        "joint_limit_hit": joint_limit_hit,
    }


def _finish(run: Run, log: dict[str, list[Any]], info_log: dict[str, list[Any]], q_final: Array) -> Run:
    for a in STEP_ARRAYS:
        values = log[a.name]
        run.arrays[a.name] = np.asarray(values) if values else a.empty(q_final.size, len(run.pair_names))
    n = run.steps
    for name, values in info_log.items():  # same shapes every step (checked as they came)
        run.arrays[f"info/{name}"] = np.asarray(values[:n])
    run.q_final = q_final
    return run
