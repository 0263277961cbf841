"""Named initial states and bistability, against the theory of a one-degree-of-freedom string.

The string is one torsional element (clamped top, the bit's inertia lumped at its end) with one
mode: ``J y'' + c y' + k y = -tob(Omega + y')`` in the frame turning with the top, ``y`` the
bit's twist. The law is the paper's Eq. (11) with ``beta1 = 0`` and a small exponent ``b4``: a
creep branch below about 0.5 rad/s, then a Stribeck-like fall of the torque with the speed.

The expected bistable range is derived here, with numpy and scipy only, from the string's
section data (not from drillid's modal reduction):

* steady rotation is linearly stable where the law's slope ``dtob/dw > -c`` (the damping):
  the lower end is the speed ``Omega_H`` with ``dtob/dw(Omega_H) = -c``;
* the stick-slip cycle exists while the slip that starts at the break-away torque (the top of
  the creep branch) returns to the creep branch: the upper end ``Omega_c`` is the largest speed
  at which it does (the analytic stick-slip cycle, by shooting on the slip phase).
"""

from __future__ import annotations

import functools
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.errors import ConfigError, SweepError
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.string import Section, StringDescription
from drillid.simulate.runner import Simulator
from drillid.simulate.start import KICK_FRACTION, SPIN_UP_S, STARTS, get_start
from drillid.simulate.stochastic import StochasticSimulator

ROOT = Path(__file__).resolve().parents[2]

PIPE = {"name": "pipe", "length_m": 1000.0, "inner_radius_m": 0.0595, "outer_radius_m": 0.070,
        "youngs_modulus_Pa": 220e9, "poisson_ratio": 0.29, "density_kg_m3": 7800.0}
BIT_INERTIA = 400.0
ZETA = 0.036
#: Eq. (11) with beta1 = 0: T0 = 2500 N m sliding level, a static peak of about 7100 N m.
LAW_VALUES = {"b0": -2500.0, "b1": 938.0, "b2": 2.0, "b3": 0.1, "b4": 0.05, "b5": 1.05,
              "beta1": 0.0, "beta2": 10.6}


# ---------------------------------------------------------------- theory (numpy, scipy)
def tob(w: np.ndarray | float) -> np.ndarray:
    """Eq. (11), torque on bit [N m], beta1 = 0 (zero speed term for w <= 0)."""
    v = LAW_VALUES
    w = np.asarray(w, dtype=float)
    positive = np.maximum(w, 1e-300)
    term = np.where(w > 0, v["b2"] * positive ** v["b4"] / (1 + v["b3"] * positive ** v["b5"]),
                    0.0)
    return -v["b0"] * (np.tanh(v["b1"] * w) + term)


def oscillator() -> tuple[float, float, float]:
    """(J, k, c) of the one-element string: consistent mass rho Jp h / 3 at the bit plus the
    bit's inertia, stiffness G Jp / h, modal damping 2 zeta sqrt(k J)."""
    shear = PIPE["youngs_modulus_Pa"] / (2 * (1 + PIPE["poisson_ratio"]))
    polar = math.pi / 2 * (PIPE["outer_radius_m"] ** 4 - PIPE["inner_radius_m"] ** 4)
    stiffness = shear * polar / PIPE["length_m"]
    inertia = PIPE["density_kg_m3"] * polar * PIPE["length_m"] / 3 + BIT_INERTIA
    return inertia, stiffness, 2 * ZETA * math.sqrt(stiffness * inertia)


def slope(w: float, h: float = 1e-6) -> float:
    return float((tob(w + h) - tob(w - h)) / (2 * h))


def hopf_speed() -> float:
    """The speed above which steady rotation is linearly stable: dtob/dw = -c."""
    _, _, damping = oscillator()
    steepest = scipy.optimize.minimize_scalar(slope, bounds=(0.6, 20.0), method="bounded").x
    return float(scipy.optimize.brentq(lambda w: slope(w) + damping, steepest, 200.0))


