"""An oscillating top drive is found by the spectral test; a constant one stays null.

Twin records from :func:`drillid.synth.generate` (the paper's field string and law, eta at the
paper's PSD, sensor noise, 50 Hz, window smoothing) with the hidden ``top_drive`` and a top
speed ``Omega (1 + A sin(2 pi t / P + phi))`` without wander (``top_speed_oscillation``), at
two amplitudes A and two periods P (0.6 and 1.8 times the stick-slip period), against records
whose top speed is constant up to its sensor noise. The truth is the generator's input.

Measured (seed 31, 300-s records; the slow-speed score with the true law, 5 blocks of 60 s):

MEASURED_NUMBERS
"""

from __future__ import annotations

import numpy as np
import pytest

from drillid import synth
from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.dynamic import score_dynamic_effect, stick_slip_frequency
from drillid.diagnose.spectral import FALSE_ALARM, detect_line, harmonic_f_test
from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

STRING = StringDescription.from_toml(synth.FIELD_STRING)
LAW = BitRockLaw.named("paper")
DURATION_S = 300.0
BLOCKS = [(60.0 * k, 60.0 * (k + 1)) for k in range(5)]
#: The stick-slip period of the field string at 12.6 rad/s with the paper's law (measured on
#: these records' bit speed: 1 / stick_slip_frequency).
STICK_SLIP_PERIOD_S = 9.1
AMPLITUDES = (0.05, 0.15)
PERIOD_FACTORS = (0.6, 1.8)
NULL_SEEDS = (21, 22, 23, 24, 25)
OSCILLATING_SEED = 31

_records: dict[tuple, synth.SyntheticRecord] = {}


def _record(amplitude: float | None, factor: float | None = None,
            seed: int = OSCILLATING_SEED) -> synth.SyntheticRecord:
    """A twin record (cached: several tests score the same one)."""
    key = (amplitude, factor, seed)
    if key not in _records:
        if amplitude is None:
            _records[key] = synth.generate(hidden=None, duration=DURATION_S, seed=seed)
        else:
            oscillation = {"oscillation_amplitude": amplitude,
                           "oscillation_period_s": factor * STICK_SLIP_PERIOD_S}
            _records[key] = synth.generate(hidden="top_drive", duration=DURATION_S, seed=seed,
                                           top_speed_oscillation=oscillation)
    return _records[key]


@pytest.fixture(scope="module")
def simulator() -> Simulator:
    return Simulator(STRING, LAW, output_dt=0.02)


def test_the_top_speed_oscillates_without_wander() -> None:
    """The generated top speed is exactly ``Omega (1 + A sin(2 pi t / P + phi))``."""
    time = np.arange(0.0, 400.0, 0.02)
    oscillation = synth.TOP_SPEED_OSCILLATION.resolve({"oscillation_amplitude": 0.15,
                                                       "oscillation_period_s": 5.0})
    top = synth.input_signals(time, 12.6, 2000.0, seed=3, varied=("top_speed_rad_s",),
                              oscillation=oscillation)["top_speed_rad_s"]
    relative = top / 12.6 - 1.0
    assert relative.max() == pytest.approx(0.15, abs=1e-4)
    assert relative.min() == pytest.approx(-0.15, abs=1e-4)
    # One period later the speed repeats: no wander, no ripple.
    shift = int(round(5.0 / 0.02))
    np.testing.assert_allclose(top[shift:], top[:-shift], atol=1e-9)
    # Without the option the varied top speed keeps its wander and ripple (unchanged).
    rng = np.random.default_rng(synth.realization_seed(3, 3))
    np.testing.assert_array_equal(
        synth.input_signals(time, 12.6, 2000.0, seed=3,
                            varied=("top_speed_rad_s",))["top_speed_rad_s"],
        synth.top_speed_signal(time, 12.6, rng))


def test_an_oscillation_needs_a_varied_top_speed_and_valid_values() -> None:
    with pytest.raises(ConfigError, match="varies the top speed"):
        synth.generate(hidden=None, duration=10.0, top_speed_oscillation={})
    with pytest.raises(ConfigError, match="oscillation_amplitude"):
        synth.generate(hidden="top_drive", duration=10.0,
                       top_speed_oscillation={"oscillation_amplitude": 0.9})
    with pytest.raises(ConfigError, match="unknown parameter"):
        synth.generate(hidden="top_drive", duration=10.0, top_speed_oscillation={"period": 9})


