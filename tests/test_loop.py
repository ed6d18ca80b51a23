"""The control loop's timing rule (redopt.loop): sampling, latency and late commands, against the
closed forms of a Cartesian gantry (its hand is q plus an offset, its Jacobian the identity)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.bench import run_suite
from redopt.bench.report import write_report
from redopt.bench.suite_file import suite_from_dict
from redopt.loop import LoopRule
from redopt.replay import check_reproduced, replay
from redopt.resolver import Command, Resolver
from redopt.run import Run
from redopt.scenario import load_scenario, scenario_from_dict
from redopt.simulate import simulate

GANTRY = Path(__file__).parent / "data" / "gantry" / "gantry.urdf"
H = 0.03
V = 0.1  # [m/s] the target's speed along x


def _gantry(duration: float = 0.9, x0: float = 0.0, **loop) -> redopt.Scenario:
    """The gantry's hand (x0, 0, 0.5) at rest; the target from (0, 0, 0.5) along x at V."""
    data = {
        "name": "gantry_line",
        "robot": {"urdf": str(GANTRY)},
        "q0_deg": [x0, 0.0, 0.0],
        "start": "as_is",
        "h": H,
        "duration": duration,
        "path": {
            "type": "segment",
            "start": [0, 0, 0.5],
            "end": [V * 10, 0, 0.5],
            "duration": 10.0,
            "scaling": "linear",
        },
        **loop,
    }
    return scenario_from_dict(data, "gantry.toml")


class Tracker(Resolver):
    """q_dot(t, q) = v + K (r_d(t) - hand(q)): feedforward of the task's constant velocity v (the
    path's own dr_d/dt is 0 at t = 0) plus hand feedback, as a law."""

    name = "tracker"

    def __init__(self, gain: float = 5.0) -> None:
        self.gain = gain

    def step(self, obs):
        robot, K = obs.robot, self.gain

        def law(t, q):
            r, _ = obs.target_at(t)
            return np.array([V, 0.0, 0.0]) + K * (r - robot.hand_position(q))

        return Command(law=law)


def _errors(run: Run) -> np.ndarray:
    return (run["target"] - run["hand"])[:, 0]


def test_continuous_and_held_follow_their_discrete_closed_forms():
    """Error e = r_d - hand obeys e' = -K e: the RK4 of the law gives e_k = g^k e_0 with
    g = 1 - a + a^2/2 - a^3/6 + a^4/24 (a = hK); the held law e_k = (1 - a)^k e_0."""
    K, e0 = 5.0, 0.01
    a = H * K
    k = np.arange(30)
    cont = simulate(_gantry(x0=-e0), Tracker(K))
    held = simulate(_gantry(x0=-e0, sampling="held"), Tracker(K))
    g = 1 - a + a**2 / 2 - a**3 / 6 + a**4 / 24
    np.testing.assert_allclose(_errors(cont), e0 * g**k, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_errors(held), e0 * (1 - a) ** k, rtol=0, atol=1e-12)
    assert held.latency == "none" and np.all(held["latency"] == 0.0)


@pytest.mark.parametrize("L", [0.004, 0.0175, 0.03])
def test_a_fixed_latency_gives_the_analytic_lag(L):
    """Pure feedforward (K = 0) delayed by L from rest lags by exactly v L; with feedback the error
    follows e_{k+1} = e_k + h v - L u_{k-1} - (h - L) u_k, u_k = v + K e_k, u_{-1} = 0 (rest)."""
    ff = simulate(_gantry(sampling="held", latency=L), Tracker(0.0))
    np.testing.assert_allclose(_errors(ff)[1:], V * L, rtol=0, atol=1e-12)
    K = 8.0
    fb = simulate(_gantry(sampling="held", latency=L), Tracker(K))
    e, u_prev = [0.0], 0.0
    for _ in range(fb.steps - 1):
        u = V + K * e[-1]
        e.append(e[-1] + H * V - L * u_prev - (H - L) * u)
        u_prev = u
    np.testing.assert_allclose(_errors(fb), e, rtol=0, atol=1e-12)
    assert fb.latency == L and np.all(fb["latency"] == L)
    assert redopt.metrics(fb)["deadline_misses"] == 0 and redopt.metrics(fb)["latency_max_s"] == L


class Sleeper(Resolver):
    """Commands x velocity 0.01 (n + 1) at its n-th sample, sleeping 45 ms at every other sample."""

    name = "sleeper"

    def reset(self, scenario, rng):
        self.n = 0

    def step(self, obs):
        if self.n % 2 == 0:
            time.sleep(0.045)
        self.n += 1
        u = np.zeros(obs.robot.dof)
        u[0] = 0.01 * self.n
        return Command(qdot=u, info={"n": self.n})


def _expected_x(run: Run, late: str) -> np.ndarray:
    """x at every period start from the logged latencies: each sample's command acts from its
    sample time plus its latency (a dropped one never), piecewise constant from rest."""
    t, lat = run["t"], run["latency"]
    switches = [(0.0, 0.0)]
    n = 0
    for k in np.flatnonzero(np.isfinite(lat)):
        n += 1
        if late == "drop" and lat[k] > H:
            continue
        switches.append((t[k] + lat[k], 0.01 * n))
    x, out = 0.0, []
    for j in range(run.steps):
        out.append(x)
        a, b = t[j], t[j] + H
        for (s0, u), (s1, _) in zip(switches, [*switches[1:], (np.inf, 0.0)], strict=True):
            x += u * max(0.0, min(b, s1) - max(a, s0))
    return np.array(out)


