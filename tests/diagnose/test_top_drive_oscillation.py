"""An oscillating top drive is found by the spectral test; a constant one stays null.

Twin records from :func:`drillid.synth.generate` (the paper's field string and law, eta at the
paper's PSD, sensor noise, 50 Hz, window smoothing) with the hidden ``top_drive`` and a top
speed ``Omega (1 + A sin(2 pi t / P + phi))`` without wander (``top_speed_oscillation``), at
two amplitudes A and two periods P (0.6 and 1.8 times the stick-slip period), against records
whose top speed is constant up to its sensor noise. The truth is the generator's input.

Measured (seed 31 for the oscillating records, seeds 21-25 for the null ones; 300-s records,
whose stick-slip period is 8.9-9.4 s; the F-test has 7 tapers, F(2, 12), and its threshold at
a 1 % false-alarm rate per record over the 183-195 frequencies tested is F = 24.8-25.1):

======  ======  ========  ========  ==========  ====================  ====================
A       P / T0  line [s]  F         residual F  slow rule, true law   slow rule, fitted law
======  ======  ========  ========  ==========  ====================  ====================
5 %     0.6     5.46      1.20e4    78          -37.9 %, 0/5: misses  -44.3 %, 0/5: misses
15 %    0.6     5.46      1.24e4    288         -24.9 %, 2/5: misses  +37.0 %, 4/5
5 %     1.8     16.4      5.69e4    180         +29.0 %, 4/5          +30.4 %, 4/5
15 %    1.8     16.4      5.24e4    335         +64.2 %, 5/5          +63.3 %, 5/5
null    -       -         7.1-13.4  -           never significant     seed 21: 3.0 %, 5/5
======  ======  ========  ========  ==========  ====================  ====================

The line's amplitude is measured within 0.3 % of A and its period within 0.1 % of P; the
corrected p-values of the oscillating records are below 3e-18. "Residual F" is the F of the
bit speed minus the constant-Omega simulation at the line (one frequency, p below 1.4e-7): the
bit follows the drive. "Slow rule" is the slow-speed block rule alone (the fraction of the slow
speed's mean-square error removed, blocks improved by more than 2 %), with the true law
(:func:`score_dynamic_effect`, 5 blocks of 60 s) and in :class:`Diagnosis` (the law fitted on
the record, its 5 folds): it misses the 0.6-period oscillations, at both amplitudes with the
true law and at 5 % with the fitted one, where the spectral test alone names ``top_drive``. On
the null records the largest F is 7.1-13.4, about half the threshold, and the diagnosis names
nothing (seeds 21, 22; on seed 21 the slow rule fires on the top speed's noise, 3.0 % in 5 of
5 blocks, but that drive is inert, so not identifiable). Runtime: the fast tests about 8 s in
all (the Slepian tapers of one record length are computed once), each diagnosis 10-14 s
(marked slow).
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
_scores: dict[tuple, dict] = {}


def _record(amplitude: float | None, factor: float | None = None,
            seed: int = OSCILLATING_SEED) -> synth.SyntheticRecord:
    """A twin record (cached: several tests use the same one)."""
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


def _score(simulator: Simulator, amplitude: float | None, factor: float | None = None,
           seed: int = OSCILLATING_SEED) -> dict:
    """The dynamic score of ``top_drive`` with the true law (cached)."""
    key = (amplitude, factor, seed)
    if key not in _scores:
        record = _record(amplitude, factor, seed)
        _scores[key] = score_dynamic_effect("top_drive", record.frame, LAW, record.values,
                                            STRING, BLOCKS, simulator=simulator)
    return _scores[key]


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
    score = _score(simulator, amplitude, factor)
    assert "spectral_line" in score["found_by"], score["details"]["spectral_lines"]
    assert score["significant"] and score["identifiable"], score
    line = score["details"]["spectral_lines"]["top_speed_rad_s"]
    period = factor * STICK_SLIP_PERIOD_S
    assert line["period_s"] == pytest.approx(period, rel=0.02)
    assert line["relative_amplitude"] == pytest.approx(amplitude, rel=0.05)
    assert line["f_statistic"] > 10 * line["f_threshold"]
    assert line["p_value_corrected"] < FALSE_ALARM
    # The bit follows the drive: the residual of the constant-Omega simulation carries the line.
    assert line["bit_speed_residual"]["p_value"] < 1e-3, line["bit_speed_residual"]


@pytest.mark.parametrize("amplitude", AMPLITUDES)
def test_the_slow_speed_score_alone_misses_a_short_period_oscillation(amplitude: float,
                                                                      simulator) -> None:
    """At 0.6 stick-slip periods the three-period moving average removes the oscillation: the
    block rule misses it at both amplitudes (it catches the 1.8-period ones)."""
    score = _score(simulator, amplitude, PERIOD_FACTORS[0])
    assert not score["significant_slow_speed"], score
    assert score["found_by"] == ["spectral_line"]
    long_period = _score(simulator, amplitude, PERIOD_FACTORS[1])
    assert long_period["found_by"] == ["slow_speed", "spectral_line"]


@pytest.mark.parametrize("seed", NULL_SEEDS)
def test_the_line_test_of_a_constant_top_speed_stays_null(seed: int) -> None:
    """The spectral test alone on the null records (no simulation of the model: fast)."""
    frame = _record(None, seed=seed).frame
    stick_slip_hz = stick_slip_frequency(frame["bit_speed_rad_s"].to_numpy(), 50.0)
    # The stick-slip period the harmonics are excluded around.
    assert 1.0 / stick_slip_hz == pytest.approx(STICK_SLIP_PERIOD_S, rel=0.05)
    line = detect_line(frame["top_speed_rad_s"].to_numpy(), 50.0, stick_slip_hz)
    assert not line.found and line.f_statistic < line.f_threshold, line.reason


@pytest.mark.parametrize("seed", NULL_SEEDS)
def test_a_constant_top_speed_stays_null(seed: int, simulator) -> None:
    score = _score(simulator, None, seed=seed)
    line = score["details"]["spectral_lines"]["top_speed_rad_s"]
    assert not line["found"] and line["f_statistic"] < line["f_threshold"], line
    assert score["found_by"] == [] and not score["significant"]
    assert not score["identifiable"]
    assert "does nothing on these data" in score["reasons"][0]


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
    if (amplitude, factor) == (AMPLITUDES[0], PERIOD_FACTORS[0]):
        # The slow-speed rule alone misses it with the fitted law as well (module docstring).
        assert best["found_by"] == ["spectral_line"], best["explanation"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", NULL_SEEDS[:2])
def test_diagnose_of_a_constant_top_speed_names_nothing(seed: int) -> None:
    diagnosis = Diagnosis("paper", effects=["top_drive", "viscous"],
                          string=STRING).fit(_record(None, seed=seed).frame)
    assert diagnosis.verdict_ is None, diagnosis.to_dict()["candidates"]
    top = next(c for c in diagnosis.candidates_ if c["effect"] == "top_drive")
    # The slow-speed rule may fire on the top speed's noise (seed 21: 3.0 % in 5 of 5 blocks),
    # but that drive is inert; the spectral test does not fire.
    assert "spectral_line" not in top["found_by"]
    assert not top["identifiable"]
