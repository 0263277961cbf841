"""The compiled driver against its Python transcription, on a normal run and on failures.

The library runs one integrator loop, ``driver.c``. ``reference_loop.py`` transcribes it in
Python over the same CasADi kernels; both are run through ``Simulator.run`` (the transcription
in place of the driver call), so trajectories, statistics, the exception and the step it names
are compared as a user sees them.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from drillid.errors import CompileError, IntegratorBlowUpError
from drillid.model.effects.base import Effect, parameter
from drillid.model.gaussian import GaussianProcess
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.parameters import ParameterSet
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, PAPER_RECONSTRUCTED, resource_path
from drillid.simulate.runner import Simulator
from tests.simulate import reference_loop

PAPER = dict(b0=-3478.0, b1=938.0, b2=2.56, b3=0.38, b4=0.78, b5=1.1, beta1=0.14, beta2=10.6)
STICKING = dict(PAPER, b3=1.0, b5=1.5)  # sticks (test case only; see test_integrator.py)
SOURCE = "test case only"


class Runaway(Effect):
    """A driving torque that grows in time: the bit speeds up without bound."""

    name = "test_runaway"
    summary = "test only: a driving torque growing in time"
    parameters = ParameterSet.of(
        [parameter("rate", "N m/s", 2.0e5, 0.0, 1.0e9, SOURCE, "growth of the driving torque")])

    def extra_torque(self, inputs, p):
        return -p["rate"] * inputs.time


class Singular(Effect):
    """A torque with no real value after ``t_end``: sqrt(t_end - t) is NaN there."""

    name = "test_singular"
    summary = "test only: a torque term without a value after t_end"
    parameters = ParameterSet.of(
        [parameter("t_end", "s", 1.0025, -10.0, 1.0e3, SOURCE, "time after which it is NaN")])

    def extra_torque(self, inputs, p):
        return 10.0 * ca.sqrt(p["t_end"] - inputs.time)


class Revolution(Effect):
    """A torque modulated once per bit revolution: the law reads the bit's angle, which the
    run integrates from its own bit speed (drillid.channels.STATE_CHANNELS)."""

    name = "test_revolution"
    summary = "test only: a torque modulated once per bit revolution"
    requires = ("bit_angle_rad",)
    parameters = ParameterSet.of(
        [parameter("depth", "1", 0.05, -0.5, 0.5, SOURCE, "relative modulation")])

    def torque_scale(self, inputs, p):
        return 1.0 + p["depth"] * ca.sin(inputs.channels["bit_angle_rad"])


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml(resource_path(FIELD_STRING))


def both(simulator: Simulator, run, monkeypatch: pytest.MonkeyPatch):
    """``run(simulator)`` through the driver, then through the Python transcription."""
    outcomes = []
    for transcription in (False, True):
        if transcription:
            monkeypatch.setattr(simulator, "_integrate",
                                lambda plan: reference_loop.integrate(simulator.kernels, plan))
        try:
            outcomes.append(run(simulator))
        except IntegratorBlowUpError as error:
            outcomes.append(error)
    monkeypatch.undo()
    return outcomes


def test_a_sticking_run_agrees_step_for_step(string, monkeypatch):
    simulator = Simulator(string, BitRockLaw.named("paper"))
    compiled, transcribed = both(simulator, lambda s: s.run(6.0, 40.0, STICKING), monkeypatch)
    assert compiled.metrics(steady_from=0.0).speed_min < 0.01  # the bit sticks: kinks met
    np.testing.assert_allclose(compiled.data, transcribed.data, rtol=1e-9, atol=1e-9)
    for key in ("residual_evaluations", "max_evaluations_in_step", "failed_steps", "steps"):
        assert compiled.stats[key] == transcribed.stats[key], key


def test_a_speed_blow_up_is_reported_at_the_same_step(string, monkeypatch):
    law = BitRockLaw.named("paper", [Runaway()])
    simulator = Simulator(string, law)
    compiled, transcribed = both(simulator, lambda s: s.run(12.6, 60.0), monkeypatch)
    assert isinstance(compiled, IntegratorBlowUpError)
    assert str(compiled) == str(transcribed)
    step = int(str(compiled).split("(step ")[1].split(")")[0])
    # The bit cannot exceed 50 Omega + 100 rad/s before the driving torque has grown past the
    # string's strongest restoring torque: well after the start, well before the end.
    assert 100 < step < 60.0 / simulator.dt
    assert "blew up" in str(compiled) and "dt = 0.005 s" in str(compiled)


@pytest.mark.parametrize(("t_end", "initial"), [(1.0025, False), (-1.0, True)])
def test_a_non_finite_residual_is_reported_at_the_step_it_appears(string, monkeypatch, t_end,
                                                                  initial):
    """sqrt(t_end - t) has no value once t > t_end: the first step past it, n > t_end / dt,
    or the initial state (step 0) when t_end is negative."""
    law = BitRockLaw.named("paper", [Singular()])
    simulator = Simulator(string, law)
    values = {"test_singular_t_end": t_end}
    compiled, transcribed = both(simulator, lambda s: s.run(12.6, 5.0, values), monkeypatch)
    assert isinstance(compiled, IntegratorBlowUpError)
    assert str(compiled) == str(transcribed)
    expected = 0 if initial else math.floor(t_end / simulator.dt) + 1
    assert f"(step {expected}" in str(compiled)
    assert ("the initial state" in str(compiled)) == initial
    assert "non-finite torque" in str(compiled) and "check the law parameters" in str(compiled)


def test_without_a_compiler_the_error_names_the_fix(string, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(CompileError, match="no C compiler found") as caught:
        Simulator(string, BitRockLaw.named("paper")).run(12.6, 2.0)
    assert "install" in str(caught.value).lower() and "CC" in str(caught.value)


@pytest.fixture(scope="module")
def jump_law():
    """The reconstructed law: b4 = 0.08 makes its torque jump off zero speed (w^0.08 is 0.11 at
    1e-12 rad/s), so the bit sticks at a discontinuity of the residual, not on a steep slope."""
    parameters = ModelParameters.read(resource_path(PAPER_RECONSTRUCTED))
    assert parameters.values["b4"] < 0.1
    return parameters.law, parameters.values


def test_a_law_that_jumps_at_zero_speed_converges_in_few_evaluations(string, jump_law):
    """At 20 ms this run stopped with "did not converge within max_iter = 80" (a unit-slope
    crawl where dR/dT = 0.12), and steps of stick took some 55 bisections (64 at most)."""
    law, values = jump_law
    result = Simulator(string, law, dt=0.02).run(12.6, 600.0, values)
    assert result.stats["failed_steps"] == 0
    assert result.metrics().speed_min < 1e-9  # the bit sticks at the jump
    assert result.stats["max_evaluations_in_step"] <= 25
    assert result.stats["evaluations_per_step"] <= 4.0


def test_the_torque_while_stuck_at_a_jump_is_the_smooth_reaction(string, jump_law):
    """While stuck, the bit's torque is the string's reaction, which changes on the scale of
    the string's modes: from one 5-ms step to the next by far less than the law's jump at zero
    speed (some 3700 N m). The law's own value at w = 0 (zero) or the alternation of the
    nodal torques (+-470 N m) would show as jumps of that size."""
    law, values = jump_law
    simulator = Simulator(string, law, dt=0.005)
    simulator.output_dt = simulator.dt  # one row per step
    result = simulator.run(12.6, 120.0, values)
    steady = result.time > 40.0
    stuck = steady & (np.abs(result.bit_speed) < 1e-12)
    # Samples inside stick phases (both neighbours stuck), the phase edges excluded.
    inner = stuck[1:-1] & stuck[:-2] & stuck[2:]
    assert inner.sum() > 100
    torque = result.torque_on_bit
    changes = np.abs(np.diff(torque))
    inside = inner & np.r_[inner[1:], False]
    assert changes[1:-1][inside[:-1]].max() < 300.0
    assert torque[1:-1][inner].min() > 1000.0  # a reaction holding the bit, never the law's 0


def test_a_run_stuck_at_a_jump_agrees_step_for_step(string, jump_law, monkeypatch):
    """The stick probes, the geometric bisection and the recorded mean torque of driver.c
    against the transcription."""
    law, values = jump_law
    simulator = Simulator(string, law, dt=0.01)
    compiled, transcribed = both(simulator, lambda s: s.run(12.6, 12.0, values), monkeypatch)
    assert np.abs(compiled.bit_speed).min() < 1e-12
    np.testing.assert_allclose(compiled.data, transcribed.data, rtol=1e-9, atol=1e-6)
    for key in ("residual_evaluations", "max_evaluations_in_step", "failed_steps", "steps"):
        assert compiled.stats[key] == transcribed.stats[key], key


def _accepted_residuals(simulator: Simulator, run, monkeypatch: pytest.MonkeyPatch
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Run through the transcription; for every step the residual at the torque it returned,
    in units of the tolerance, and the evaluations the step took."""
    ratios, evaluations = [], []
    solve = reference_loop.solve_torque

    def checked(kernels, torque, w_star, a_star, z, params, constants, rtol, max_iter):
        found = solve(kernels, torque, w_star, a_star, z, params, constants, rtol, max_iter)
        if found[6] == 1:  # a root (not a bracket at a jump of R)
            value = float(kernels.residual(found[0], w_star, a_star, z, params, constants)[0])
            ratios.append(abs(value) / (rtol * (1.0 + abs(found[0]))))
            evaluations.append(found[5])
        return found

    monkeypatch.setattr(reference_loop, "solve_torque", checked)
    monkeypatch.setattr(simulator, "_integrate",
                        lambda plan: reference_loop.integrate(simulator.kernels, plan))
    run(simulator)
    monkeypatch.undo()
    return np.asarray(ratios), np.asarray(evaluations)


