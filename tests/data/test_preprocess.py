"""Filtering, bit acceleration, stick/slip segmentation and the mean cycle."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose
from scipy.ndimage import uniform_filter1d

from drillid.data import (
    bit_acceleration,
    fill_gaps,
    load_measurements,
    lowpass,
    mean_cycle,
    segment_cycles,
    segment_phases,
    slip_mask,
    stick_threshold,
)
from drillid.errors import DataError


def test_lowpass_keeps_slow_removes_fast_without_lag():
    rate = 1000.0
    time = np.arange(4000) / rate
    slow = np.sin(2 * np.pi * 2.0 * time)
    filtered = lowpass(slow + 0.5 * np.sin(2 * np.pi * 200.0 * time), rate, cutoff_hz=20.0)
    inner = slice(500, -500)  # away from the ends' transients
    # Zero phase: the 2 Hz component comes through with no measurable lag or loss.
    assert np.max(np.abs(filtered[inner] - slow[inner])) < 2e-3


def test_lowpass_rejects_cutoff_above_nyquist():
    with pytest.raises(DataError, match="Nyquist frequency 25.0 Hz"):
        lowpass(np.ones(100), 50.0, cutoff_hz=30.0)


def test_lowpass_rejects_nan():
    with pytest.raises(DataError, match="1 non-finite sample.*fill_gaps"):
        lowpass(np.r_[np.ones(50), np.nan], 50.0, cutoff_hz=5.0)


def twin_speed(time: np.ndarray, period_s: float = 4.0, slip_s: float = 2.5, peak: float = 12.0):
    """Smooth stick-slip-like speed and its exact derivative: a sin^4 bump, then zero."""
    phase = np.mod(time, period_s)
    inside = phase < slip_s
    angle = np.pi * phase / slip_s
    speed = np.where(inside, peak * np.sin(angle) ** 4, 0.0)
    acceleration = np.where(
        inside, peak * 4 * np.sin(angle) ** 3 * np.cos(angle) * np.pi / slip_s, 0.0
    )
    return speed, acceleration


def test_savgol_derivative_on_twin_data_beats_gradient():
    """50 Hz twin data: noise, then the 3-sample window averaging of a logger."""
    rate = 50.0
    time = np.arange(int(40 * rate)) / rate
    speed, exact = twin_speed(time)
    rng = np.random.default_rng(1)
    measured = uniform_filter1d(speed + 0.1 * rng.standard_normal(time.size), 3, mode="nearest")
    inner = slice(25, -25)

    def rms(estimate):
        return float(np.sqrt(np.mean((estimate[inner] - exact[inner]) ** 2)))

    # 25 samples: long enough to average the noise, short against the 2.5 s slip.
    savgol = rms(bit_acceleration(time, measured, window_s=0.5, polyorder=3))
    naive = rms(np.gradient(measured, time))
    spline = rms(bit_acceleration(time, measured, method="spline"))
    # Peak acceleration is about 19.6 rad/s^2; the bound is 2.5 % of it (naive: about 1.7).
    assert savgol < 0.5
    assert savgol < 0.5 * naive
    assert spline < naive
    assert_allclose(bit_acceleration(time, speed, method="gradient"), np.gradient(speed, time))


def test_savgol_needs_uniform_sampling():
    time = np.r_[np.arange(50), 60 + np.arange(50)] / 50.0
    with pytest.raises(DataError, match="uniform sampling.*resample_hz.*spline"):
        bit_acceleration(time, np.sin(time))


def test_unknown_derivative_method():
    time = np.arange(100) / 50.0
    with pytest.raises(DataError, match="unknown method 'fft'"):
        bit_acceleration(time, np.sin(time), method="fft")


def synthetic_cycles(rate=200.0, duration_s=20.0, noise=0.02, seed=0):
    time = np.arange(int(duration_s * rate)) / rate
    speed, _ = twin_speed(time, period_s=2.0, slip_s=1.4, peak=10.0)
    rng = np.random.default_rng(seed)
    return time, speed + noise * rng.standard_normal(time.size), speed


def test_stick_threshold_rule():
    time, noisy, _ = synthetic_cycles(noise=0.05)
    threshold = stick_threshold(noisy)
    # 5 sigma of the noise dominates: 0.25 rad/s, above the floor and 2 % of the slip speed.
    assert 0.2 < threshold < 0.3
    _, clean, _ = synthetic_cycles(noise=0.0)
    slip_speeds = np.abs(clean)[np.abs(clean) >= 0.1 * np.percentile(np.abs(clean), 95)]
    assert stick_threshold(clean) == pytest.approx(0.02 * np.median(slip_speeds))


def test_segment_phases_finds_each_stick_and_merges_flickers():
    time, noisy, _ = synthetic_cycles(noise=0.05)
    # Noise spikes during stick would flicker into "slip" without merging.
    noisy[np.arange(300, 4000, 400)] += 1.0
    phases = segment_phases(noisy, time=time)
    table = phases.table
    # Ten sticks plus the partial one at t = 0, where the first bump starts from zero.
    assert (table["kind"] == "stick").sum() == 11
    sticks = table[(table["kind"] == "stick") & table["complete"]]
    assert len(sticks) == 9  # the last stick runs into the end of the record
    # Stick lasts the 0.6 s of exact zero plus the ends of the sin^4 bump under the threshold.
    below = 2 * 1.4 * np.arcsin((phases.threshold_rad_s / 10.0) ** 0.25) / np.pi
    assert_allclose(sticks["duration_s"], 0.6 + below, atol=0.05)
    raw = np.abs(noisy) < phases.threshold_rad_s
    assert np.count_nonzero(np.diff(raw.astype(int))) > 2 * np.count_nonzero(
        np.diff(phases.stick.astype(int))
    )


def test_segment_phases_needs_a_time_base():
    with pytest.raises(DataError, match="needs time or sample_rate_hz"):
        segment_phases(np.zeros(10))


def test_segment_cycles_periods_and_peaks():
    time, noisy, _ = synthetic_cycles()
    cycles = segment_cycles(time, noisy)
    # 10 periods; the first slip onset is at t = 0, so 9 complete cycles.
    assert len(cycles) == 9
    assert_allclose(cycles["period_s"], 2.0, atol=0.02)
    assert_allclose(cycles["peak_speed_rad_s"], 10.0, atol=0.1)
    assert_allclose(cycles["slip_s"] + cycles["stick_s"], cycles["period_s"])
    assert (cycles["stick_s"] > 0.4).all()


def test_mean_cycle_recovers_the_twin_cycle():
    time, noisy, clean = synthetic_cycles()
    frame = pd.DataFrame(
        {"time_s": time, "bit_speed_rad_s": noisy, "torque_on_bit_Nm": 2.0 - 0.1 * clean}
    )
    cycles = segment_cycles(time, noisy)
    result = mean_cycle(frame, cycles, n_phase=100)
    assert len(result) == 100
    assert result.attrs["n_cycles"] == 9
    assert result.attrs["mean_period_s"] == pytest.approx(2.0, abs=0.02)
    slip = result[result["part"] == "slip"]
    assert slip["bit_speed_rad_s_mean"].max() == pytest.approx(10.0, abs=0.15)
    assert result[result["part"] == "stick"]["bit_speed_rad_s_mean"].abs().max() < 0.3
    assert_allclose(
        result["torque_on_bit_Nm_mean"], 2.0 - 0.1 * result["bit_speed_rad_s_mean"], atol=0.01
    )
    # Identical cycles: the spread across cycles is noise and onset jitter.
    assert result["bit_speed_rad_s_std"].max() < 0.25
    assert np.all(np.diff(result["phase"]) > 0)


def test_mean_cycle_skips_cycles_with_masked_samples():
    time, noisy, clean = synthetic_cycles()
    frame = pd.DataFrame({"time_s": time, "bit_speed_rad_s": noisy, "torque_on_bit_Nm": clean})
    cycles = segment_cycles(time, noisy)
    valid = np.ones(time.size, dtype=bool)
    valid[cycles["start_index"].iloc[2] + 5] = False
    result = mean_cycle(frame, cycles, valid=valid)
    assert result.attrs["n_skipped"] == 1
    assert result.attrs["n_cycles"] == 8


def test_slip_mask_excludes_stick_and_margin(tmp_path):
    time, noisy, clean = synthetic_cycles()
    frame = pd.DataFrame(
        {"time_s": time, "bit_speed_rad_s": noisy, "torque_on_bit_Nm": 2.0 - 0.1 * clean}
    )
    frame.loc[1000, "torque_on_bit_Nm"] = np.nan
    frame.to_csv(tmp_path / "r.csv", index=False)
    measurements = load_measurements(tmp_path / "r.csv", nan_policy="mask")
    phases = segment_phases(fill_gaps(noisy), sample_rate_hz=measurements.sample_rate_hz)
    mask = slip_mask(measurements, margin_s=0.1)
    assert not mask[phases.stick].any()
    assert not mask[1000]
    # Every kept sample is at least 0.1 s (20 samples) from any stick sample.
    stick_index = np.flatnonzero(phases.stick)
    kept = np.flatnonzero(mask)
    distance = np.min(np.abs(kept[:, None] - stick_index[None, :]), axis=1)
    assert distance.min() > 20
    assert np.abs(noisy[mask]).min() > phases.threshold_rad_s
    assert 0.4 < mask.mean() < 0.7


def test_fill_gaps_interpolates_masked_samples():
    values = np.array([0.0, 1.0, np.nan, 3.0, 100.0, 5.0])
    valid = np.array([True, True, True, True, False, True])
    assert_allclose(fill_gaps(values, valid), [0, 1, 2, 3, 4, 5])


@pytest.mark.realdata
def test_real_record_mean_cycle_on_authors_window(lab_data_dir):
    measurements = load_measurements(lab_data_dir / "lab_rig_175.csv", time_window=(37.0, 41.0))
    frame = measurements.frame
    usable = measurements.valid_for("bit_speed_rad_s", "torque_on_bit_Nm")
    speed = fill_gaps(frame["bit_speed_rad_s"].to_numpy(), usable)
    cycles = segment_cycles(frame["time_s"].to_numpy(), speed)
    assert len(cycles) >= 8
    # The rig's stick-slip period is about 0.4 s.
    assert 0.3 < cycles["period_s"].median() < 0.5
    result = mean_cycle(frame, cycles, valid=usable)
    slip = result[result["part"] == "slip"]
    # README: torque falls from about 2.7 N m near zero speed to about 0.7 N m near 20 rad/s.
    fastest = slip.loc[slip["bit_speed_rad_s_mean"].idxmax()]
    assert 15 < fastest["bit_speed_rad_s_mean"] < 22
    assert fastest["torque_on_bit_Nm_mean"] < 1.5
    assert result["torque_on_bit_Nm_mean"].max() > 2.3
    fit = slip_mask(measurements)
    assert 0.5 < fit.mean() < 0.95
