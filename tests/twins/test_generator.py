"""Tests of the independent twin-record generator (``tests.twins.generator``).

The reference numbers (natural frequencies, gamma = 1.007 and period 9.07 s at 12.6 rad/s) come
from the paper and from an implementation independent of this one. Every test compares against
a number that the generator could get wrong.
"""

from __future__ import annotations

import ast
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.signal

from tests.twins import generator as gen
from tests.twins.generator import (
    CANONICAL_COLUMNS,
    FULL_STICK_LAW,
    PAPER_LAW,
    PAPER_PSD,
    TwinSpec,
    cycle_statistics,
    eta_psd,
    eta_variance,
    law_torque,
    make_record,
    natural_frequencies,
    severity_factor,
    simulate_deterministic,
    stick_intervals,
    synthesize_eta,
    write_record,
)

OMEGA = 12.6
QUIET = {
    "torque_noise_Nm": 0.0,
    "speed_noise_rad_s": 0.0,
    "top_speed_noise_rad_s": 0.0,
    "wob_noise_N": 0.0,
    "depth_noise_m": 0.0,
}


def steady_state(omega: float = OMEGA, duration: float = 200.0, settle: float = 120.0, **kw):
    """Gamma and mean period of the deterministic response after ``settle`` seconds.

    The limit cycle from rest is settled to < 1e-4 in gamma after about 100 s.
    """
    df = simulate_deterministic(omega, duration, **kw)
    late = df[df["time_s"] >= settle]
    t = late["time_s"].to_numpy()
    w = late["bit_speed_rad_s"].to_numpy()
    cycles = cycle_statistics(t, w, omega)
    return severity_factor(w, omega), float(cycles["period_s"].mean()), cycles


# ---------------------------------------------------------------------------------------------
# String and law
# ---------------------------------------------------------------------------------------------


def test_first_five_natural_frequencies():
    expected = np.array([0.1317, 0.4199, 0.7386, 1.0709, 1.4088])
    np.testing.assert_allclose(natural_frequencies(5), expected, rtol=3e-3)


def test_modes_are_mass_normalised_and_damped_as_in_the_paper():
    k_mat, m_mat = gen.string_matrices()
    assert k_mat.shape == (100, 100)  # 90 + 10 elements, top node removed
    modes = gen.string_modes(6)
    np.testing.assert_allclose(modes.zeta, [0.005, 0.03, 0.03, 0.005, 0.005, 0.005])
    # Bit mobility of mode 1 from an independent route: phi^T M phi = 1 with phi = eigvec.
    lam, phi = np.linalg.eig(np.linalg.solve(m_mat, k_mat))
    first = phi[:, np.argmin(lam.real)].real
    first = first / math.sqrt(first @ m_mat @ first)
    assert modes.phi_bit[0] == pytest.approx(abs(first[-1]), rel=1e-6)


def test_law_torque_matches_the_printed_law():
    # At 1 rad/s (a = 0) the paper's field data spans about 7 to 10.5 kN m.
    t1 = float(law_torque(1.0, 0.0, PAPER_LAW))
    expected = 3478.0 * (math.tanh(938.0) + 2.56 / (1.0 + 0.38))
    assert t1 == pytest.approx(expected, rel=1e-12)
    assert 7e3 < t1 < 10.5e3
    # Backwards the speed term is zero: only the Coulomb term resists.
    assert float(law_torque(-0.5, 3.0, PAPER_LAW)) == pytest.approx(3478.0 * math.tanh(-469.0))
    # The hysteresis scales the speed term by 1 +- beta1 for |a| large.
    s5 = 2.56 * 5.0**0.78 / (1.0 + 0.38 * 5.0**1.1)
    up = float(law_torque(5.0, 100.0, PAPER_LAW)) - float(law_torque(5.0, 0.0, PAPER_LAW))
    assert up == pytest.approx(3478.0 * 0.14 * s5, rel=1e-9)
    # eta multiplies the whole law.
    assert float(law_torque(5.0, 1.0, PAPER_LAW, eta=0.1)) == pytest.approx(
        1.1 * float(law_torque(5.0, 1.0, PAPER_LAW))
    )


# ---------------------------------------------------------------------------------------------
# Deterministic limit cycle and convergence
# ---------------------------------------------------------------------------------------------


