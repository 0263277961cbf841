"""Stochastic simulation: eta reaches the integrator, realizations, many-cycle statistics."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.errors import ConfigError
from drillid.model.gaussian import GaussianProcess, realization_seed
from drillid.model.params_io import ModelParameters
from drillid.model.psd import PaperPSD
from drillid.model.string import StringDescription
from drillid.simulate.stochastic import (
    STATUS_FAILED,
    RealizationOutcome,
    StochasticSimulator,
    stick_slip_statistics,
)

#: A parameter set that sticks (test case, not a calibration): the paper's law with a
#: stronger velocity weakening, b3 = 2.5 instead of 0.38. At 12.6 rad/s its deterministic
#: response is a 1-cycle stick-slip regime (stick about 0.68 s, slip about 7.2 s).
STICKING_B3 = 2.5


@pytest.fixture(scope="module")
def paper() -> ModelParameters:
    return ModelParameters.read("calibration/paper.toml")


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml("calibration/field_string.toml")


@pytest.fixture(scope="module")
def simulator(paper, string) -> StochasticSimulator:
    return StochasticSimulator(string, paper.law, paper.values, paper.psd)


@pytest.fixture(scope="module")
def sticking(paper, string, simulator) -> StochasticSimulator:
    values = {**paper.values, "b3": STICKING_B3}
    return StochasticSimulator(string, paper.law, values, paper.psd,
                               simulator=simulator.simulator)


def test_torque_on_bit_is_law_times_one_plus_eta(simulator, paper):
    """Eq. (13): the integrator's torque equals the law at the output state times 1 + eta,
    with eta the generator's record for the seed (evaluated independently here)."""
    seed = realization_seed(7, 0, 0)
    result = simulator.run(12.6, 100.0, seed)
    eta = GaussianProcess(paper.psd, dt=0.02, duration=100.0).sample(seed)
    np.testing.assert_allclose(result.eta, eta[: result.eta.size], rtol=0, atol=1e-12)
    law = paper.law.evaluate(result.bit_speed, result.bit_acceleration, paper.values)
    inside = slice(10, None)  # skip the start-up transient of the first output samples
    np.testing.assert_allclose(result.torque_on_bit[inside], (law * (1 + eta))[inside],
                               rtol=1e-6, atol=1e-3)


def test_same_seed_same_result_other_seed_other_result(simulator):
    a = simulator.realization(12.6, 200.0, realization_seed(1, 2, 3))
    b = simulator.realization(12.6, 200.0, realization_seed(1, 2, 3))
    c = simulator.realization(12.6, 200.0, realization_seed(1, 2, 4))
    assert a.to_dict() == b.to_dict()
    assert a.gamma != c.gamma


def test_vanishing_noise_gives_the_deterministic_response(string, paper, simulator):
    """Continuity in the noise level: with std(eta) = 1.4e-6 the severity is the
    deterministic one to 1e-4 (the deterministic run is the independent reference)."""
    quiet = StochasticSimulator(string, paper.law, paper.values, PaperPSD(scale=1e-4),
                                simulator=simulator.simulator)
    deterministic = quiet.realization(9.0, 300.0, None)
    noisy = quiet.realization(9.0, 300.0, realization_seed(0, 0, 0))
    assert noisy.ok and deterministic.ok
    assert noisy.gamma == pytest.approx(deterministic.gamma, rel=1e-4)
    assert noisy.eta_std == pytest.approx(1e-4 * paper.psd.std(), rel=0.3)


def test_failure_is_returned_with_its_reason(string, paper):
    """A realization that cannot be integrated comes back as a record, not an exception."""
    strict = StochasticSimulator(string, paper.law, paper.values, paper.psd, max_iter=1)
    outcome = strict.realization(12.6, 20.0, realization_seed(0, 0, 0))
    assert outcome.status == STATUS_FAILED
    assert "did not converge" in outcome.reason
    assert np.isnan(outcome.gamma) and outcome.n_stick == 0


def test_printed_parameters_report_no_stick(simulator):
    """The printed law keeps the bit above the stick threshold at 12.6 rad/s: the statistics
    say so (no invented stick phases) and stop early."""
    statistics = stick_slip_statistics(simulator, 12.6, min_cycles=750, duration=300.0,
                                       max_realizations=10)
    assert not statistics.sticks
    assert statistics.n_cycles == 0
    assert statistics.stick_durations_s.size == 0
    assert statistics.n_realizations == 3
    assert statistics.summary()["stick"]["mean"] is None
    # Independent check on the raw record: the minimum speed is above the threshold.
    result = simulator.run(12.6, 300.0, realization_seed(0, 0, 0))
    steady = result.bit_speed[result.time >= 150.0]
    assert steady.min() > 10 * simulator.stick_threshold