@pytest.mark.parametrize("case", ["printed law from rest, with eta", "sticking law"])
def test_a_step_accepted_without_evaluating_meets_the_tolerance(string, monkeypatch, case):
    """The driver accepts the root of the quadratic Taylor model unevaluated when the cubic term
    is far below the tolerance and the step stays within the kernel's reach (half the distance
    to zero speed and half of each switch's width). Evaluated afterwards, every such root meets
    |R| <= tol: through the start from rest, where the bit speed crosses the law's kink at
    zero, through the hysteresis switch (without the reach, steps from a saturated side across
    it missed the tolerance by up to 5e10 times), and through stick phases."""
    simulator = Simulator(string, BitRockLaw.named("paper"), dt=0.02)
    if case == "sticking law":
        ratios, evaluations = _accepted_residuals(
            simulator, lambda s: s.run(6.0, 40.0, STICKING), monkeypatch)
    else:
        psd = ModelParameters.read(resource_path(PAPER_PARAMETERS)).psd
        eta = GaussianProcess(psd, dt=0.02, duration=40.0).sample(3)
        ratios, evaluations = _accepted_residuals(
            simulator, lambda s: s.run(12.6, 40.0, PAPER, eta=eta), monkeypatch)
    assert ratios.size > 1500
    assert np.mean(evaluations == 1) > 0.3  # the acceptance is exercised, not bypassed
    assert ratios.max() <= 1.0


