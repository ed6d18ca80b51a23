"""Declared settings (redopt.settings): every declared bound, choice and type of every built-in
resolver enforced, with the right error type and a message naming the setting, its range and unit;
cross-field checks; parameters(); the registry's conversion of command-line strings."""

from __future__ import annotations

import math
import types
from typing import Any, Literal

import numpy as np
import pytest
import qpsolvers

import redopt
from redopt import registry
from redopt.errors import ConfigError, ShapeError, UnknownNameError, ValueRangeError
from redopt.resolver import KP_SETTING, Command, Resolver, setting
from redopt.settings import Parameter, Settings, require_less
from solvers.ga import GASettings

DECLARED = ("pinv", "gradient", "multipreview", "predictive", "mpc")
"""The built-in resolvers that declare their settings (qp still writes its own __init__)."""


def _classes() -> list[type[Settings]]:
    return [registry.get(name) for name in DECLARED] + [GASettings]


SETTINGS = [(cls, p) for cls in _classes() for p in cls.parameters().values()]


def _cases(keep: Any = lambda p: True) -> Any:
    """The (class, setting) pairs whose setting passes ``keep``, with readable ids."""
    chosen = [(cls, p) for cls, p in SETTINGS if keep(p)]
    return pytest.mark.parametrize("cls, p", chosen, ids=[f"{cls.__name__}.{p.name}" for cls, p in chosen])


def _number_kind(p: Parameter) -> type | None:
    """int or float if the setting is a number (or none), else None."""
    members = set(getattr(p.annotation, "__args__", (p.annotation,)))
    for kind in (int, float):
        if kind in members:
            return kind
    return None


def _outside(p: Parameter, side: str) -> float | int:
    """The nearest value beyond the low or high bound."""
    kind, bound = _number_kind(p), p.low if side == "low" else p.high
    assert bound is not None and kind is not None
    is_open = p.low_open if side == "low" else p.high_open
    if is_open:
        return kind(bound)
    if kind is int:
        return int(bound) - 1 if side == "low" else int(bound) + 1
    return float(np.nextafter(bound, -math.inf if side == "low" else math.inf))


def _assert_names_range_and_unit(message: str, p: Parameter) -> None:
    assert message.startswith(f"{p.name}: "), message
    bounds = p.bounds(whole=_number_kind(p) is int)
    assert bounds in message, message
    assert p.unit in message, message


def test_every_builtin_resolver_but_qp_declares_its_settings():
    for name in DECLARED:
        cls = registry.get(name)
        assert "__init__" not in vars(cls), name
        assert all(p.declared and p.doc for p in cls.parameters().values()), name


@_cases()
def test_the_default_is_accepted_and_stored(cls, p):
    obj = cls(**{p.name: p.default})
    assert obj.get_params()[p.name] == p.default
    assert cls().get_params()[p.name] == p.default


@_cases(lambda p: p.low is not None)
def test_below_the_low_bound_is_a_range_error(cls, p):
    with pytest.raises(ValueRangeError) as err:
        cls(**{p.name: _outside(p, "low")})
    _assert_names_range_and_unit(str(err.value), p)


@_cases(lambda p: p.high is not None)
def test_above_the_high_bound_is_a_range_error(cls, p):
    with pytest.raises(ValueRangeError) as err:
        cls(**{p.name: _outside(p, "high")})
    _assert_names_range_and_unit(str(err.value), p)


@_cases(lambda p: p.low is not None)
def test_the_bounds_themselves_follow_open_and_closed(cls, p):  # at the Parameter: cross-field rules aside
    for bound, is_open in ((p.low, p.low_open), (p.high, p.high_open)):
        if bound is None:
            continue
        value = _number_kind(p)(bound)  # type: ignore[misc]
        if is_open:
            with pytest.raises(ValueRangeError):
                p.check(value)
        else:
            assert p.check(value) == value


@_cases(lambda p: _number_kind(p) is not None)
def test_nan_and_infinity_are_range_errors(cls, p):
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueRangeError) as err:
            cls(**{p.name: bad})
        _assert_names_range_and_unit(str(err.value), p)
    with pytest.raises(ValueRangeError, match=rf"resolver 'x': {p.name}: expected"):  # as a command line gives it
        registry.coerce_param("x", p, "nan")


def _wrong_type(p: Parameter) -> list[Any]:
    if _number_kind(p) is not None and p.allowed() is not None:  # a number or a word: a word is a choice
        return [True, [1.0]]
    if _number_kind(p) is not None:
        return ["fast", True, [1.0]]
    if p.annotation is bool:
        return ["yes", 1, None]
    if p.annotation == (bool | None):  # an optional flag: none is a value
        return ["yes", 1]
    if p.allowed() is not None:
        return [3, None, 1.5]
    if p.name == "solver_options":
        return [[1], "tol", 3]
    raise AssertionError(f"no wrong-type values for {p.name}: {p.annotation}")


