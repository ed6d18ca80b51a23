"""Re-simulation of a logged run from what its ``run.json`` records, and the check that it
reproduces the log bit for bit.

A run records its scenario file (``scenario_source``), seed, perturbation (``perturb``), plant
(its name), resolver and every resolver setting (``params``). :func:`replay` rebuilds the scene
instance, the plant and the resolver from those and simulates as many periods as the log holds,
under the loop's rule it recorded (a run of measured latency with the latencies it logged);
:func:`check_reproduced` compares q, q_dot and the final q with the log, exactly. Whatever a
resolver computes at each period (e.g. the QP resolver's problem) can so be recovered from a small
log, provided the re-simulation reproduces it.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from . import registry
from .config import file_error, read_text
from .errors import ConfigError, RedoptError
from .perturb import Perturbation
from .plant import Plant, make_plant
from .resolver import Resolver
from .run import Run
from .scenario import Scenario, load_instance, scenario_file
from .simulate import simulate

__all__ = ["replay", "rebuild_scenario", "changed_files", "rebuild_plant", "rebuild_resolver", "check_reproduced"]


def rebuild_scenario(
    run: Run, source: str | Path | None = None, perturb: Mapping[str, float] | None | Literal["run"] = "run"
) -> Scenario:
    """The scene instance ``run`` ran on, at the run's seed: the scenario text the run recorded
    (``run.scenario_text``; a URDF it names is read relative to ``run.scenario_source``), else its
    scenario file; ``source`` (a file) overrides both. ``perturb``: the perturbation to draw the
    instance with ("run": the recorded ``run.perturb``; None: the file's own). ConfigError if the
    file is missing, does not load or holds another scenario."""
    given = str(source) if source is not None else run.scenario_source or run.scenario
    if not isinstance(run.scenario_text, str) or not isinstance(given, str):
        raise ConfigError("run.json: scenario_source and scenario_text: expected strings")
    try:
        if source is None and run.scenario_text:
            file, text = Path(given), run.scenario_text
        else:
            file = scenario_file(given)
            text = read_text(file)
    except RedoptError as e:
        hint = (
            ""
            if source is not None
            else " (pass --scenario FILE if the file has moved; a relative path is read from here)"
        )
        raise ConfigError(f"the run's scenario file {given!r}: {e}{hint}") from e
    recorded = run.perturb if perturb == "run" else perturb
    used = None if recorded is None else Perturbation(**dict(recorded))
    try:
        scenario, _ = load_instance(text, str(file), int(run.seed), used)
    except RedoptError as e:
        raise file_error(f"the run's scenario ({given}): {e}", e) from e
    if scenario.name != run.scenario:
        raise ConfigError(f"{file}: holds scenario {scenario.name!r}, the run is of {run.scenario!r}")
    changed = changed_files(run.files, scenario.robot.files)
    if changed:
        warnings.warn(
            f"the run's robot files changed since it was made: {'; '.join(changed)} "
            "(what is drawn or replayed is the robot as it is now)",
            stacklevel=2,
        )
    return scenario


def changed_files(then: Mapping[str, str], now: Mapping[str, str]) -> list[str]:
    """The files of ``then`` (path to hash, as ``Run.files``) whose content is not in ``now``,
    each as "name (sha256 OLD then, NEW now)": matched by path, else by place in the order (a
    run made in another folder or on another machine), NEW "missing" when there is none."""
    out = []
    now_list = list(now.items())
    for i, (path, digest) in enumerate(then.items()):
        current = now.get(path, now_list[i][1] if i < len(now_list) else None)
        if current != digest:
            out.append(f"{Path(path).name} (sha256 {digest} then, {current or 'missing'} now)")
    return out


def rebuild_plant(run: Run, scenario: Scenario) -> Plant:
    """The run's plant: the scenario's own if the names agree, else the named plant with its
    defaults (``run.json`` records the name only: a suite's plant parameters are not recorded)."""
    return scenario.plant if run.plant == scenario.plant.name else make_plant(run.plant, "run.json: plant")


def rebuild_resolver(run: Run) -> Resolver:
    """The run's resolver with its recorded settings (ConfigError if they no longer build)."""
    try:
        return registry.make(run.resolver, **run.params)
    except RedoptError as e:
        raise ConfigError(f"run.json: resolver {run.resolver!r} with its recorded params: {e}") from e


def replay(
    run: Run,
    source: str | Path | None = None,
    prepare: Callable[[Resolver], None] | None = None,
) -> Run:
    """Simulate ``run`` again from its record (``source``: the scenario file, if not the recorded
    one), as many periods as it logged; ``prepare(resolver)`` is called on the rebuilt resolver
    before the simulation (e.g. to capture what it computes). The log, not checked: see
    :func:`check_reproduced`."""
    scenario = rebuild_scenario(run, source)
    resolver = rebuild_resolver(run)
    if prepare is not None:
        prepare(resolver)
    plant = rebuild_plant(run, scenario)
    latency: str | float | NDArray[np.float64] | None = run.latency
    if latency in ("measured", "replay"):  # the latencies it logged, not new measurements
        latency = run.arrays.get("latency")
        if latency is None:
            raise ConfigError(f"run.json: latency {run.latency!r}, but run.npz logs no latency to replay")
    return simulate(
        scenario,
        resolver,
        seed=run.seed,
        plant=plant,
        max_periods=run.steps,
        sampling=run.sampling,
        latency=latency,
        late=run.late,
    )


def check_reproduced(run: Run, again: Run) -> None:
    """ConfigError, saying where and by how much, unless ``again`` logged the same periods, q
    [rad] and q_dot [rad/s] as ``run``, bit for bit."""
    why = "the scenario file, the resolver's code or the machine differ from the run's"
    changed = changed_files(run.files, again.files)
    if changed:
        why = f"the robot's files changed since the run: {'; '.join(changed)}"
    if run.plant != "ideal":
        why += (
            f", or the plant's parameters do ({run.plant!r} was rebuilt as the scenario's own plant or with its "
            "defaults: run.json records a plant by its name only)"
        )
    if again.steps < run.steps:
        raise ConfigError(
            f"the re-simulation stopped after {again.steps} of the run's {run.steps} periods "
            f"({again.reason or again.status}): {why}"
        )
    for key, unit in (("q", "rad"), ("qdot", "rad/s")):
        logged, redone = np.asarray(run[key]), np.asarray(again[key])[: run.steps]
        if logged.shape != redone.shape:
            raise ConfigError(f"the re-simulation logged {key} of shape {redone.shape}, the run {logged.shape}: {why}")
        differs = np.flatnonzero(np.any(logged != redone, axis=tuple(range(1, logged.ndim))))
        if differs.size:
            k = int(differs[0])
            gap = float(np.max(np.abs(logged[k:] - redone[k:])))
            raise ConfigError(
                f"the re-simulation does not reproduce the logged {key}: it differs from period {k} "
                f"(t = {k * run.h:.3f} s) on, by up to {gap:.3g} {unit}: {why}"
            )