def test_sticking_case_collects_the_requested_cycles(sticking):
    statistics = stick_slip_statistics(sticking, 12.6, min_cycles=60, duration=600.0,
                                       max_realizations=5)
    assert statistics.n_cycles >= 60
    assert statistics.n_failed == 0
    assert statistics.deterministic_regime == 1
    assert statistics.stick_durations_s.min() > 0
    # Independent check: the stuck time found by a direct count of slow samples in the same
    # windows equals the sum of the stick durations, up to the phases cut by the window ends
    # (at most one stick per realization, each shorter than 2 s).
    stuck_time = 0.0
    for k in range(statistics.n_realizations):
        result = sticking.run(12.6, 600.0, realization_seed(0, 0, k))
        window = result.time >= 300.0
        stuck_time += np.count_nonzero(result.bit_speed[window] < 0.05) * 0.02
    assert abs(stuck_time - statistics.stick_durations_s.sum()) <= 2.0 * statistics.n_realizations
    # The deterministic stick lies inside the support of the stochastic durations (the paper's
    # observation for Fig. 10).
    stick = statistics.deterministic_stick_s[0]
    assert statistics.stick_durations_s.min() <= stick <= statistics.stick_durations_s.max()


def test_vanishing_noise_stick_durations_match_the_deterministic_regime(string, paper,
                                                                        sticking):
    quiet = StochasticSimulator(string, paper.law, sticking.values, PaperPSD(scale=1e-4),
                                simulator=sticking.simulator)
    statistics = stick_slip_statistics(quiet, 12.6, min_cycles=20, duration=400.0,
                                       max_realizations=2)
    assert statistics.n_cycles >= 20
    # Durations are quantized by the 0.02-s output grid: allow two samples.
    np.testing.assert_allclose(statistics.stick_durations_s, statistics.deterministic_stick_s[0],
                               atol=0.04)
    np.testing.assert_allclose(statistics.slip_durations_s, statistics.deterministic_slip_s[0],
                               atol=0.04)


def test_bad_input_is_refused(simulator):
    with pytest.raises(ConfigError, match="min_cycles"):
        stick_slip_statistics(simulator, 12.6, min_cycles=0)
    with pytest.raises(ConfigError, match="no PSD"):
        StochasticSimulator(simulator.simulator.string, simulator.law, psd=None,
                            simulator=simulator.simulator).eta(10.0, 0)


def test_a_realization_summarises_the_same_window_as_a_full_record(sticking):
    """A realization stores only its steady-state window (output_from) and skips the top's
    columns (record_top=False); its summary is the one of the full record, computed here from
    a run that keeps every row, to rounding (the window's rows are the same grid points)."""
    seed = realization_seed(3, 1, 4)
    outcome = sticking.realization(12.6, 200.0, seed)
    full = sticking.run(12.6, 200.0, seed)
    assert np.isfinite(full.top_speed).all()
    expected = RealizationOutcome.from_metrics(
        sticking.metrics(full), float(np.std(full.eta)))
    assert outcome.n_stick == expected.n_stick > 0  # a sticking case: durations compared
    for name in ("gamma", "speed_min", "speed_max", "stick_mean_s", "slip_mean_s", "period_s",
                 "eta_std"):
        assert getattr(outcome, name) == pytest.approx(getattr(expected, name), rel=1e-12)
    window = sticking.simulator.run(12.6, 200.0, sticking.values, output_from=100.0,
                                    record_top=False, eta=sticking.eta(200.0, seed))
    assert window.time[0] < 100.0 <= window.time[1]
    kept = full.time >= window.time[0]
    np.testing.assert_array_equal(window.time, full.time[kept])
    np.testing.assert_allclose(window.bit_speed, full.bit_speed[kept], rtol=0, atol=1e-12)
    assert np.isnan(window.top_speed).all()
    with pytest.raises(ConfigError, match="output_from"):
        sticking.simulator.run(12.6, 200.0, sticking.values, output_from=200.0)