@_cases()
def test_a_value_of_the_wrong_type_is_a_config_error(cls, p):
    for bad in _wrong_type(p):
        with pytest.raises(ConfigError) as err:
            cls(**{p.name: bad})
        message = str(err.value)
        assert message.startswith(f"{p.name}: expected ") and message.endswith(f"got {bad!r}"), message


@_cases(lambda p: p.allowed() is not None)
def test_a_value_not_among_the_choices_is_an_unknown_name_listing_them(cls, p):
    with pytest.raises(UnknownNameError) as err:
        cls(**{p.name: "no-such-value"})
    message = str(err.value)
    assert message.startswith(f"{p.name}: unknown value 'no-such-value'; allowed: "), message
    assert all(repr(a) in message for a in p.allowed() or ())


def test_whole_numbers_take_integral_floats_and_refuse_fractions():
    assert GASettings(population=40.0).population == 40 and isinstance(GASettings(population=40.0).population, int)
    with pytest.raises(ConfigError, match=r"population: expected a whole number in \[2, 10000\], got 2.5"):
        GASettings(population=2.5)
    assert isinstance(registry.make("gradient", gain=3).gain, float)  # an int for a float: converted
    assert registry.make("gradient", gain=np.float32(0.5)).gain == 0.5


def test_an_unknown_setting_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match=r"Gradient: unknown setting\(s\) \['gane'\]; valid settings: gain, kp"):
        registry.get("gradient")(gane=1.0)
    with pytest.raises(TypeError):  # keyword-only
        registry.get("gradient")(200.0)


# -- cross-field checks --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, params, kind, match",
    [
        ("mpc", {"safety_distance": 0.1}, ValueRangeError, r"safety_distance: expected less than influence_distance"),
        ("mpc", {"safety_distance": 0.03, "influence_distance": 0.02}, ValueRangeError, r"\(0.02 m\), got 0.03 m"),
        ("multipreview", {"count": 2, "weights": (1.0, 2.0, 3.0)}, ShapeError, r"weights: expected 2 weights"),
        ("multipreview", {"population": 5, "elite": 5}, ValueRangeError, r"elite: expected 0 <= elite < population"),
        ("predictive", {"population": 5, "elite": 2, "immigrants": 4}, ValueRangeError, r"immigrants: expected 0 <="),
        ("predictive", {"population": 3, "elite": 0, "tournament": 4}, ValueRangeError, r"tournament: expected a size"),
        ("mpc", {"solver": "sqpmethod", "solver_options": {"ipopt.tol": 1e-8}}, UnknownNameError, r"not allowed"),
    ],
)
def test_cross_field_checks(name, params, kind, match):
    with pytest.raises(kind, match=match):
        registry.make(name, **params)


def test_cross_field_checks_pass_at_their_edges():
    assert registry.make("mpc", safety_distance=0.0999).safety_distance == 0.0999
    r = registry.make("multipreview", population=5, elite=4, immigrants=1, tournament=5, count=2, weights=(1.0, 2.0))
    assert r.ga_settings.population == 5 and r.k.tolist() == [1.0, 2.0]


# -- parameters() -------------------------------------------------------------------------------


def test_parameters_hold_the_declarations():
    spec = registry.get("gradient").parameters()
    assert list(spec) == ["gain", "kp", "gradient", "fd_step", "max_speed", "kernel"]
    gain = spec["gain"]
    assert (gain.annotation, gain.default, gain.unit, gain.low, gain.high) == (
        float,
        200.0,
        "rad^2/s per unit of AMSIP",
        0,
        1e6,
    )
    assert gain.doc.startswith("Step gain k") and "[rad^2/s" not in gain.doc  # the unit is data, not doc text
    fd = spec["fd_step"]
    assert (fd.low, fd.high, fd.low_open, fd.high_open, fd.unit) == (0.0, 1.0, True, False, "rad")
    assert spec["gradient"].annotation == Literal["analytic", "fd"] and spec["gradient"].allowed() == ("analytic", "fd")
    assert spec["kp"].annotation == float | None and spec["kp"].describe() == "in [0, 1000] 1/s"
    predictive = registry.get("predictive").parameters()
    assert list(predictive)[:3] == ["predictor", "interval", "count"]  # own settings first, then the bases'
    assert list(predictive)[-1] == "generations_per_step" and predictive["predictor"].allowed() == (
        "first_order",
        "hold",
    )
    mpc = registry.get("mpc").parameters()
    assert mpc["solver_options"].default == {} and mpc["time_limit"].describe() == "in (0, 3600] s"