def test_deterministic_limit_cycle_gamma_and_period():
    gamma, period, cycles = steady_state()
    assert gamma == pytest.approx(1.007, rel=5e-3)
    assert period == pytest.approx(9.07, rel=5e-3)
    # One-cycle limit cycle: all periods equal; the printed law does not fully stick.
    assert cycles["period_s"].std() < 1e-3
    assert cycles["w_min"].min() > 0.5


def test_gamma_converges_in_the_time_step():
    g1, p1, _ = steady_state(dt_s=1e-3)
    g2, p2, _ = steady_state(dt_s=5e-4)
    assert g1 == pytest.approx(g2, rel=1e-3)
    assert p1 == pytest.approx(p2, rel=1e-4)


def test_gamma_converges_in_the_number_of_modes():
    g5, p5, _ = steady_state(n_modes=5)
    g20, p20, _ = steady_state(n_modes=20)
    assert g5 == pytest.approx(g20, rel=5e-3)
    assert p5 == pytest.approx(p20, rel=5e-3)


def test_gamma_and_period_for_5_to_40_modes():
    for n_modes in (5, 10, 20, 40):
        gamma, period, _ = steady_state(n_modes=n_modes)
        assert gamma == pytest.approx(1.007, rel=5e-3), n_modes
        assert period == pytest.approx(9.07, rel=5e-3), n_modes


def test_initial_state_is_rest_in_the_ground_frame():
    df = simulate_deterministic(OMEGA, 0.05)
    # Eq. (10) projects -Omega 1 on the kept modes; the truncation leaves a few % of Omega.
    assert abs(df["bit_speed_rad_s"].iloc[0]) < 0.05 * OMEGA
    # The first instant is far below Omega (the string is at rest, not spinning).
    assert df["bit_speed_rad_s"].iloc[:10].max() < 0.1 * OMEGA


# ---------------------------------------------------------------------------------------------
# eta
# ---------------------------------------------------------------------------------------------


def test_eta_variance_matches_the_psd_integral():
    dt = 0.05
    _, eta = synthesize_eta(20000.0, dt, np.random.default_rng(11))
    n = eta.size
    df = 1.0 / (n * dt)
    f = np.fft.rfftfreq(n, dt)
    bins = eta_psd(f) * df
    bins[0] = 0.0
    # Over the full period the sample variance is sum_k c_k^2 (A_k^2 + B_k^2) / 2 with
    # (A^2 + B^2) / 2 ~ Exp(1): its standard deviation is sqrt(sum_k c_k^4).
    sampling_std = math.sqrt(float(np.sum(bins**2)))
    riemann_bias = abs(float(bins.sum()) - eta_variance())
    assert eta_variance() == pytest.approx(2.0e-4, rel=0.03)
    assert abs(float(np.mean(eta**2)) - eta_variance()) < 4.0 * sampling_std + riemann_bias
    assert abs(float(eta.mean())) < 1e-12  # centred: the f = 0 bin is zero
    # Gaussian: kurtosis 3 (sampling std of the kurtosis is tiny for 4e5 correlated samples).
    z = eta / eta.std()
    assert float(np.mean(z**4)) == pytest.approx(3.0, abs=0.15)


def test_eta_scale_multiplies_the_standard_deviation():
    _, e1 = synthesize_eta(2000.0, 0.05, np.random.default_rng(3))
    _, e2 = synthesize_eta(2000.0, 0.05, np.random.default_rng(3), eta_scale=2.5)
    np.testing.assert_allclose(e2, 2.5 * e1)


def test_eta_welch_psd_matches_eq15():
    dt = 0.1
    _, eta = synthesize_eta(40000.0, dt, np.random.default_rng(5))
    f, pxx = scipy.signal.welch(eta, fs=1.0 / dt, nperseg=4096)
    for f_probe in (0.05, 0.15, 0.5, 1.0, 2.0):
        band = (f > 0.85 * f_probe) & (f < 1.15 * f_probe)
        ratio = pxx[band].mean() / eta_psd(f[band]).mean()
        assert abs(math.log(ratio)) < 0.15, (f_probe, ratio)


def test_eta_in_record_has_the_requested_statistics():
    spec = TwinSpec(duration_s=60.0, warmup_s=10.0, eta_scale=0.0, seed=2, **QUIET)
    _, truth = make_record(spec)
    assert np.all(truth.signals["eta"] == 0.0)
    _, truth = make_record(TwinSpec(duration_s=60.0, warmup_s=10.0, seed=2, **QUIET))
    assert 0.3 * math.sqrt(eta_variance()) < truth.signals["eta"].std() < 3 * math.sqrt(2e-4)