def slip_returns(omega: float) -> bool:
    """Whether the slip from the break-away point returns to the creep branch (a stick-slip
    cycle exists at ``omega``)."""
    inertia, stiffness, damping = oscillator()
    peak = scipy.optimize.minimize_scalar(lambda w: -tob(w), bounds=(1e-4, 5.0),
                                          method="bounded").x
    breakaway = float(tob(peak))
    # Quasi-static at the top of the creep branch: 0 = -c (w_p - Omega) - k y - T_max.
    twist = (damping * (omega - peak) - breakaway) / stiffness

    def rhs(_t: float, x: np.ndarray) -> list[float]:
        y, w = x
        return [w - omega, (-damping * (w - omega) - stiffness * y - float(tob(w))) / inertia]

    def back_on_creep(_t: float, x: np.ndarray) -> float:
        return x[1] - peak

    def lowest_speed(t: float, x: np.ndarray) -> float:
        return rhs(t, x)[1]

    # The slip ends at the first minimum of the bit's speed: on the creep branch (a cycle), or
    # above it, on its way to steady rotation.
    back_on_creep.terminal, back_on_creep.direction = True, -1
    lowest_speed.terminal, lowest_speed.direction = True, 1
    # Wound 1e-3 rad past the balance (1.5 N m, 0.02 % of the peak) so that the slip begins.
    solution = scipy.integrate.solve_ivp(rhs, (0.0, 300.0), [twist - 1e-3, peak + 1e-6],
                                         events=(back_on_creep, lowest_speed), rtol=1e-9,
                                         atol=1e-9, max_step=0.05)
    return solution.t_events[0].size > 0


@functools.cache
def cycle_limit(low: float, high: float) -> float:
    """The largest speed with a stick-slip cycle, by bisection on :func:`slip_returns`."""
    assert slip_returns(low) and not slip_returns(high)
    while high - low > 0.01:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if slip_returns(middle) else (low, middle)
    return 0.5 * (low + high)


# ---------------------------------------------------------------- the model under test
def one_dof_string() -> StringDescription:
    return StringDescription(sections=(Section(**PIPE),), elements=1, modes=1,
                             damping_ratios=(ZETA,), bit_inertia_kg_m2=BIT_INERTIA,
                             name="one-DOF Stribeck string")


@pytest.fixture(scope="module")
def stochastic() -> StochasticSimulator:
    return StochasticSimulator(one_dof_string(), BitRockLaw.named("paper"), LAW_VALUES)


def test_theory_sanity():
    """The oracle itself: the string's modal data agree with drillid's reduction only as a
    cross-check (the expected range below is computed from the section data alone)."""
    inertia, stiffness, damping = oscillator()
    reduced = one_dof_string().reduced
    phi = float(reduced.bit_shape[0])
    assert 1 / phi**2 == pytest.approx(inertia, rel=1e-9)
    assert reduced.omega_rad_s[0] ** 2 / phi**2 == pytest.approx(stiffness, rel=1e-9)
    assert 2 * ZETA * reduced.omega_rad_s[0] / phi**2 == pytest.approx(damping, rel=1e-9)
    # The law falls with the speed (Stribeck-like) from its creep peak on.
    assert slope(5.0) < slope(20.0) < 0


def test_start_names_are_validated():
    assert set(STARTS) == {"rest", "spin-up", "steady", "kicked"}
    with pytest.raises(ConfigError, match="unknown start 'bogus'.*rest, spin-up, steady"):
        get_start("bogus")
    with pytest.raises(SweepError, match="unknown start"):
        from drillid.sweep.plan import SweepConfig

        model = ModelParameters.paper()
        SweepConfig.from_parameters(model, one_dof_string(), [20.0], 1, dt=None, start="no")
    result = CliRunner().invoke(cli, ["simulate", "--omega", "20", "--start", "bogus"])
    assert result.exit_code == 2 and "'bogus' is not one of" in result.output