def test_the_hand_gain_setting_is_declared_once():
    for name in ("pinv", "gradient", "multipreview", "predictive"):
        kp = registry.get(name).parameters()["kp"]
        assert kp == Parameter(**{**vars(KP_SETTING), "name": "kp", "annotation": float | None})


def test_the_class_docstring_lists_the_settings_with_units():
    doc = registry.get("gradient").__doc__ or ""
    assert doc.splitlines()[0].startswith("Gradient projection")  # redopt list's line
    assert "fd_step: Central-difference step" in doc and "(in (0, 1] rad)" in doc


def test_hand_gain_is_the_resolver_kp_else_the_scenario_kp():
    sc = redopt.load_scenario("straight")
    for r, expected in ((registry.make("pinv"), sc.kp), (registry.make("pinv", kp=3.0), 3.0)):
        r.reset(sc, np.random.default_rng(0))
        assert r.hand_gain == expected
    mpc = registry.make("mpc")  # no kp setting: the scenario's
    mpc.scenario = sc
    assert mpc.hand_gain == sc.kp


# -- the registry's conversion of command-line strings -------------------------------------------


def test_make_converts_command_line_strings():
    g = registry.make("gradient", gain="0.5", kp="none", gradient="fd", fd_step="1e-3")
    assert (g.gain, g.kp, g.gradient, g.fd_step) == (0.5, None, "fd", 1e-3)
    r = registry.make("multipreview", weights="0.2,0.3,0.5", hold_redundancy="false", count="3", joints="none")
    assert r.weights == (0.2, 0.3, 0.5) and r.hold_redundancy is False and r.count == 3 and r.joints is None
    assert registry.make("multipreview", weights="unit", hold_redundancy="true").weights == "unit"
    assert registry.make("multipreview", hold_redundancy="0").hold_redundancy is False
    m = registry.make(
        "mpc", solver="ipopt", collisions="false", solver_options='{"ipopt": {"tol": 1e-8}}', time_limit="0.03"
    )
    assert m.collisions is False and m.solver_options == {"ipopt.tol": 1e-8} and m.time_limit == 0.03
    assert registry.make("predictive", predictor="hold").predictor == "hold"


@pytest.mark.parametrize(
    "name, params, kind, match",
    [
        ("gradient", {"gain": "-1"}, ValueRangeError, r"resolver 'gradient': gain: expected a finite number in \[0"),
        ("gradient", {"gain": "1e400"}, ValueRangeError, r"gain: expected a finite number .*, got inf"),
        ("gradient", {"gradient": "FD"}, UnknownNameError, r"gradient: unknown value 'FD'; allowed: 'analytic', 'fd'"),
        (
            "multipreview",
            {"weights": "0.2,x"},
            UnknownNameError,
            r"weights: unknown value '0.2,x'; .* or a list of finite",
        ),
        ("multipreview", {"count": "2.5"}, ConfigError, r"count: expected a whole number in \[1, 100\], got '2.5'"),
        ("multipreview", {"hold_redundancy": "perhaps"}, ConfigError, r"hold_redundancy: expected true or false"),
        ("mpc", {"solver_options": "{not json"}, ConfigError, r"solver_options: expected a table, got '\{not json'"),
        ("pinv", {"kp": "none", "kq": "1"}, UnknownNameError, r"unknown parameter\(s\) \['kq'\]; valid parameters: kp"),
    ],
)
def test_make_refuses_bad_strings_with_the_kind_of_mistake(name, params, kind, match):
    with pytest.raises(kind, match=match):
        registry.make(name, **params)


# -- declarations -------------------------------------------------------------------------------


def _still() -> Command:
    return Command(qdot=np.zeros(7))


@pytest.mark.parametrize(
    "body, match",
    [
        ({"gain": setting("Gain", default=1.0)}, r"needs a type annotation"),
        ({"__annotations__": {"gain": "float"}, "gain": 1.0}, r"an annotated class attribute is a setting"),
        ({"__annotations__": {"gain": "float"}, "gain": setting("Gain", default=-1.0, low=0)}, r"fails its own"),
        ({"__annotations__": {"mode": "str"}, "mode": setting("Mode", default="a", low=0)}, r"bounds are for numbers"),
        ({"__annotations__": {"w": "list[float]"}, "w": setting("W", default=[1.0])}, r"must be immutable"),
        ({"__annotations__": {"step": "float"}, "step": setting("Step", default=1.0)}, r"reserved"),
        ({"__annotations__": {"hand_gain": "float"}, "hand_gain": setting("H", default=1.0)}, r"reserved"),
        ({"__annotations__": {"g": "float"}, "g": setting("", default=1.0)}, r"needs a doc line"),
        ({"__annotations__": {"g": "Literal['a']"}, "g": setting("G", default="a", choices=("a",))}, r"once"),
        ({"__annotations__": {"g": "complex"}, "g": setting("G", default=1j)}, r"unsupported setting type"),
    ],
)
def test_a_declaration_that_cannot_work_fails_when_the_class_is_made(body, match):
    def fill(ns: dict[str, Any]) -> None:
        ns.update({"__module__": __name__, "step": lambda self, obs: _still(), **body})

    with pytest.raises(TypeError, match=match):
        types.new_class("Bad", (Resolver,), exec_body=fill)


