"""The spike check: silent on clean Gaussian noise, still catching sensor glitches.

A clean channel is a smooth signal plus stationary Gaussian noise. The check promises that such a
channel is flagged anywhere with probability at most ``false_alarm`` (1 %), whatever the record's
length or the noise's colour; the tests count flagged records over fixed seeds and allow the
count a 1 % rate exceeds with probability below 0.1 % (binomial).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.signal import lfilter
from scipy.stats import binom

from drillid.data import load_measurements
from drillid.data.checks import (
    SPIKE_FALSE_ALARM,
    detect_glitches,
    find_spikes,
    find_stuck,
    spike_threshold,
)
from drillid.errors import DataError

SEEDS = range(50)

#: Flagged records out of ``len(SEEDS)`` that a true rate of SPIKE_FALSE_ALARM exceeds with
#: probability below 0.1 % (4 of 50).
ALLOWED_FLAGGED = int(binom.isf(0.001, len(SEEDS), SPIKE_FALSE_ALARM))


def noise(kind: str, count: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance-ish Gaussian noise: white, a 5-sample moving average, or AR(1)."""
    white = rng.standard_normal(count + 100)
    if kind == "white":
        return white[:count]
    if kind == "moving average":  # what drillid synth's 0.1 s smoothing does at 50 Hz
        return np.convolve(white, np.ones(5) / np.sqrt(5), mode="valid")[:count]
    coefficient = float(kind.removeprefix("ar"))
    return lfilter([1.0], [1.0, -coefficient], white)[100:] * np.sqrt(1 - coefficient**2)


def clean_channel(
    rate_hz: float, duration_s: float, kind: str, signal: str, seed: int
) -> np.ndarray:
    """12.6 rad/s, constant or wandering slowly, plus 0.02 rad/s of the given noise."""
    rng = np.random.default_rng(seed)
    time = np.arange(int(duration_s * rate_hz)) / rate_hz
    level = np.full(time.size, 12.6)
    if signal == "slow":
        level += 0.6 * np.sin(2 * np.pi * time / 90.0 + 1.0) + 0.3 * time / time[-1]
    return level + 0.02 * noise(kind, time.size, rng)


def test_threshold_is_the_union_bound_of_gaussian_tails():
    for count in (100, 30_000, 1_000_000):
        threshold = spike_threshold(count, 0.01)
        # count * P(|z| > c) = false alarm, with the tail from erfc rather than scipy's isf
        assert count * math.erfc(threshold / math.sqrt(2)) == pytest.approx(0.01, rel=1e-9)
    # Tabulated: P(|z| > 5.1) = 3.4e-7, so 30 000 samples reach 1 % near 5.1.
    assert spike_threshold(30_000) == pytest.approx(5.10, abs=0.01)
    with pytest.raises(DataError, match="false_alarm"):
        spike_threshold(100, 0.0)


@pytest.mark.parametrize(
    ("rate_hz", "duration_s", "kind", "signal"),
    [
        (50.0, 600.0, "white", "constant"),  # the top speed: 21 samples flagged before
        (50.0, 600.0, "moving average", "slow"),
        (50.0, 60.0, "ar0.9", "slow"),
        (1000.0, 10.0, "white", "slow"),
        (1000.0, 10.0, "ar0.5", "constant"),
    ],
)
def test_clean_gaussian_noise_is_silent(rate_hz, duration_s, kind, signal):
    flagged = sum(
        bool(find_spikes(clean_channel(rate_hz, duration_s, kind, signal, seed), rate_hz).any())
        for seed in SEEDS
    )
    assert flagged <= ALLOWED_FLAGGED


def test_clean_record_loads_without_spikes(tmp_path):
    """The issue's case end to end: 600 s at 50 Hz, constant top speed with 0.02 rad/s noise."""
    rate_hz = 50.0
    rng = np.random.default_rng(2024)
    time = np.arange(int(600 * rate_hz)) / rate_hz
    phase = np.mod(time, 4.0)
    speed = np.where(phase < 3.0, 15.0 * np.sin(np.pi * phase / 3.0) ** 2, 0.0)
    frame = pd.DataFrame(
        {
            "time_s": time,
            "bit_speed_rad_s": speed + 0.05 * rng.standard_normal(time.size),
            # A field torque under a field weight on bit (a few N m under 100 kN reads as kN m
            # taken for N m, which the unit check refuses).
            "torque_on_bit_Nm": 5000.0 * (1.0 + np.exp(-speed / 3)
                                          + 0.01 * rng.standard_normal(time.size)),
            "top_speed_rad_s": 12.6 + 0.02 * rng.standard_normal(time.size),
            "wob_N": 1e5 + 500.0 * rng.standard_normal(time.size),
        }
    )
    frame.to_csv(tmp_path / "clean.csv", index=False)
    measurements = load_measurements(tmp_path / "clean.csv", min_cycles=0)
    assert not [reason for reason in measurements.flags if measurements.flags[reason].any()]
    assert measurements.n_masked == 0


