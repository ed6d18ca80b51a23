"""The registry (redopt.registry): entry points, runtime registration, parameter checking and coercion."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

import redopt
from redopt import registry
from redopt.resolver import Command, Resolver
from redopt.scenario import load_scenario
from redopt.simulate import simulate


def test_builtins_available():
    assert {"pinv", "gradient"} <= set(registry.available())


def test_entry_point_plugin_is_found_and_runs(tmp_path, monkeypatch):
    pkg = tmp_path / "redopt_test_plugin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        textwrap.dedent(
            '''
            import numpy as np
            from redopt.resolver import Command, Resolver

            class Still(Resolver):
                """Keeps the joints still."""
                name = "still"

                def __init__(self, scale: float = 1.0) -> None:
                    self.scale = scale

                def step(self, obs):
                    return Command(qdot=np.zeros(obs.robot.dof) * self.scale)
            '''
        )
    )
    dist = tmp_path / "redopt_test_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: redopt-test-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[redopt.resolvers]\nstill = redopt_test_plugin:Still\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "still" in registry.available()
    r = registry.make("still", scale="2.5")
    assert r.scale == 2.5
    sc = load_scenario("straight")
    run = simulate(sc, r)
    assert run.status == "ok"
    np.testing.assert_allclose(run["q"], np.broadcast_to(sc.q0, run["q"].shape))
    sys.modules.pop("redopt_test_plugin", None)


def test_runtime_register():
    @registry.register
    class Zero(Resolver):
        name = "zero_test"

        def step(self, obs):
            return Command(qdot=np.zeros(obs.robot.dof))

    assert "zero_test" in registry.available()
    assert isinstance(registry.make("zero_test"), Zero)
    with pytest.raises(redopt.ConfigError, match="needs a class attribute `name`"):
        registry.register(type("Nameless", (Zero,), {"name": ""}))


def test_unknown_name_and_parameter_messages():
    with pytest.raises(redopt.UnknownNameError, match=r"unknown name 'nope'; available: .*gradient.*pinv"):
        registry.make("nope")
    with pytest.raises(
        redopt.UnknownNameError,
        match=r"unknown parameter\(s\) \['gane'\]; valid parameters: gain: float = 200.0",
    ):
        registry.make("gradient", gane=1)
    with pytest.raises(
        redopt.ConfigError,
        match=r"resolver 'gradient': gain: expected a finite number in \[0, 1e\+06\] rad\^2/s .*, got 'fast'",
    ):
        registry.make("gradient", gain="fast")
    with pytest.raises(
        redopt.UnknownNameError,
        match=r"resolver 'gradient': gradient: unknown value 'exact'; allowed: 'analytic', 'fd'",
    ):
        registry.make("gradient", gradient="exact")


def test_coercion_of_strings():
    g = registry.make("gradient", gain="10", kp="none", gradient="fd")
    assert g.gain == 10.0 and g.kp is None and g.gradient == "fd"
    assert registry.make("pinv", kp="3").kp == 3.0


def test_parameters_are_documented():
    for name in ("pinv", "gradient", "multipreview", "predictive", "mpc"):
        for p in registry.get(name).parameters().values():
            assert p.doc, f"{name}.{p.name} has no doc line"


def test_table_parameters_take_json_on_the_command_line():
    from redopt.registry import coerce_param

    spec = registry.get("mpc").parameters()["solver_options"]
    assert coerce_param("mpc", spec, '{"ipopt.tol": 1e-8}') == {"ipopt.tol": 1e-8}
    assert coerce_param("mpc", spec, {"max_iter": 3}) == {"max_iter": 3}
    assert coerce_param("mpc", spec, "{}") == {}
    with pytest.raises(redopt.ConfigError, match=r"resolver 'mpc': solver_options: expected a table, got '\[1\]'"):
        coerce_param("mpc", spec, "[1]")


def test_target_at_takes_arrays_and_refuses_to_peek():
    import dataclasses

    from redopt.simulate import observe

    sc = dataclasses.replace(load_scenario("straight"), window=1.0)

    obs = observe(sc, 1.0, sc.q0, sc.q0)
    times = np.array([1.0, 1.5, 2.0])
    r, v = obs.target_at(times)
    assert r.shape == (3, 3) and v.shape == (3, 3)
    np.testing.assert_allclose(r[1], sc.trajectory.position(1.5))
    with pytest.raises(redopt.RedoptError, match="visibility window"):
        obs.target_at(np.array([1.0, 2.1]))


class _Held(Resolver):
    name = "held_for_a_block"

    def step(self, obs):
        return Command(qdot=np.zeros(obs.robot.dof))


def test_using_registers_for_a_with_block_only():
    assert "held_for_a_block" not in registry.available()
    with registry.using(_Held):
        assert registry.get("held_for_a_block") is _Held
        assert "held_for_a_block" in registry.available()
    assert "held_for_a_block" not in registry.available()
    with pytest.raises(RuntimeError), registry.using(_Held):  # restored when the block raises too
        raise RuntimeError("inside")
    assert "held_for_a_block" not in registry.registered()


def test_using_restores_the_registration_it_replaced():
    class Other(_Held):
        pass

    registry.register(_Held)
    with registry.using(Other):
        assert registry.get("held_for_a_block") is Other
    assert registry.get("held_for_a_block") is _Held


def test_using_refuses_what_register_refuses():
    class Pinv2(_Held):
        name = "pinv"  # an installed distribution provides it

    class Twin(_Held):
        pass

    with pytest.raises(redopt.ConfigError, match=r"register: resolver name 'pinv' is already provided by"):
        with registry.using(_Held, Pinv2):
            pass
    assert "held_for_a_block" not in registry.registered()  # the first one undone as well
    with pytest.raises(redopt.ConfigError, match=r"using: two classes named 'held_for_a_block'"):
        with registry.using(_Held, Twin):
            pass