@pytest.mark.parametrize("late", ["apply", "drop"])
def test_a_slow_resolver_is_late_as_the_policy_states(late):
    """Measured latency: a 45 ms step in a 30 ms period is a deadline miss; "apply" uses its
    command when it arrives and samples next at the first period start after that, "drop"
    discards it and samples at the next period; the log follows from the logged latencies."""
    run = simulate(_gantry(duration=0.6, sampling="held", latency="measured", late=late), Sleeper())
    lat = run["latency"]
    sampled = np.flatnonzero(np.isfinite(lat))
    assert sampled[0] == 0 and np.all(lat[sampled][::2] >= 0.045)  # every other sample slept
    np.testing.assert_array_equal(lat[sampled], run["compute_time"][sampled])
    misses = int(np.sum(lat[sampled] > H))
    assert redopt.metrics(run)["deadline_misses"] == misses >= sampled.size // 2
    for i, k in enumerate(sampled[:-1]):  # where the next sample is taken
        later = int(lat[k] // H) if (lat[k] > H and late == "apply") else 0
        assert sampled[i + 1] == k + 1 + later
    if late == "drop":
        np.testing.assert_array_equal(sampled, np.arange(run.steps))
    np.testing.assert_allclose(run["q"][:, 0], _expected_x(run, late), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(run.info["n"][sampled], np.arange(1, sampled.size + 1))
    again = simulate(_gantry(duration=0.6, sampling="held", late=late), Sleeper(), latency=lat)
    np.testing.assert_array_equal(again["q"], run["q"])  # the logged latencies replay the run
    assert again.latency == "replay"


def test_qp_held_equals_its_own_hold_and_a_measured_run_replays(tmp_path):
    sc = load_scenario("straight")
    held = simulate(sc, registry.make("qp"), sampling="held", max_periods=40)
    own = simulate(sc, registry.make("qp", hold=True), max_periods=40)
    np.testing.assert_array_equal(held["q"], own["q"])
    np.testing.assert_array_equal(held["qdot"], own["qdot"])
    measured = simulate(sc, registry.make("qp"), sampling="held", latency="measured", max_periods=40)
    assert measured.latency == "measured" and np.all(measured["latency"] > 0)
    measured.save(tmp_path / "run")
    loaded = Run.load(tmp_path / "run")
    again = replay(loaded)
    check_reproduced(loaded, again)
    assert again.latency == "replay" and again.sampling == "held"


def test_a_scenario_file_names_its_latency():
    base = {
        "name": "s",
        "robot": {"urdf": str(GANTRY)},
        "q0_deg": [0.0, 0.0, 0.0],
        "start": "as_is",
        "path": {"type": "segment", "start": [0, 0, 0.5], "end": [0.1, 0, 0.5], "duration": 1.0},
    }
    sc = scenario_from_dict(base, "s.toml")
    assert sc.loop == LoopRule() and sc.loop.default
    sc = scenario_from_dict({**base, "latency": 0.01, "late": "drop"}, "s.toml")
    assert sc.loop == LoopRule("continuous", 0.01, "drop") and sc.loop.describe().endswith("(late commands dropped)")
    assert scenario_from_dict({**base, "latency": "measured"}, "s.toml").latency == "measured"
    with pytest.raises(redopt.ConfigError, match=r"s.toml: latency: unknown value 'soon'; allowed: none, measured or"):
        scenario_from_dict({**base, "latency": "soon"}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"s.toml: latency: expected a number of seconds in \[0, 10\]"):
        scenario_from_dict({**base, "latency": -0.01}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"s.toml: latency: .*got bool"):
        scenario_from_dict({**base, "latency": True}, "s.toml")
    with pytest.raises(redopt.ConfigError, match=r"s.toml: late: unknown value 'queue'; allowed: apply, drop"):
        scenario_from_dict({**base, "late": "queue"}, "s.toml")


def test_a_suite_sets_the_rule_for_every_scenario_and_keeps_todays_ids():
    """A suite's fields override each scenario's; the rule enters the case id only when it is not
    today's loop, so the ids of every earlier suite stay."""
    data = {"name": "t", "scenarios": ["straight", "curve"], "resolvers": [{"name": "pinv"}]}
    plain = suite_from_dict(data).cases()
    timed = suite_from_dict({**data, "sampling": "held", "latency": "measured"}).cases()
    assert {c.case_id for c in plain}.isdisjoint({c.case_id for c in timed})
    assert all(c.loop == {"sampling": "held", "latency": "measured", "late": "apply"} for c in timed)
    bare = [c.__class__(**{**c.to_dict(), "loop": {}}) for c in plain]
    assert [c.case_id for c in bare] == [c.case_id for c in plain]
    with pytest.raises(redopt.ConfigError, match=r"<suite>: sampling: unknown value 'zoh'"):
        suite_from_dict({**data, "sampling": "zoh"})


def test_a_suite_row_records_the_rule(tmp_path):
    data = {
        "name": "t",
        "scenarios": ["straight"],
        "resolvers": [{"name": "pinv"}],
        "sampling": "held",
        "latency": 0.005,
    }
    table = run_suite(suite_from_dict(data), tmp_path / "out", executor="inline", progress=False)
    row = table.iloc[0]
    assert (row["sampling"], row["latency"], row["late"]) == ("held", "0.005", "apply")
    assert row["latency_max_s"] == 0.005 and row["deadline_misses"] == 0
    report = write_report(tmp_path / "out").read_text()
    assert "held, latency 0.005 s (late commands applied)" in report