# ---------------------------------------------------------------------------------------------
# Full-stick regime
# ---------------------------------------------------------------------------------------------


def test_full_stick_every_cycle_sticks():
    _, truth = make_record(TwinSpec(regime="full_stick", duration_s=600.0, seed=0))
    assert truth.law == FULL_STICK_LAW
    s = truth.signals
    t = s["time_s"].to_numpy()
    w = s["bit_speed_rad_s"].to_numpy()
    cycles = cycle_statistics(t, w, OMEGA, tol_rad_s=1e-3)
    assert len(cycles) >= 60  # ~8.1-s cycles over 600 s
    assert cycles["stick_s"].min() >= 0.5, cycles["stick_s"].describe()
    torque = s["torque_on_bit_Nm"].to_numpy()
    assert 5e3 < torque.max() < 16e3
    # While stuck the torque follows the string: the bit does not accelerate (the law torque
    # balances the string to |a| / c ~ 75 N m) and the torque rises as the top winds the string.
    accel = s["bit_accel_rad_s2"].to_numpy()
    k_static = 1.0 / sum(
        length / (gen.SHEAR_PA * 0.5 * math.pi * (ro**4 - ri**4))
        for length, ri, ro, _ in (gen.PIPE, gen.BHA)
    )
    for t0, t1 in stick_intervals(t, w, 1e-3):
        if t1 - t0 < 0.5:
            continue
        # Interior of the stick phase: the first sample still carries the arrival deceleration.
        sel = (t >= t0 + 0.05) & (t <= t1 - 0.05)
        assert np.abs(accel[sel]).max() < 0.5
        slope = np.polyfit(t[sel], torque[sel], 1)[0]
        assert 0.1 * k_static * OMEGA < slope < 1.5 * k_static * OMEGA


def test_paper_regime_does_not_fully_stick():
    _, truth = make_record(TwinSpec(duration_s=120.0, seed=1, **QUIET))
    w = truth.signals["bit_speed_rad_s"].to_numpy()
    assert w.min() > 0.1
    assert not stick_intervals(truth.signals["time_s"].to_numpy(), w, 1e-3)


# ---------------------------------------------------------------------------------------------
# Sensor chain
# ---------------------------------------------------------------------------------------------


def test_record_layout_and_channels(tmp_path):
    spec = TwinSpec(duration_s=300.0, sample_rate_hz=50.0, seed=4)
    frame, truth = make_record(spec)
    assert tuple(frame.columns) == CANONICAL_COLUMNS
    assert len(frame) == 300 * 50
    np.testing.assert_allclose(frame["time_s"].to_numpy(), np.arange(15000) / 50.0)
    np.testing.assert_array_equal(truth.signals["time_s"], frame["time_s"])
    assert truth.warmup_s == 150.0 and truth.dt_s == pytest.approx(1e-3)
    wob = truth.signals["wob_N"]
    assert wob.min() > 0 and wob.mean() == pytest.approx(1e5, rel=0.08)
    assert 0.03 < wob.std() / 1e5 < 0.13
    depth = truth.signals["depth_m"].to_numpy()
    assert depth[0] == pytest.approx(5200.0)
    assert np.all(np.diff(depth) > 0)
    rop = (depth[-1] - depth[0]) / 300.0 * 3600.0
    assert rop == pytest.approx(15.0 * wob.mean() / 1e5, rel=1e-3)
    path = write_record(frame, tmp_path / "twin.csv")
    back = pd.read_csv(path)
    assert tuple(back.columns) == CANONICAL_COLUMNS
    np.testing.assert_allclose(back.to_numpy(), frame.to_numpy(), rtol=1e-9, atol=1e-9)


def test_truth_torque_is_the_law_of_the_truth_signals():
    _, truth = make_record(TwinSpec(duration_s=60.0, warmup_s=30.0, seed=6))
    s = truth.signals
    law = law_torque(s["bit_speed_rad_s"], s["bit_accel_rad_s2"], truth.law, s["eta"])
    assert np.abs(s["torque_on_bit_Nm"] - law).max() < 0.1