def test_each_start_sets_the_state_it_names():
    simulator = Simulator(one_dof_string(), BitRockLaw.named("paper"))
    omega = 25.0
    rest = simulator.run(omega, 20.0, LAW_VALUES, start="rest")
    assert rest.start == "rest" and rest.bit_speed[0] == pytest.approx(0.0, abs=1e-12)
    # Steady rotation is an equilibrium: the bit stays at Omega to round-off.
    steady = simulator.run(omega, 20.0, LAW_VALUES, start="steady")
    assert np.max(np.abs(steady.bit_speed - omega)) < 1e-6
    kicked = simulator.run(omega, 20.0, LAW_VALUES, start="kicked")
    assert kicked.bit_speed[0] == pytest.approx((1 - KICK_FRACTION) * omega, rel=1e-9)
    spin = simulator.run(omega, 2 * SPIN_UP_S, LAW_VALUES, start="spin-up")
    assert spin.omega == omega and spin.top_speed[0] == pytest.approx(0.0, abs=1e-12)
    half = np.argmin(np.abs(spin.time - SPIN_UP_S / 2))
    assert spin.top_speed[half] == pytest.approx(omega / 2, rel=1e-6)
    assert spin.top_speed[-1] == pytest.approx(omega)


def test_steady_start_needs_the_clamped_top():
    string = one_dof_string().with_top_drive("pi")
    simulator = Simulator(string, BitRockLaw.named("paper"))
    with pytest.raises(ConfigError, match="clamped top"):
        simulator.run(25.0, 10.0, LAW_VALUES, start="steady")
    from drillid.design.sampler import CommonRandomSampler
    from drillid.errors import DesignError
    from drillid.sweep.plan import SweepConfig

    model = ModelParameters.paper()
    with pytest.raises(SweepError, match="clamped top"):
        SweepConfig.from_parameters(model, string, [20.0], 1, dt=None, start="kicked")
    with pytest.raises(DesignError, match="clamped top"):
        CommonRandomSampler(model, string, start="steady")
    # From rest and spinning up the drive is fine.
    assert simulator.run(25.0, 10.0, LAW_VALUES, start="spin-up").start == "spin-up"


def test_bistable_range_matches_the_theory(stochastic):
    """Detected bistable speeds (rest and a kicked steady rotation end in different regimes)
    span the theory's range [Omega_H, Omega_c]; outside it both runs agree."""
    started = time.perf_counter()
    omega_h = hopf_speed()
    omega_c = cycle_limit(omega_h, 40.0)
    assert 5.0 < omega_c - omega_h  # a wide bistable range: the test can tell the two ends

    def bistable(omega: float) -> bool:
        return stochastic.bistability(omega, 2000.0, 0.5).bistable

    def edge(inside: float, outside: float) -> float:
        """Bisect the border between a bistable and a not bistable speed to 0.05 rad/s."""
        while abs(outside - inside) > 0.05:
            middle = 0.5 * (inside + outside)
            inside, outside = (middle, outside) if bistable(middle) else (inside, middle)
        return 0.5 * (inside + outside)

    middle = 0.5 * (omega_h + omega_c)
    assert bistable(middle)
    assert not bistable(omega_h - 1.5) and not bistable(omega_c + 1.0)
    low, high = edge(middle, omega_h - 1.5), edge(middle, omega_c + 1.0)
    # Lower end: near Omega_H the kick grows or decays slowly (measured 0.13 rad/s below it);
    # upper end: the stick-slip cycle's existence, within the creep-branch approximation of
    # the theory (measured 0.12 rad/s above it). 0.3 rad/s is 3.5 % of the range's width.
    assert abs(low - omega_h) <= 0.3, (low, omega_h)
    assert abs(high - omega_c) <= 0.3, (high, omega_c)
    print(f"theory [{omega_h:.3f}, {omega_c:.3f}], detected [{low:.3f}, {high:.3f}] rad/s "
          f"in {time.perf_counter() - started:.1f} s")


EXAMPLE_STRING = ROOT / "docs" / "examples" / "one_dof_string.toml"
EXAMPLE_LAW = ROOT / "docs" / "examples" / "stribeck_law.toml"


def _write_case(folder: Path) -> tuple[Path, Path]:
    """The one-DOF string and the Stribeck law as the files a user would give (copies of the
    examples in docs/examples, checked against this test's constants below)."""
    string_path, params_path = folder / "one_dof.toml", folder / "stribeck.toml"
    string_path.write_text(EXAMPLE_STRING.read_text())
    params_path.write_text(EXAMPLE_LAW.read_text())
    return string_path, params_path