def test_choices_from_a_function_are_asked_when_a_value_is_checked():
    installed = ["a", "b"]

    class Chooser(Settings):
        backend: str = setting("Backend", default="a", choices=lambda: tuple(installed), hint="Install more: pip x")

    with pytest.raises(UnknownNameError, match=r"backend: unknown value 'c'; allowed: 'a', 'b'. Install more: pip x"):
        Chooser(backend="c")
    installed.append("c")
    assert Chooser(backend="c").backend == "c"
    installed.remove("a")
    with pytest.raises(UnknownNameError, match=r"allowed: 'b', 'c'"):
        Chooser()  # the default too, once it is no longer installed


def test_a_hand_written_init_lists_its_keywords_and_converts_strings():
    class Legacy(Resolver):
        name = "legacy_test"

        def __init__(self, scale: float = 1.0, mode: Literal["a", "b"] = "a") -> None:
            self.scale, self.mode = scale, mode

        def step(self, obs):
            return _still()

    spec = Legacy.parameters()
    assert list(spec) == ["scale", "mode"] and not spec["scale"].declared and spec["scale"].default == 1.0
    assert registry.coerce_param("legacy_test", spec["scale"], "2.5") == 2.5
    with pytest.raises(UnknownNameError, match=r"mode: unknown value 'c'"):
        registry.coerce_param("legacy_test", spec["mode"], "c")
    assert Legacy(scale=2.0).get_params() == {"scale": 2.0, "mode": "a"}


def test_the_qp_settings_can_be_declared():
    """QP's 17 settings (solvers/qp.py still writes its own __init__) in the declared form: an
    installed-backend choice with an install hint, an optional number, flags, two cross-field
    rules; the defaults are QP's."""

    class QPSettings(Settings):
        backend: str = setting(
            "qpsolvers backend", default="daqp", choices=lambda: sorted(qpsolvers.available_solvers), hint="pip install"
        )
        kp: float | None = KP_SETTING
        objective: Literal["amsip", "omega", "none"] = setting("The index pushed up", default="amsip")
        gain: float = setting("Gain k", default=200.0, unit="rad/s per unit of the index gradient", low=0, high=1e6)
        max_speed: float = setting("Cap on |k grad|", default=1.0, unit="rad/s", low=0, high=100, low_open=True)
        posture_gain: float = setting("Pull toward q0 (0: off)", default=0.0, unit="1/s", low=0, high=1e3)
        velocity_weight: float = setting("w_q", default=1.0, low=0, high=1e12, low_open=True)
        slack_weight: float = setting("w_s", default=1e6, unit="per (m/s)^2", low=0, high=1e12, low_open=True)
        collisions: bool = setting("Whether to add the collision rows", default=True)
        influence_distance: float = setting("d_i", default=0.1, unit="m", low=0, high=10, low_open=True)
        safety_distance: float = setting("d_s", default=0.005, unit="m", low=0, high=10)
        collision_gain: float = setting("xi", default=0.2, unit="m/s", low=0, high=100, low_open=True)
        joint_influence: float = setting("rho_i", default=0.3, unit="rad", low=0, high=2 * np.pi, low_open=True)
        joint_margin: float = setting("rho_s", default=0.05, unit="rad", low=0, high=2 * np.pi)
        joint_gain: float = setting("xi_q", default=1.0, unit="rad/s", low=0, high=100, low_open=True)
        guard: bool = setting("Check each period's RK4 stages", default=True)
        hold: bool = setting("Hold the QP's q_dot over the period", default=False)

        def check_settings(self) -> None:
            super().check_settings()
            require_less(self, "safety_distance", "influence_distance")
            require_less(self, "joint_margin", "joint_influence")

    legacy = registry.get("qp").parameters()
    assert {k: p.default for k, p in QPSettings.parameters().items()} == {k: p.default for k, p in legacy.items()}
    with pytest.raises(UnknownNameError, match=r"backend: unknown value 'nope'; allowed: .*'daqp'.*pip install"):
        QPSettings(backend="nope")
    with pytest.raises(ValueRangeError, match=r"joint_margin: expected less than joint_influence \(0.3 rad\)"):
        QPSettings(joint_margin=0.5)
    assert QPSettings(kp=None).kp is None and QPSettings(hold=np.bool_(True)).hold is True