def test_noise_levels_are_measured_back():
    spec = TwinSpec(
        duration_s=300.0,
        seed=8,
        torque_noise_Nm=120.0,
        speed_noise_rad_s=0.05,
        top_speed_noise_rad_s=0.02,
        wob_noise_N=800.0,
        depth_noise_m=0.01,
    )
    frame, truth = make_record(spec)
    s = truth.signals
    pairs = {
        "torque_on_bit_Nm": (s["torque_on_bit_Nm"], 120.0),
        "bit_speed_rad_s": (s["bit_speed_rad_s"], 0.05),
        "top_speed_rad_s": (OMEGA, 0.02),
        "wob_N": (s["wob_N"], 800.0),
        "depth_m": (s["depth_m"], 0.01),
    }
    for name, (clean, std) in pairs.items():
        resid = frame[name].to_numpy() - np.asarray(clean)
        # 15000 samples: the sample std has a relative sampling error of ~0.6 %.
        assert resid.std() == pytest.approx(std, rel=0.03), name
        assert abs(resid.mean()) < 4 * std / math.sqrt(len(resid)), name
    # The noises are independent between channels.
    r = np.corrcoef(frame["torque_on_bit_Nm"] - s["torque_on_bit_Nm"], frame["wob_N"] - s["wob_N"])
    assert abs(r[0, 1]) < 0.05