def test_the_documented_example_is_this_tests_case():
    """docs/stochastic.md quotes commands on docs/examples: they describe the string and law
    the theory here is derived for (read with tomllib, not through drillid)."""
    import tomllib

    string = tomllib.loads(EXAMPLE_STRING.read_text())
    section = {key: value for key, value in string["sections"][0].items() if key != "elements"}
    assert section == PIPE and len(string["sections"]) == 1
    assert string["mesh"]["elements"] == 1 and string["modes"]["count"] == 1
    assert string["modes"]["damping_ratios"] == [ZETA]
    assert string["bit"]["inertia_kg_m2"] == BIT_INERTIA
    law = tomllib.loads(EXAMPLE_LAW.read_text())["law"]
    assert law["effects"] == ["hysteresis"]
    assert {name: entry["value"] for name, entry in law["parameters"].items()} == LAW_VALUES


@pytest.mark.slow
def test_robust_speed_does_not_call_a_bistable_speed_safe(tmp_path):
    """On the one-DOF Stribeck string the stochastic runs from rest escape the cycle near its
    end: without the check a speed inside the bistable range was called safe. Now every safe
    speed lies above the theory's Omega_c; with --start steady the bistable speeds are
    accepted and the answer falls to the stability limit Omega_H."""
    string_path, params_path = _write_case(tmp_path)
    omega_h = hopf_speed()
    omega_c = cycle_limit(omega_h, 40.0)
    common = ["robust-speed", "--string", str(string_path), "--params", str(params_path),
              "--risk", "0.2", "--max-samples", "40", "--workers", "1", "--duration", "1000",
              "--resolution", "0.25"]
    result = CliRunner().invoke(cli, [*common, "--omega", "26:31:1", "--json",
                                      str(tmp_path / "rest.json")])
    assert result.exit_code == 0, result.output
    answer = json.loads((tmp_path / "rest.json").read_text())
    assert answer["start"] == "rest" and answer["bistable_speeds"]
    assert "bistable at" in result.output and "not called safe" in result.output
    assert answer["omega_star"] >= omega_c - 0.3, (answer["omega_star"], omega_c)
    assert all(d["state"] != "safe" for d in answer["decisions"] if d["omega"] < omega_c - 0.3)
    steady = CliRunner().invoke(cli, [*common, "--omega", f"{omega_h - 2:.2f}:26:1", "--start",
                                      "steady", "--json", str(tmp_path / "steady.json")])
    assert steady.exit_code == 0, steady.output
    accepted = json.loads((tmp_path / "steady.json").read_text())
    assert accepted["bistable_allowed"] and accepted["bistable_speeds"]
    assert abs(accepted["omega_star"] - omega_h) <= 1.0, (accepted["omega_star"], omega_h)
    # The deterministic runs standing for steady rotation are kicked: from an exact
    # equilibrium nothing would move the bit, and gamma would be 0 below Omega_H too.
    assert accepted["deterministic_start"] == "kicked"
    falls = accepted["deterministic"]["falls_below_at"]
    assert abs(falls - omega_h) <= 1.0, (falls, omega_h)


def test_robust_speed_reads_the_parameter_files_string_table(tmp_path):
    """simulate and sweep apply a calibrated file's [string] damping; robust-speed did not,
    so the same files gave another string there."""
    from drillid.cli.robust_speed import _sampler

    string_path, params_path = _write_case(tmp_path)
    text = params_path.read_text() + "\n[string]\ndamping_ratios = [0.07]\n"
    params_path.write_text(text)
    sampler, executor = _sampler(params_path, string_path, 100.0, 0, 1, None)
    executor.close()
    assert sampler.string.damping_ratios == (0.07,)


def test_a_sweep_from_another_start_has_its_own_hash():
    """Runs from rest keep the configuration hash they had before starts were named; another
    start is part of the identity (its own results folder) and reaches the workers."""
    from drillid.sweep.plan import SweepConfig

    model = ModelParameters.paper()
    rest = SweepConfig.from_parameters(model, one_dof_string(), [20.0], 1, dt=None)
    steady = SweepConfig.from_parameters(model, one_dof_string(), [20.0], 1, dt=None,
                                         start="steady")
    assert "start" not in rest.identity() and steady.identity()["start"] == "steady"
    assert rest.config_hash() != steady.config_hash()
    assert steady.simulation_spec().build().start == "steady"