def test_the_f_test_finds_a_line_in_coloured_noise_and_not_in_noise_alone() -> None:
    """The F-test on a known signal: amplitude, frequency, and the null's F distribution."""
    rate, rng = 50.0, np.random.default_rng(0)
    time = np.arange(0.0, 300.0, 1.0 / rate)
    # Smoothed (coloured) noise, as the records' channels are.
    noise = np.convolve(rng.standard_normal(time.size), np.ones(5) / 5, mode="same")
    line = 0.3 * np.sin(2 * np.pi * 0.07 * time + 1.0)
    found = detect_line(12.6 + 0.02 * noise + line, rate, 1.0 / 9.1)
    assert found.found
    assert found.frequency_hz == pytest.approx(0.07, abs=0.002)
    assert found.amplitude == pytest.approx(0.3, rel=0.05)
    null = detect_line(12.6 + 0.02 * noise, rate, 1.0 / 9.1)
    assert not null.found and null.f_statistic < null.f_threshold
    # A significant line too small to matter is not found (1 % of the mean is the floor).
    tiny = detect_line(12.6 + 0.02 * noise + 0.05 * np.sin(2 * np.pi * 0.07 * time), rate,
                       1.0 / 9.1)
    assert tiny.f_statistic > tiny.f_threshold and not tiny.found
    assert "below the 1%" in tiny.reason
    # A line at a harmonic of the stick-slip frequency is not tested.
    harmonic = detect_line(12.6 + 0.02 * noise + 0.5 * np.sin(2 * np.pi * 2 / 9.1 * time),
                           rate, 1.0 / 9.1)
    assert not harmonic.found
    # Under the null F(f) follows F(2, 12): its median is about 0.84 on white noise.
    spectrum = harmonic_f_test(rng.standard_normal(time.size), rate)
    assert spectrum.dof == (2, 12)
    assert 0.7 < float(np.median(spectrum.f_statistic[1000:-1000])) < 1.0


@pytest.mark.parametrize("amplitude", AMPLITUDES)
@pytest.mark.parametrize("factor", PERIOD_FACTORS)
def test_the_oscillating_top_drive_is_found(amplitude: float, factor: float,
                                            simulator) -> None:
    record = _record(amplitude, factor)
    score = score_dynamic_effect("top_drive", record.frame, LAW, record.values, STRING, BLOCKS,
                                 simulator=simulator)
    assert "spectral_line" in score["found_by"], score["details"]["spectral_lines"]
    assert score["significant"] and score["identifiable"], score
    line = score["details"]["spectral_lines"]["top_speed_rad_s"]
    period = factor * STICK_SLIP_PERIOD_S
    assert line["period_s"] == pytest.approx(period, rel=0.02)
    assert line["relative_amplitude"] == pytest.approx(amplitude, rel=0.1)
    assert line["p_value_corrected"] < FALSE_ALARM
    # The bit follows the drive: the residual of the constant-Omega simulation carries the line.
    assert line["bit_speed_residual"]["p_value"] < 0.01, line["bit_speed_residual"]


def test_the_slow_speed_score_alone_misses_a_short_period_oscillation(simulator) -> None:
    """At 0.6 stick-slip periods the three-period moving average removes the oscillation."""
    record = _record(AMPLITUDES[0], PERIOD_FACTORS[0])
    score = score_dynamic_effect("top_drive", record.frame, LAW, record.values, STRING, BLOCKS,
                                 simulator=simulator)
    assert not score["significant_slow_speed"], score
    assert score["found_by"] == ["spectral_line"]


@pytest.mark.parametrize("seed", NULL_SEEDS)
def test_a_constant_top_speed_stays_null(seed: int, simulator) -> None:
    record = _record(None, seed=seed)
    score = score_dynamic_effect("top_drive", record.frame, LAW, record.values, STRING, BLOCKS,
                                 simulator=simulator)
    line = score["details"]["spectral_lines"]["top_speed_rad_s"]
    assert not line["found"] and line["f_statistic"] < line["f_threshold"], line
    assert score["found_by"] == [] and not score["significant"]
    assert not score["identifiable"]
    # The stick-slip period the harmonics are excluded around.
    period = 1.0 / stick_slip_frequency(record.frame["bit_speed_rad_s"].to_numpy(), 50.0)
    assert period == pytest.approx(STICK_SLIP_PERIOD_S, rel=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("amplitude", AMPLITUDES)
@pytest.mark.parametrize("factor", PERIOD_FACTORS)
def test_diagnose_names_the_oscillating_top_drive(amplitude: float, factor: float) -> None:
    diagnosis = Diagnosis("paper", effects=["top_drive", "viscous"],
                          string=STRING).fit(_record(amplitude, factor).frame)
    assert diagnosis.verdict_ == "top_drive", diagnosis.to_dict()["candidates"]
    best = diagnosis.candidates_[0]
    assert "spectral_line" in best["found_by"]
    assert "harmonic F-test finds a periodic line" in best["explanation"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", NULL_SEEDS[:2])
def test_diagnose_of_a_constant_top_speed_names_nothing(seed: int) -> None:
    diagnosis = Diagnosis("paper", effects=["top_drive", "viscous"],
                          string=STRING).fit(_record(None, seed=seed).frame)
    assert diagnosis.verdict_ is None, diagnosis.to_dict()["candidates"]
    top = next(c for c in diagnosis.candidates_ if c["effect"] == "top_drive")
    assert top["found_by"] == []