@pytest.mark.parametrize(("rate", "window"), [(50.0, 5), (200.0, 21)])
def test_moving_average_window(rate, window):
    spec = TwinSpec(
        duration_s=120.0,
        warmup_s=10.0,
        sample_rate_hz=rate,
        smoothing="moving_average",
        smoothing_s=0.1,
        seed=9,
        **{**QUIET, "top_speed_noise_rad_s": 0.01},
    )
    frame, truth = make_record(spec)
    assert truth.smoothing["window_samples"] == window
    x = frame["top_speed_rad_s"].to_numpy() - OMEGA
    # A centred box of n samples on white noise: std sigma / sqrt(n) and autocorrelation
    # (n - k) / n for lags k < n, zero beyond.
    assert x.std() == pytest.approx(0.01 / math.sqrt(window), rel=0.05)
    x = x - x.mean()
    for lag in (1, window // 2, window - 1, window, window + 3):
        rho = float(np.mean(x[:-lag] * x[lag:]) / np.mean(x * x))
        assert rho == pytest.approx(max(window - lag, 0) / window, abs=0.05), lag


@pytest.mark.parametrize("smoothing", ["moving_average", "lowpass"])
def test_smoothing_gain_on_a_sinusoid(smoothing):
    rate = 50.0
    probes = (0.5, 2.0, 4.0, 8.0)

    def add_tones(t, channels):
        # A tone per probe frequency on the WOB channel (measured before noise and smoothing).
        extra = sum(np.sin(2 * np.pi * f * t) for f in probes)
        return {"wob_N": channels["wob_N"] * 0.0 + extra}

    spec = TwinSpec(
        duration_s=100.0,
        warmup_s=10.0,
        sample_rate_hz=rate,
        smoothing=smoothing,
        smoothing_s=0.1,
        lowpass_hz=2.0,
        measurement_modifier=add_tones,
        seed=10,
        **QUIET,
    )
    frame, _ = make_record(spec)
    x = frame["wob_N"].to_numpy()
    t = frame["time_s"].to_numpy()
    for f in probes:
        # Least-squares amplitude of the tone (the tones are orthogonal over 100 s).
        basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
        coef = np.linalg.lstsq(basis, x, rcond=None)[0]
        gain = float(np.hypot(*coef))
        if smoothing == "lowpass":
            expected = 1.0 / (1.0 + (f / 2.0) ** 8)  # |H|^2: zero-phase forward-backward
        else:
            n = 5
            expected = abs(math.sin(math.pi * f * n / rate) / (n * math.sin(math.pi * f / rate)))
        assert gain == pytest.approx(expected, abs=2e-3), f
        if smoothing == "lowpass":
            assert abs(coef[1]) < 2e-3  # zero phase: no cosine component appears


def test_lowpass_attenuates_white_noise_above_the_corner():
    spec = TwinSpec(
        duration_s=200.0,
        warmup_s=10.0,
        smoothing="lowpass",
        lowpass_hz=2.0,
        seed=12,
        **{**QUIET, "top_speed_noise_rad_s": 0.01},
    )
    frame, _ = make_record(spec)
    f, pxx = scipy.signal.welch(frame["top_speed_rad_s"].to_numpy() - OMEGA, fs=50.0, nperseg=1024)
    white = 2 * 0.01**2 / 50.0
    assert pxx[(f > 0.2) & (f < 1.0)].mean() == pytest.approx(white, rel=0.15)
    assert pxx[(f > 1.9) & (f < 2.1)].mean() == pytest.approx(0.25 * white, rel=0.3)
    assert pxx[f > 6.0].max() < 1e-3 * white


def test_sample_instants_fall_on_integration_steps():
    with pytest.raises(ValueError, match="divide"):
        TwinSpec(sample_rate_hz=50.0, dt_s=3e-3)
    assert TwinSpec(sample_rate_hz=200.0).integration_step_s == pytest.approx(1e-3)
    assert TwinSpec(sample_rate_hz=50.0, dt_s=2.5e-3).integration_step_s == pytest.approx(2.5e-3)


def test_seed_reproducibility_and_independent_streams():
    base = dict(duration_s=30.0, warmup_s=10.0)
    f1, t1 = make_record(TwinSpec(seed=1, **base))
    f2, _ = make_record(TwinSpec(seed=1, **base))
    f3, t3 = make_record(TwinSpec(seed=2, **base))
    pd.testing.assert_frame_equal(f1, f2)
    assert not np.allclose(f1["torque_on_bit_Nm"], f3["torque_on_bit_Nm"])
    # Changing a noise level does not change the physics (separate random streams).
    _, t4 = make_record(TwinSpec(seed=1, torque_noise_Nm=5.0, **base))
    pd.testing.assert_frame_equal(t1.signals, t4.signals)


# ---------------------------------------------------------------------------------------------
# Hooks
# ---------------------------------------------------------------------------------------------


def test_torque_modifier_once_per_revolution_line():
    def once_per_rev(state):
        return 1.0 + 0.05 * math.sin(state["angle"]), 0.0

    spec = TwinSpec(duration_s=90.0, warmup_s=30.0, torque_modifier=once_per_rev, seed=3)
    frame, truth = make_record(spec)
    s = truth.signals
    angle = s["bit_angle_rad"].to_numpy()
    base = law_torque(s["bit_speed_rad_s"], s["bit_accel_rad_s2"], truth.law, s["eta"])
    ratio = s["torque_on_bit_Nm"].to_numpy() / base - 1.0
    # tob = tob_law * factor exactly (the modifier acts inside the implicit solve).
    np.testing.assert_allclose(ratio, 0.05 * np.sin(angle), atol=1e-5)
    # The measured torque, resampled on the bit angle, shows a line at order 1.
    grid = np.arange(angle[0], angle[-1], 2 * np.pi / 64)
    resampled = np.interp(grid, angle, frame["torque_on_bit_Nm"].to_numpy())
    nrev = len(grid) // 64
    resampled = resampled[: nrev * 64]
    spectrum = np.abs(np.fft.rfft(resampled - resampled.mean())) / len(resampled)
    orders = np.fft.rfftfreq(len(resampled), 1.0 / 64)
    line = spectrum[np.argmin(np.abs(orders - 1.0))]
    neighbours = spectrum[(np.abs(orders - 1.0) > 0.1) & (np.abs(orders - 1.0) < 0.5)]
    assert line > 10 * np.median(neighbours)
    # Without the modifier there is no such line.
    frame0, truth0 = make_record(TwinSpec(duration_s=90.0, warmup_s=30.0, seed=3))
    angle0 = truth0.signals["bit_angle_rad"].to_numpy()
    grid0 = np.arange(angle0[0], angle0[-1], 2 * np.pi / 64)[: nrev * 64]
    res0 = np.interp(grid0, angle0, frame0["torque_on_bit_Nm"].to_numpy())
    spec0 = np.abs(np.fft.rfft(res0 - res0.mean())) / len(res0)
    assert spec0[np.argmin(np.abs(orders - 1.0))] < 0.2 * line


def test_torque_modifier_depending_on_acceleration_is_solved_implicitly():
    calls = {"n": 0}

    def with_accel(state):
        calls["n"] += 1
        # Extra torque proportional to WOB * speed plus a term in the acceleration: the loop
        # gain of the latter (40 kg m^2 * c ~ 0.3) adds to the hysteresis loop.
        return 1.0, 2e-4 * state["wob_N"] * state["w"] + 40.0 * state["a"]

    spec = TwinSpec(duration_s=30.0, warmup_s=20.0, torque_modifier=with_accel, seed=4)
    _, truth = make_record(spec)
    s = truth.signals
    base = law_torque(s["bit_speed_rad_s"], s["bit_accel_rad_s2"], truth.law, s["eta"])
    extra = 2e-4 * s["wob_N"] * s["bit_speed_rad_s"] + 40.0 * s["bit_accel_rad_s2"]
    assert np.abs(extra).max() > 300.0  # the hook is not negligible
    np.testing.assert_allclose(s["torque_on_bit_Nm"], base + extra, atol=0.1)
    assert calls["n"] > 0


def test_torque_modifier_step_at_depth_changes_the_dynamics():
    def step_at_depth(state):
        return (1.3 if state["depth_m"] > 5200.05 else 1.0), 0.0

    spec = dict(duration_s=40.0, warmup_s=20.0, seed=5, **QUIET)
    _, plain = make_record(TwinSpec(**spec))
    _, stepped = make_record(TwinSpec(torque_modifier=step_at_depth, **spec))
    s0, s1 = plain.signals, stepped.signals
    before = s1["depth_m"] < 5200.05
    # Same physics until the step (same seed), different after it.
    np.testing.assert_allclose(
        s1.loc[before, "bit_speed_rad_s"], s0.loc[before, "bit_speed_rad_s"], atol=1e-4
    )
    assert np.abs(s1.loc[~before, "bit_speed_rad_s"] - s0.loc[~before, "bit_speed_rad_s"]).max() > 1


def test_measurement_modifier_delays_a_channel():
    delay = 0.2

    def delay_speed(t, channels):
        return {"bit_speed_rad_s": np.interp(t - delay, t, channels["bit_speed_rad_s"])}

    spec = TwinSpec(duration_s=60.0, warmup_s=20.0, measurement_modifier=delay_speed, **QUIET)
    frame, truth = make_record(spec)
    measured = frame["bit_speed_rad_s"].to_numpy()
    true = truth.signals["bit_speed_rad_s"].to_numpy()
    lags = np.arange(-20, 21)
    err = [np.mean((measured[30:-30] - np.roll(true, k)[30:-30]) ** 2) for k in lags]
    assert lags[int(np.argmin(err))] / 50.0 == pytest.approx(delay)
    # The truth signals are the physical ones, before the modifier.
    np.testing.assert_allclose(
        frame["torque_on_bit_Nm"], truth.signals["torque_on_bit_Nm"], atol=1e-12
    )


# ---------------------------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------------------------


def test_cache_reuses_records(tmp_path, monkeypatch):
    monkeypatch.setenv("DRILLID_TWIN_CACHE", str(tmp_path))
    spec = TwinSpec(duration_s=20.0, warmup_s=10.0, seed=13)
    frame, truth = make_record(spec)
    files = list(tmp_path.glob("twin_*.pkl"))
    assert len(files) == 1 and not list(tmp_path.glob(".twin_*"))
    # Poison the stored record: a second call must return the cached object, not recompute.
    with files[0].open("rb") as fh:
        cached_frame, cached_truth = pickle.load(fh)
    cached_frame.loc[0, "wob_N"] = -1.0
    with files[0].open("wb") as fh:
        pickle.dump((cached_frame, cached_truth), fh)
    again, _ = make_record(TwinSpec(duration_s=20.0, warmup_s=10.0, seed=13))
    assert again.loc[0, "wob_N"] == -1.0
    # A different spec is a different entry; a spec with callables is never cached.
    make_record(TwinSpec(duration_s=20.0, warmup_s=10.0, seed=14))
    make_record(
        TwinSpec(duration_s=20.0, warmup_s=10.0, seed=13, torque_modifier=lambda s: (1.0, 0.0))
    )
    assert len(list(tmp_path.glob("twin_*.pkl"))) == 2
    pd.testing.assert_frame_equal(frame.iloc[1:], again.iloc[1:])
    assert truth.law == PAPER_LAW and truth.psd == {**PAPER_PSD, "eta_scale": 1.0}


# ---------------------------------------------------------------------------------------------
# Independence
# ---------------------------------------------------------------------------------------------


def test_generator_shares_no_code_with_drillid():
    folder = Path(gen.__file__).parent
    for path in (folder / "generator.py", folder / "__init__.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n.split(".")[0] == "drillid" for n in names), (path, names)
    # And importing it does not pull drillid in indirectly.
    code = (
        "import sys, tests.twins.generator; "
        "sys.exit(any(m.split('.')[0] == 'drillid' for m in sys.modules))"
    )
    root = folder.parent.parent
    assert subprocess.run([sys.executable, "-c", code], cwd=root, check=False).returncode == 0