def test_a_law_of_the_bit_angle_agrees_step_for_step(string, monkeypatch):
    # The angle is the driver's own state, extrapolated into each step and advanced by the
    # Hermite rule: the transcription must do the same, step for step.
    simulator = Simulator(string, BitRockLaw.named("paper", [Revolution()]))
    compiled, transcribed = both(simulator, lambda s: s.run(12.6, 40.0), monkeypatch)
    np.testing.assert_allclose(compiled.data, transcribed.data, rtol=1e-9, atol=1e-9)


def test_the_law_sees_the_angle_the_bit_turned(string):
    from drillid.channels import bit_angle

    law = BitRockLaw.named("paper", [Revolution()])
    result = Simulator(string, law, output_dt=0.005).run(12.6, 60.0)
    time, speed = result.time, result.bit_speed
    plain = BitRockLaw.named("paper").evaluate(speed, result.column("bit_acceleration_rad_s2"))
    modulation = result.column("torque_on_bit_Nm") / plain - 1.0
    # The angle integrated from the recorded speed (trapezoid on the 5-ms output grid) is the
    # one the law saw: over 60 s (some 750 rad) the modulation is 0.05 sin(angle) to 1e-4.
    expected = 0.05 * np.sin(bit_angle(time, speed))
    assert np.max(np.abs(modulation - expected)) < 1e-4
