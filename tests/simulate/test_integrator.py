"""The compiled integrator against analytic solutions, converged references and itself.

The driver against its Python transcription and on failures: test_driver.py; the step limit:
test_step_limit.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

ROOT = Path(__file__).resolve().parents[2]
PAPER = dict(b0=-3478.0, b1=938.0, b2=2.56, b3=0.38, b4=0.78, b5=1.1, beta1=0.14, beta2=10.6)
# A law of the paper's family whose stronger velocity weakening makes the bit really stick
# (test case only: the printed parameters never stick, see docs/validation.md).
STICKING = dict(PAPER, b3=1.0, b5=1.5)


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml(ROOT / "calibration" / "field_string.toml")


@pytest.fixture(scope="module")
def law() -> BitRockLaw:
    return BitRockLaw.named("paper")


def reference_tob(w, a, p):
    positive = np.clip(w, 0.0, None)
    speed_term = p["b2"] * positive ** p["b4"] / (1 + p["b3"] * positive ** p["b5"])
    factor = 1 + p["beta1"] * np.tanh(p["beta2"] * a)
    return -p["b0"] * (np.tanh(p["b1"] * w) + speed_term * factor)


@pytest.mark.parametrize(("scheme", "dt", "tolerance"),
                         [("exponential", 0.005, 5e-5), ("exponential", 0.0025, 1.5e-5),
                          ("paper", 0.512e-3, 2e-3)])
def test_linear_bit_damper_matches_the_matrix_exponential(string, scheme, dt, tolerance):
    """With b3 = 0 and b4 = 1 the law is a saturated Coulomb term plus a linear damper,
    tob = -b0 (1 + b2 w) for w > 0.01 rad/s, so the reduced model is linear and its exact
    solution is an equilibrium plus exp(A t) times the initial deviation."""
    law = BitRockLaw.named("base")
    values = dict(b0=-10.0, b1=938.0, b2=100.0, b3=0.0, b4=1.0, b5=1.0)
    coulomb, damper = 10.0, 1000.0
    omega, duration = 10.0, 20.0
    model = string.reduced
    m, phi = model.modes, model.bit_shape
    start = np.zeros(2 * m)  # the string turning rigidly with the top drive: bit at omega
    result = Simulator(string, law, scheme=scheme, dt=dt).run(omega, duration, values,
                                                              state=start)
    assert result.bit_speed.min() > 0.05  # stays in the linear range
    system = np.zeros((2 * m, 2 * m))
    system[:m, m:] = np.eye(m)
    system[m:, :m] = -np.diag(model.omega_rad_s**2)
    system[m:, m:] = -np.diag(2 * model.damping * model.omega_rad_s) - damper * np.outer(phi, phi)
    forcing = np.concatenate([np.zeros(m), -(coulomb + damper * omega) * phi])
    equilibrium = -np.linalg.solve(system, forcing)
    times = result.time[::25]
    exact = np.array([omega + phi @ (equilibrium + scipy.linalg.expm(system * t)
                                     @ (start - equilibrium))[m:] for t in times])
    error = np.max(np.abs(result.bit_speed[::25] - exact)) / omega
    assert error < tolerance


def test_self_convergence_in_dt(string, law):
    duration = 400.0
    reference = Simulator(string, law, scheme="exponential", dt=0.5e-3).run(12.6, duration)
    coarse = Simulator(string, law, scheme="exponential", dt=0.02).run(12.6, duration)
    default = Simulator(string, law, scheme="exponential").run(12.6, duration)
    paper = Simulator(string, law, scheme="paper").run(12.6, duration)
    ref = reference.metrics()
    for result, tolerance in ((default, 1e-4), (coarse, 5e-4), (paper, 5e-4)):
        m = result.metrics()
        assert m.gamma == pytest.approx(ref.gamma, rel=tolerance)
        assert m.period_s == pytest.approx(ref.period_s, rel=tolerance)
    # The errors shrink with the step.
    assert abs(default.metrics().gamma - ref.gamma) < abs(coarse.metrics().gamma - ref.gamma)


def test_self_convergence_in_modes(string, law):
    gammas = {m: Simulator(string.with_options(modes=m), law).run(12.6, 300.0).metrics().gamma
              for m in (10, 20, 40)}
    assert gammas[20] == pytest.approx(gammas[40], rel=1e-3)
    assert gammas[10] == pytest.approx(gammas[40], rel=3e-3)


@pytest.mark.parametrize("scheme", ["exponential", "paper"])
def test_torque_satisfies_the_implicit_law_at_every_step(string, law, scheme):
    simulator = Simulator(string, law, scheme=scheme)
    simulator.output_dt = simulator.dt  # one output row per step: no interpolation
    rng = np.random.default_rng(4)
    eta = 0.05 * np.sin(np.arange(3001) * 0.02 * 2.0) + 0.01 * rng.standard_normal(3001)
    result = simulator.run(12.6, 30.0, STICKING, eta=eta)
    assert result.stats["failed_steps"] == 0
    expected = reference_tob(result.bit_speed, result.bit_acceleration, STICKING) * (1 + result.eta)
    np.testing.assert_allclose(result.torque_on_bit, expected, rtol=1e-9, atol=1e-6)


def high_frequency_fraction(torque: np.ndarray, dt: float, above_hz: float = 10.0) -> float:
    frequencies, psd = scipy.signal.welch(torque - torque.mean(), fs=1 / dt, nperseg=8192)
    return float(psd[frequencies > above_hz].sum() / psd.sum())


def test_no_step_to_step_chatter(string, law):
    """Torque content above 10 Hz stays below 1e-4 of its variance with the loop solved in
    the step, while the previous-step acceleration makes it chatter (so the test can fail)."""
    fractions = {}
    for scheme in ("paper", "paper-lagged"):
        simulator = Simulator(string, law, scheme=scheme, output_dt=0.512e-3)
        result = simulator.run(12.6, 60.0)
        fractions[scheme] = high_frequency_fraction(result.torque_on_bit[20000:], 0.512e-3)
    assert fractions["paper"] < 1e-4
    assert fractions["paper-lagged"] > 1e-2


def test_a_sticking_bit_has_stick_phases(string, law):
    metrics = Simulator(string, law).run(6.0, 600.0, STICKING).metrics()
    assert metrics.speed_min < 0.01
    assert len(metrics.stick_durations_s) > 10
    assert metrics.regime == 1


def test_bad_arguments(string, law):
    with pytest.raises(ConfigError, match="unknown scheme"):
        Simulator(string, law, scheme="rk4")
    with pytest.raises(ConfigError, match="dt must be a positive"):
        Simulator(string, law, dt=-1.0)
    simulator = Simulator(string, law)
    with pytest.raises(ConfigError, match="omega must be a positive"):
        simulator.run(0.0, 10.0)
    with pytest.raises(ConfigError, match="input series cover"):
        simulator.run(12.6, 10.0, eta=np.zeros(10))
    with pytest.raises(ConfigError, match="above -1"):
        simulator.run(12.6, 0.1, eta=np.full(10, -1.5))
