"""Tests of the effect library: each effect against hand-computed values, the registry, user
effect files, and the compiled simulator with every law-level effect."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import drillid.model.effects
from drillid.errors import ConfigError, DataError
from drillid.model.effects import (
    EFFECTS,
    Effect,
    available_effects,
    get_effect,
    load_effect_file,
    register_effect,
)
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "examples" / "my_effect.py"
PAPER_LAW = BitRockLaw.named("paper")
LAW_LEVEL = ["stiction", "viscous", "rock_drift", "rock_drift_depth", "wob_coupling",
             "sensor_lag"]


def paper_torque(w: float, a: float) -> float:
    """Eq. (11)-(12) with the printed values, by hand (w > 0)."""
    b0, b1, b2, b3, b4, b5, beta1, beta2 = -3478.0, 938.0, 2.56, 0.38, 0.78, 1.1, 0.14, 10.6
    speed_term = b2 * w**b4 / (1.0 + b3 * w**b5)
    return -b0 * (math.tanh(b1 * w) + speed_term * (1.0 + beta1 * math.tanh(beta2 * a)))


def test_paper_law_matches_hand_formula() -> None:
    # Anchors the other tests: they compare effects against this hand formula.
    assert PAPER_LAW.evaluate([3.0], [-2.0])[0] == pytest.approx(paper_torque(3.0, -2.0), rel=1e-12)


# --------------------------------------------------------------------------- each effect
def test_library_has_the_issue_effects() -> None:
    names = set(available_effects())
    assert set(LAW_LEVEL) | {"hysteresis", "top_drive"} <= names
    for name in names:
        effect = get_effect(name)
        assert effect.summary
        for parameter in effect.parameters:
            assert parameter.unit and parameter.citation and parameter.description


def test_stiction_adds_the_stribeck_peak() -> None:
    law = BitRockLaw.named("paper", effects=["stiction"])
    values = {"stiction_gain": 6000.0, "stiction_speed": 0.8}
    w, a = 0.5, 4.0
    expected = paper_torque(w, a) + 6000.0 * math.exp(-((0.5 / 0.8) ** 2)) * math.tanh(938 * 0.5)
    assert law.evaluate([w], [a], values)[0] == pytest.approx(expected, rel=1e-12)
    # Odd in speed: backwards the peak opposes motion too (tob = -b0 tanh(b1 w) - peak).
    backwards = law.evaluate([-0.5], [0.0], values)[0]
    assert backwards == pytest.approx(
        -3478.0 * math.tanh(938 * 0.5) - 6000.0 * math.exp(-((0.5 / 0.8) ** 2)), rel=1e-9
    )
    # Gone at high speed.
    assert law.evaluate([8.0], [0.0], values)[0] == pytest.approx(paper_torque(8.0, 0.0),
                                                                 rel=1e-12)


def test_viscous_adds_a_term_linear_in_speed() -> None:
    law = BitRockLaw.named("paper", effects=["viscous"])
    for w in (0.7, 12.0):
        assert law.evaluate([w], [1.0], {"viscous_coefficient": 150.0})[0] == pytest.approx(
            paper_torque(w, 1.0) + 150.0 * w, rel=1e-12)
    assert "b2" in get_effect("viscous").confounded_with


def test_rock_drift_scales_with_time() -> None:
    law = BitRockLaw.named("paper", effects=["rock_drift"])
    values = {"rock_drift_k": 0.1, "rock_drift_t_ref": 300.0, "rock_drift_t_scale": 300.0}
    result = law.evaluate([4.0], [0.5], values, time=450.0)[0]
    assert result == pytest.approx(paper_torque(4.0, 0.5) * 1.05, rel=1e-12)
    assert law.channels == []


def test_rock_drift_depth_scales_with_depth() -> None:
    law = BitRockLaw.named("paper", effects=["rock_drift_depth"])
    assert law.channels == ["depth_m"]
    values = {"rock_drift_depth_k": -0.2, "rock_drift_depth_d_ref": 5200.0,
              "rock_drift_depth_d_scale": 2.0}
    result = law.evaluate([4.0], [0.5], values, channels={"depth_m": 5201.0})[0]
    assert result == pytest.approx(paper_torque(4.0, 0.5) * 0.9, rel=1e-12)
    with pytest.raises(ConfigError, match="depth_m"):
        law.evaluate([4.0], [0.5], values)


def test_wob_coupling_scales_with_the_weight_ratio() -> None:
    law = BitRockLaw.named("paper", effects=["wob_coupling"])
    assert law.channels == ["wob_N"]
    values = {"wob_exponent": 0.5, "wob_reference_N": 1.0e5}
    result = law.evaluate([6.0], [0.0], values, channels={"wob_N": 1.44e5})[0]
    assert result == pytest.approx(paper_torque(6.0, 0.0) * 1.2, rel=1e-12)
    # Bit off bottom: the ratio is floored at 1e-3 and the torque stays finite.
    lifted = law.evaluate([6.0], [0.0], values, channels={"wob_N": -10.0})[0]
    assert lifted == pytest.approx(paper_torque(6.0, 0.0) * math.sqrt(1e-3), rel=1e-12)


def test_sensor_lag_evaluates_the_law_at_the_delayed_speed() -> None:
    law = BitRockLaw.named("paper", effects=["sensor_lag"])
    result = law.evaluate([5.0], [20.0], {"lag_tau": 0.05})[0]
    assert result == pytest.approx(paper_torque(5.0 - 0.05 * 20.0, 20.0), rel=1e-12)


OMEGA_F = 2 * np.pi * 0.11


def slip_speed(t):
    """A slip-like bit speed: 2 to 18 rad/s with a rise time of about 2 s."""
    return 10.0 + 8.0 * np.sin(OMEGA_F * t)


def slip_acceleration(t):
    return 8.0 * OMEGA_F * np.cos(OMEGA_F * t)


def lag_errors(name: str, tau: float, mask_switch: bool = False) -> tuple[float, float]:
    """Largest error of the first-order lag model and of ignoring the lag, against the law
    evaluated exactly on the delayed signal ``w(t - tau), a(t - tau)``."""
    time = np.linspace(0.0, 20.0, 2001)
    law = BitRockLaw.named(name)
    measured = law.evaluate(slip_speed(time - tau), slip_acceleration(time - tau))
    corrected = BitRockLaw.named(name, effects=["sensor_lag"]).evaluate(
        slip_speed(time), slip_acceleration(time), {"lag_tau": tau})
    ignored = law.evaluate(slip_speed(time), slip_acceleration(time))
    keep = np.ones(time.size, dtype=bool)
    if mask_switch:
        # Only where the hysteresis switch tanh(beta2 a) is saturated at both instants.
        keep = (np.abs(10.6 * slip_acceleration(time)) > 3) & (
            np.abs(10.6 * slip_acceleration(time - tau)) > 3)
    return (float(np.max(np.abs(corrected - measured)[keep])),
            float(np.max(np.abs(ignored - measured)[keep])))


def test_sensor_lag_first_order_against_an_exactly_delayed_record() -> None:
    # Base law (speed only): the first-order form leaves an O(tau^2) error.
    error_40, ignored_40 = lag_errors("base", 0.04)
    error_20, _ = lag_errors("base", 0.02)
    assert error_40 < 0.1 * ignored_40
    assert error_40 / error_20 == pytest.approx(4.0, rel=0.1)
    # Paper law: where the hysteresis switch is saturated the correction still removes most
    # of the error; at the switch itself (a crossing zero) it cannot, because the shift of the
    # acceleration needs the jerk (documented limit of the effect).
    error, ignored = lag_errors("paper", 0.04, mask_switch=True)
    assert error < 0.3 * ignored
    error_all, ignored_all = lag_errors("paper", 0.04)
    assert error_all > 0.5 * ignored_all


def test_top_drive_is_a_dynamic_effect_without_law_hooks() -> None:
    law = BitRockLaw.named("paper", effects=["top_drive"])
    assert get_effect("top_drive").level == "dynamic"
    assert law.channels == []
    assert law.required_columns == ["top_speed_rad_s"]
    assert law.parameters.names == PAPER_LAW.parameters.names
    assert law.evaluate([3.0], [1.0])[0] == pytest.approx(paper_torque(3.0, 1.0), rel=1e-12)


# --------------------------------------------------------------------------- data constants
def test_data_derived_constants_come_from_guess() -> None:
    frame = pd.DataFrame({
        "time_s": np.linspace(100.0, 700.0, 11),
        "depth_m": np.linspace(2000.0, 2004.0, 11),
        "wob_N": [9e4, 1e5, 1.1e5, 1e5, 1e5, 9.5e4, 1.05e5, 1e5, 1.2e5, 8e4, 1e5],
    })
    drift = get_effect("rock_drift").guess(frame)
    assert (drift["t_ref"], drift["t_scale"]) == (400.0, 300.0)
    depth = get_effect("rock_drift_depth").guess(frame)
    assert depth["d_ref"] == pytest.approx(2002.0)
    assert depth["d_scale"] == pytest.approx(2.0)
    assert get_effect("wob_coupling").guess(frame)["reference_N"] == pytest.approx(1e5)
    for name in ("rock_drift", "rock_drift_depth", "wob_coupling"):
        effect = get_effect(name)
        assert set(effect.fixed) <= set(effect.parameters.names)
    with pytest.raises(DataError, match="wob_N"):
        get_effect("wob_coupling").guess(frame[["time_s"]])


# --------------------------------------------------------------------------- registry
def shipped_effect_names() -> list[str]:
    """Names of the effects the package's own modules register, read from their source.

    Parsed rather than imported so the expectation does not come from the registry under test:
    every class in ``drillid/model/effects/*.py`` decorated with ``@register_effect`` and its
    ``name = "..."`` assignment (a module may ship more than one effect: rock_drift.py does).
    """
    names = []
    for path in sorted(Path(drillid.model.effects.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not isinstance(node, ast.ClassDef):
                continue
            if not any(isinstance(d, ast.Name) and d.id == "register_effect"
                       for d in node.decorator_list):
                continue
            assigned = [stmt.value.value for stmt in node.body
                        if isinstance(stmt, ast.Assign)
                        and any(isinstance(t, ast.Name) and t.id == "name" for t in stmt.targets)
                        and isinstance(stmt.value, ast.Constant)]
            assert len(assigned) == 1, f"{path.name}: {node.name} has no literal `name`"
            names.append(assigned[0])
    return sorted(names)


def test_default_candidates_are_exactly_the_shipped_effects() -> None:
    # An effect left registered by an earlier test would be scored by every later diagnosis;
    # this fails in whatever order it runs if any test leaks one.
    shipped = shipped_effect_names()
    modules = sorted(p.stem for p in Path(drillid.model.effects.__file__).parent.glob("*.py")
                     if not p.stem.startswith("_") and p.stem != "base")
    assert modules == ["hysteresis", "rock_drift", "sensor_lag", "stiction", "top_drive",
                       "viscous", "wob_coupling"]
    # rock_drift.py ships two effects (time and depth variants).
    assert shipped == sorted([*modules, "rock_drift_depth"])
    assert available_effects() == shipped


INNER_TEST = """
from drillid.model.effects import EFFECTS, Effect, register_effect
from drillid.model.effects.base import available_effects


class Leaky(Effect):
    name = "leak_check_effect"
    summary = "test only: registered inside a fixture"


def test_registers(effect_registry):
    register_effect(Leaky)
    assert "leak_check_effect" in EFFECTS
    assert "leak_check_effect" in available_effects()


def test_registers_again(effect_registry):
    # Same name, same class: would also pass if the first registration leaked, so the outer
    # test checks the registry after the whole run.
    register_effect(Leaky)
"""


def test_effect_registry_fixture_restores_the_registry(pytester: pytest.Pytester) -> None:
    before = dict(EFFECTS)
    pytester.makeconftest("from tests.conftest import effect_registry  # noqa: F401\n")
    pytester.makepyfile(test_inner=INNER_TEST)
    result = pytester.runpytest_inprocess("-q", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=2)
    assert EFFECTS == before
    assert "leak_check_effect" not in available_effects()


def test_registry_rejects_bad_definitions(effect_registry) -> None:
    with pytest.raises(ConfigError, match="identifier"):
        @register_effect
        class BadName(Effect):
            name = "not an identifier"
            summary = "x"

    with pytest.raises(ConfigError, match="already registered"):
        @register_effect
        class Duplicate(Effect):
            name = "stiction"
            summary = "a second stiction"

    with pytest.raises(ConfigError, match="summary"):
        @register_effect
        class NoSummary(Effect):
            name = "no_summary_effect"

    with pytest.raises(ConfigError, match="not a subclass"):
        @register_effect
        class NotAnEffect:
            name = "not_an_effect"
            summary = "x"

    with pytest.raises(ConfigError, match="acts_on"):
        @register_effect
        class NowhereEffect(Effect):
            name = "nowhere_effect"
            summary = "x"
            acts_on = "elsewhere"

    with pytest.raises(ConfigError, match="clock_parameters names"):
        @register_effect
        class ClockEffect(Effect):
            name = "clock_effect"
            summary = "x"
            clock_parameters = ("t_ref",)

    assert not {"no_summary_effect", "not_an_effect", "nowhere_effect", "clock_effect"} & set(
        EFFECTS)
    with pytest.raises(ConfigError, match="known effects: .*stiction"):
        get_effect("stikshun")


@pytest.fixture
def example_effect(effect_registry):
    """Load the documented example once per test; ``effect_registry`` unregisters it."""
    return load_effect_file(EXAMPLE)


def test_documented_user_effect_loads_and_works(example_effect) -> None:
    assert example_effect == ["turbulent_drag"]
    law = BitRockLaw.named("paper", effects=["turbulent_drag"])
    assert law.parameters.names[-1] == "turbulent_drag_coefficient"
    value = law.evaluate([4.0], [1.0], {"turbulent_drag_coefficient": 3.0})[0]
    assert value == pytest.approx(paper_torque(4.0, 1.0) + 3.0 * 16.0, rel=1e-12)


def test_broken_effect_files_give_clear_errors(tmp_path: Path, effect_registry) -> None:
    broken = tmp_path / "broken_effect.py"
    broken.write_text("from drillid.model.effects import Effect\nclass Oops(Effect:\n")
    with pytest.raises(ConfigError, match="failed to import"):
        load_effect_file(broken)
    empty = tmp_path / "no_effect.py"
    empty.write_text("x = 1\n")
    with pytest.raises(ConfigError, match="registered no effect"):
        load_effect_file(empty)
    with pytest.raises(ConfigError, match="not found"):
        load_effect_file(tmp_path / "missing.py")


# --------------------------------------------------------------------------- simulator
NEUTRAL = {
    "stiction_gain": 0.0, "viscous_coefficient": 0.0, "rock_drift_k": 0.0,
    "rock_drift_depth_k": 0.0, "wob_exponent": 0.0, "lag_tau": 0.0,
}
ACTIVE = {
    "stiction_gain": 3000.0, "stiction_speed": 1.0, "viscous_coefficient": 50.0,
    "rock_drift_k": 0.05, "rock_drift_t_ref": 10.0, "rock_drift_t_scale": 10.0,
    "rock_drift_depth_k": 0.05, "rock_drift_depth_d_ref": 5200.0,
    "rock_drift_depth_d_scale": 0.1, "wob_exponent": 1.0, "wob_reference_N": 1e5,
    "lag_tau": 0.02,
}


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml(ROOT / "calibration" / "field_string.toml")


def test_every_law_level_effect_compiles_into_the_simulator(string) -> None:
    law = BitRockLaw.named("paper", effects=LAW_LEVEL)
    assert law.channels == ["depth_m", "wob_N"]
    duration = 20.0
    n = int(duration / 0.02) + 1
    t = np.arange(n) * 0.02
    channels = {"depth_m": 5200.0 + 0.004 * t, "wob_N": 1e5 * (1 + 0.05 * np.sin(0.3 * t))}
    full = Simulator(string, law).run(12.6, duration, NEUTRAL, channels=channels)
    plain = Simulator(string, PAPER_LAW).run(12.6, duration)
    # Every effect at its neutral value: the same trajectory as the paper's law.
    np.testing.assert_allclose(full.bit_speed, plain.bit_speed, rtol=0, atol=1e-8)
    np.testing.assert_allclose(full.torque_on_bit, plain.torque_on_bit, rtol=1e-10)
    active = Simulator(string, law).run(12.6, duration, ACTIVE, channels=channels)
    assert np.all(np.isfinite(active.data))
    # The effects change the torque: compare with the law evaluated on the run's own samples.
    expected = law.evaluate(active.bit_speed, active.bit_acceleration, ACTIVE,
                            time=active.time,
                            channels={k: np.interp(active.time, t, v)
                                      for k, v in channels.items()})
    np.testing.assert_allclose(active.torque_on_bit, expected, rtol=1e-6)
    assert np.max(np.abs(active.torque_on_bit - plain.torque_on_bit)) > 500.0


def test_switch_widths_are_declared_and_checked(effect_registry) -> None:
    """The widths the integrator's reach is made of: the Coulomb tanh's 1/b1 and the
    hysteresis' 1/beta2 at the paper's values; an effect naming another quantity is refused
    with the two it may name."""
    import casadi as ca

    law = BitRockLaw.named("paper")
    w, a, t, channels, p = law.symbols()
    speed, acceleration = law.switch_widths(w, a, t, channels, p)
    widths = ca.Function("widths", [w, a, t, channels, p], [speed, acceleration])
    values = law.vector()
    out = [float(v) for v in widths(1.0, 0.0, 0.0, np.zeros(0), values)]
    named = dict(zip(law.parameters.names, values, strict=True))
    assert out == pytest.approx([1.0 / named["b1"], 1.0 / named["beta2"]])

    @register_effect
    class Jerky(Effect):
        name = "test_jerky"
        summary = "test only: declares a width in jerk"

        def switch_widths(self, inputs, p):
            return {"jerk": 1.0}

    jerky = law.with_effects("test_jerky")
    w, a, t, channels, p = jerky.symbols()
    with pytest.raises(ConfigError, match="test_jerky declares switch widths in jerk; use speed"):
        jerky.switch_widths(w, a, t, channels, p)