@pytest.mark.parametrize("seed", range(4))
def test_synthetic_records_are_silent(seed):
    from drillid.synth import generate

    record = generate(None, seed=seed)
    masks = detect_glitches(record.frame, 50.0)
    assert not [reason for reason, mask in masks.items() if mask.any()]


def test_injected_glitches_are_caught_at_50_hz():
    sigma = 0.02
    values = clean_channel(50.0, 600.0, "white", "slow", seed=11)
    singles = {2000: 12.0, 6000: -12.0, 10000: 20.0, 14000: -50.0, 18000: 300.0}
    injected = np.zeros(values.size, dtype=bool)
    for index, size in singles.items():
        values[index] += size * sigma
        injected[index] = True
    burst = slice(24000, 24003)  # three samples of 25 sigma
    values[burst] -= 25.0 * sigma
    injected[burst] = True
    flagged = find_spikes(values, 50.0)
    assert flagged[injected].all()
    # Nothing far from a glitch: at most a neighbour that happened to lean the same way.
    near = np.convolve(injected, np.ones(3), mode="same") > 0
    assert not (flagged & ~near).any()


def test_lab_like_dips_are_caught_at_1_khz():
    """Dips like the UFRJ top-speed glitches: 9 samples, V-shaped, down by 20 rad/s."""
    rng = np.random.default_rng(5)
    time = np.arange(20_000) / 1000.0
    values = 8.0 + 4.0 * np.sin(2 * np.pi * time / 0.5) + 0.15 * rng.standard_normal(time.size)
    shape = -20.0 * np.sin(np.pi * np.arange(1, 10) / 10)
    starts = [1500, 4200, 9000, 13_333, 17_777]
    for start in starts:
        values[start : start + 9] += shape
    flagged = detect_glitches(pd.DataFrame({"time_s": time, "top_speed_rad_s": values}), 1000.0)
    spikes = flagged["spike:top_speed_rad_s"]
    for start in starts:
        # Every sample pushed down by more than 5 rad/s (about 30 sigma) is masked.
        assert spikes[start : start + 9][shape < -5].all(), start
    outside = np.ones(time.size, dtype=bool)
    for start in starts:
        outside[start - 2 : start + 11] = False
    assert not spikes[outside].any()


def test_quantised_and_constant_channels():
    rng = np.random.default_rng(3)
    # A WOB read in whole newtons that flickers up by one count now and then: MAD is zero.
    flicker = 500.0 + (rng.random(30_000) < 0.02)
    assert not find_spikes(flicker, 50.0).any()
    flicker[12_345] += 10.0
    assert np.flatnonzero(find_spikes(flicker, 50.0)).tolist() == [12_345]
    assert not find_spikes(np.full(5000, 3.0), 50.0).any()


def test_slow_staircase_is_not_stuck():
    """Depth rounded to 0.1 mm at 200 Hz repeats each value a few samples: not a frozen sensor."""
    time = np.arange(40_000) / 200.0
    depth = np.round(5200.0 + 15.0 / 3600.0 * time, 4)
    assert np.diff(depth).min() == 0.0  # it does repeat values
    assert not find_stuck(depth, 200.0).any()
    depth[10_000:10_200] = depth[10_000]  # one second frozen
    stuck = np.flatnonzero(find_stuck(depth, 200.0))
    assert stuck[-1] == 10_199
    # The run starts where the frozen value first appeared, a few samples before the freeze.
    assert 9_990 <= stuck[0] <= 10_000
    assert stuck.size == stuck[-1] - stuck[0] + 1


@pytest.mark.parametrize("smoothing", ["lowpass", "moving_average", "none"])
def test_smoothed_stick_slip_records_of_an_independent_generator_are_not_erratic(smoothing):
    """A record smoothed before it was written keeps almost no roughness, so against its median
    the curvature of every smoothed stick-slip transition looked "erratic": 28 % of a 2-Hz
    low-passed full-stick record's torque was masked, every stick's neighbourhood. The record
    comes from tests/twins (no code shared with drillid); no channel may be flagged erratic."""
    from drillid.data.checks import find_erratic
    from tests.twins import TwinSpec, make_record

    frame, _ = make_record(TwinSpec(regime="full_stick", smoothing=smoothing, duration_s=300.0,
                                    seed=2))
    for column in ("torque_on_bit_Nm", "bit_speed_rad_s"):
        assert not find_erratic(frame[column].to_numpy(), 50.0).any(), column
