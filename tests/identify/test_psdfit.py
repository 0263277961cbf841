"""Tests of the PSD identification (Eq. 14, Eq. 15, Fig. 6): twin experiments with fixed seeds.

Twins with sensor noise work on eta directly: a realization of the paper's PSD plus white noise
``torque_noise / T`` (T = 7 kN m, a field torque), at 50 Hz, which is what the noise does to
``eta = T_measured / T_law - 1``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from drillid.errors import DataError, FitError
from drillid.identify.psdfit import PSDFit
from drillid.identify.spectrum import eta_from_torque, welch_psd
from drillid.model.gaussian import GaussianProcess, realization_seed
from drillid.model.psd import PaperPSD

#: A start far from every truth below (checked in the tests).
FAR_START = {"A0": -3.0, "a": -1.5, "b": -6.0}
#: Tolerances: about 4 standard deviations of each estimate over 30 twin fits of a 4000 s
#: record at 20 Hz (empirical stds: A0 0.058, a 0.016, b 0.015, f0 2.2 %).
TOLERANCE = {"A0": 0.25, "a": 0.07, "b": 0.07, "f0_relative": 0.1}
RATE = 20.0


def twin_fit(truth: PaperPSD, seed: int) -> PSDFit:
    eta = GaussianProcess(truth, dt=1.0 / RATE, duration=4000.0).sample(realization_seed(seed))
    shift = 2.0 * math.log(truth.scale)
    expected = {"A0": truth.A0 + shift, "a": truth.a, "b": truth.b + shift}
    for name, value in expected.items():
        assert abs(FAR_START[name] - value) > TOLERANCE[name]  # the start is not the answer
    return PSDFit(f_max=5.0, initial=FAR_START).fit_series(eta, RATE)


@pytest.mark.parametrize(
    "truth",
    [PaperPSD(), PaperPSD(scale=5.0), PaperPSD.continuous(A0=-5.0, a=-2.5, b=-8.5)],
    ids=["paper", "paper_scale5", "steeper_break"],
)
def test_twin_experiment_recovers_parameters(truth: PaperPSD) -> None:
    fit = twin_fit(truth, seed=17)
    shift = 2.0 * math.log(truth.scale)  # scale**2 multiplies S: A0 and b move by 2 ln scale
    expected = {"A0": truth.A0 + shift, "a": truth.a, "b": truth.b + shift}
    for name, value in expected.items():
        assert abs(fit.params_[name] - value) < TOLERANCE[name], (name, fit.params_)
        # The reported standard errors are consistent with the actual error.
        assert abs(fit.params_[name] - value) < 4.0 * fit.std_errors_[name], name
    assert fit.params_["f0"] == pytest.approx(truth.f0, rel=TOLERANCE["f0_relative"])
    assert fit.model_.f0 == fit.params_["f0"]
    assert fit.model_.std() == pytest.approx(truth.std(), rel=0.1)
    assert fit.ipopt_status_ == "Solve_Succeeded"
    assert fit.r2_loglog_ > 0.95
    assert fit.rmse_loglog_ < 0.4  # Welch scatter with ~34 dof is ~0.25 in log
    assert {name: fit.initial_[name] for name in FAR_START} == FAR_START
    # No sensor noise in this twin: the floor stays far below the spectrum at the band's top.
    assert fit.noise_psd_ < 0.05 * fit.model_psd_[-1]
    # Everything a Fig. 6 plot needs.
    assert fit.frequencies_.shape == fit.psd_.shape == fit.model_psd_.shape
    assert fit.frequencies_[-1] <= 5.0 and fit.frequencies_[0] > 0.0
    assert fit.frequencies_all_.shape == fit.psd_all_.shape


def test_noise_free_spectrum_is_recovered_exactly() -> None:
    truth = PaperPSD.continuous(A0=-7.6, a=-3.13, b=-11.67)
    frequencies = np.geomspace(0.005, 5.0, 300)
    fit = PSDFit(f_max=5.0, initial=FAR_START).fit(frequencies, truth(frequencies))
    for name in ("A0", "a", "b"):
        assert fit.params_[name] == pytest.approx(truth.values[name], abs=2e-3)
    assert fit.params_["f0"] == pytest.approx(truth.f0, rel=1e-2)
    assert fit.rmse_loglog_ < 2e-3
    # Clean data: the noise floor sits on its lower bound and is reported as such.
    assert fit.noise_at_bound_ and fit.noise_psd_ == 0.0
    assert math.isnan(fit.noise_psd_std_error_)
    assert fit.summary()["noise"]["at_lower_bound"] is True


def test_guess_is_a_usable_start() -> None:
    truth = PaperPSD()
    eta = GaussianProcess(truth, dt=1.0 / RATE, duration=4000.0).sample(3)
    estimate = welch_psd(eta, RATE)
    start = PSDFit().guess(estimate.frequencies[2:], estimate.psd[2:])
    assert set(start) == {"A0", "a", "b", "noise_psd"}
    assert abs(start["a"] - truth.a) < 0.5
    fit = PSDFit().fit_series(eta, RATE)  # default start is the guess
    assert abs(fit.params_["a"] - truth.a) < TOLERANCE["a"]


def test_welch_is_one_sided_density_with_dof() -> None:
    rng = np.random.default_rng(0)
    white = rng.standard_normal(2**16)
    estimate = welch_psd(white, 10.0)
    frequencies, psd = estimate  # unpacks
    # One-sided density of unit white noise at 10 Hz: 2 / fs = 0.2 per Hz.
    assert np.mean(psd[1:-1]) == pytest.approx(0.2, rel=0.02)
    assert estimate.segment_length == 2**13  # largest power of two <= N / 8
    assert estimate.n_segments == 15
    assert estimate.dof == pytest.approx(2 * 15 / 1.056, rel=0.02)  # Welch (1967), Hann 50 %
    # Observed scatter of log PSD matches the chi2(dof) prediction (trigamma(dof/2)).
    from scipy.special import polygamma

    predicted = math.sqrt(float(polygamma(1, estimate.dof / 2)))
    assert np.std(np.log(psd[10:-10])) == pytest.approx(predicted, rel=0.15)


def test_bin_correlation_matches_simulation() -> None:
    # The correlation of neighbouring log-PSD bins (used by the standard errors) against the
    # one observed over 300 white-noise records; the overlap of Hann segments raises it above
    # the single-segment 4/9.
    rng = np.random.default_rng(5)
    logs = np.array([np.log(welch_psd(rng.standard_normal(2**13), 1.0).psd[8:-8])
                     for _ in range(300)])
    logs -= logs.mean(axis=0)
    observed = [np.mean(logs[:, : logs.shape[1] - m] * logs[:, m:]) / np.mean(logs**2)
                for m in range(1, 3)]
    predicted = welch_psd(rng.standard_normal(2**13), 1.0).bin_correlation
    assert predicted[1] == pytest.approx(observed[0], abs=0.02)
    assert predicted[1] > 4.0 / 9.0 + 0.01
    assert predicted[2] == pytest.approx(observed[1], abs=0.02)


def test_eta_from_torque() -> None:
    law = np.array([4.0, 5.0, -8.0])
    eta = eta_from_torque(law * np.array([1.1, 0.9, 1.0]), law)
    np.testing.assert_allclose(eta, [0.1, -0.1, 0.0], atol=1e-12)
    with pytest.raises(DataError, match="near zero"):
        eta_from_torque([1.0, 2.0, 3.0], [5.0, 1e-9, 5.0])
    with pytest.raises(DataError, match="shape"):
        eta_from_torque([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(DataError, match="NaN"):
        eta_from_torque([1.0, math.nan], [1.0, 2.0])


def test_constant_and_short_series_are_data_errors() -> None:
    with pytest.raises(DataError, match="constant"):
        PSDFit().fit_series(np.full(10_000, 0.01), RATE)
    with pytest.raises(DataError, match="at least"):
        PSDFit().fit_series(np.random.default_rng(1).standard_normal(100), RATE)
    with pytest.raises(DataError, match="bins in the band"):
        PSDFit(f_max=0.01).fit_series(np.random.default_rng(1).standard_normal(4096), RATE)
    with pytest.raises(DataError, match="strictly positive"):
        frequencies = np.linspace(0.01, 5.0, 100)
        PSDFit().fit(frequencies, np.where(frequencies < 1.0, 1e-4, 0.0))


def test_ipopt_failure_is_a_fit_error() -> None:
    frequencies = np.geomspace(0.005, 5.0, 200)
    psd = PaperPSD()(frequencies)
    with pytest.raises(FitError, match="Maximum_Iterations_Exceeded"):
        PSDFit(initial=FAR_START, max_iter=1).fit(frequencies, psd)
    with pytest.raises(FitError, match="initial values lack"):
        PSDFit(initial={"A0": -7.0}).fit(frequencies, psd)


# -- sensor noise ------------------------------------------------------------------------------
FIELD_RATE = 50.0
FIELD_TORQUE_NM = 7000.0
PAPER = PaperPSD()


def noisy_eta(torque_noise_nm: float, seed: int, duration: float = 1200.0) -> np.ndarray:
    """The paper's eta plus white torque noise seen through eta = T / T_law - 1."""
    eta = GaussianProcess(PAPER, dt=1.0 / FIELD_RATE, duration=duration).sample(
        realization_seed(seed))
    noise = np.random.default_rng([seed, 7]).normal(0.0, torque_noise_nm / FIELD_TORQUE_NM,
                                                   eta.size)
    return eta + noise


def test_noise_floor_is_fitted_with_honest_intervals() -> None:
    """Slope, noise level and 95 % interval coverage over 30 seeds at 30, 60 and 120 N m.

    Measured on these seeds (1200 s at 50 Hz): mean slope -3.12, -3.11, -3.10 (truth -3.13),
    spread 0.08, 0.10, 0.16; 95 % coverage of the slope 0.93, 0.93, 0.90, pooled over
    f0, A0, a, b and the levels 0.94. Over 100 other seeds: coverage 0.90-0.95 per parameter
    and level. (Without the floor: slope -2.4, -1.9, -1.4 and no coverage at all.)
    """
    truth = {"A0": PAPER.A0, "a": PAPER.a, "b": PAPER.b, "f0": PAPER.f0}
    hits = []
    for torque_noise in (30.0, 60.0, 120.0):
        slopes, level_hits = [], []
        for seed in range(30):
            fit = PSDFit().fit_series(noisy_eta(torque_noise, seed), FIELD_RATE,
                                      torque_law=FIELD_TORQUE_NM)
            slopes.append(fit.params_["a"])
            intervals = fit.intervals(0.95)
            level_hits.append([intervals[n][0] <= v <= intervals[n][1] for n, v in truth.items()])
            # The floor is reported in eta units and in N m, and recovers the sensor noise.
            assert not fit.noise_at_bound_
            assert fit.noise_std_Nm_ == pytest.approx(torque_noise, rel=0.25)
            assert fit.noise_std_ == pytest.approx(torque_noise / FIELD_TORQUE_NM, rel=0.25)
            assert fit.noise_psd_ == pytest.approx(
                2.0 * fit.noise_std_**2 / FIELD_RATE, rel=1e-9)
        slopes = np.array(slopes)
        assert abs(slopes.mean() - PAPER.a) < 0.1, torque_noise
        assert np.mean(np.abs(slopes - PAPER.a) < 0.3) >= 0.9, (torque_noise, slopes)
        coverage = np.mean(level_hits, axis=0)
        assert coverage[1] >= 0.8, (torque_noise, coverage)  # the slope, level by level
        hits += level_hits
    pooled = np.mean(hits)
    assert 0.88 <= pooled <= 0.99, np.mean(hits, axis=0)


def test_without_the_floor_the_slope_is_read_from_the_noise() -> None:
    # The problem the floor solves: at 60 N m the fit of Eq. (15) alone reads the white floor
    # above ~1.5 Hz as the tail, and its interval misses the truth by many standard errors.
    eta = noisy_eta(60.0, seed=3)
    alone = PSDFit(noise=False).fit_series(eta, FIELD_RATE)
    assert alone.params_["a"] > -2.5 and alone.noise_psd_ == 0.0
    assert abs(alone.params_["a"] - PAPER.a) > 5.0 * alone.std_errors_["a"]
    joint = PSDFit().fit_series(eta, FIELD_RATE)
    assert abs(joint.params_["a"] - PAPER.a) < 2.5 * joint.std_errors_["a"]
    # The eta model handed on (model_) holds no noise: its variance is the paper's, while the
    # floor alone has the variance of the 60 N m noise.
    assert joint.model_.variance() == pytest.approx(PAPER.variance(), rel=0.15)
    assert joint.noise_std_**2 == pytest.approx((60.0 / FIELD_TORQUE_NM) ** 2, rel=0.15)
    np.testing.assert_allclose(joint.total_psd_, joint.model_psd_ + joint.noise_psd_)


def test_smoothed_record_keeps_the_slope() -> None:
    # A 5-sample moving average at 50 Hz (drillid synth's window smoothing) rolls the floor off
    # above ~2 Hz; the default band (0.1 Nyquist and the roll-off check) keeps the slope.
    kernel = np.ones(5) / 5
    slopes, noise = [], []
    for seed in range(5):
        fit = PSDFit().fit_series(np.convolve(noisy_eta(60.0, seed), kernel, mode="same"),
                                  FIELD_RATE, torque_law=FIELD_TORQUE_NM)
        assert fit.band_[1] <= 2.5
        slopes.append(fit.params_["a"])
        noise.append(fit.noise_std_Nm_)
    assert np.mean(slopes) == pytest.approx(PAPER.a, abs=0.2)
    assert np.mean(noise) == pytest.approx(60.0, rel=0.15)


def test_rolloff_inside_the_default_band_lowers_it() -> None:
    # A zero-phase Butterworth low-pass at 1.5 Hz (order 4, run forward and backward) bends the
    # spectrum inside the default 2.5 Hz band: the check lowers the edge and says so.
    sos = scipy.signal.butter(4, 1.5, fs=FIELD_RATE, output="sos")
    slopes = []
    for seed in range(5):
        filtered = scipy.signal.sosfiltfilt(sos, noisy_eta(60.0, seed))
        fit = PSDFit().fit_series(filtered, FIELD_RATE)
        assert fit.band_[1] < 1.3, fit.band_note_
        assert "lowered to" in fit.band_note_ and "roll-off" in fit.band_note_
        slopes.append(fit.params_["a"])
    assert np.mean(slopes) == pytest.approx(PAPER.a, abs=0.3)
    # Without the check (a given f_max) the same record gives a much shallower tail.
    given = PSDFit(f_max=2.5).fit_series(filtered, FIELD_RATE)
    assert "give a lower f_max" in given.band_note_


def test_gaps_and_a_varying_torque_give_the_noise_in_newton_metres() -> None:
    # eta is defined on slip samples only (gaps bridged linearly, where there is no noise);
    # the law torque varies, so the noise in eta is e / T_law(t). The reported N m value must
    # still be the sensor's 80 N m.
    n = int(1200 * FIELD_RATE) + 1
    time = np.arange(n) / FIELD_RATE
    torque = 7000.0 + 2500.0 * np.sin(2.0 * np.pi * time / 6.0)
    eta = GaussianProcess(PAPER, dt=1.0 / FIELD_RATE, duration=1200.0).sample(11)
    measured = torque * (1.0 + eta) + np.random.default_rng(12).normal(0.0, 80.0, n)
    valid = (time % 6.0) < 4.5  # a quarter of the record "in stick"
    series = np.where(valid, measured / torque - 1.0, np.nan)
    fit = PSDFit().fit_series(series, FIELD_RATE, valid=valid, torque_law=torque)
    assert fit.used_fraction_ == pytest.approx(0.75, abs=0.01)
    assert fit.torque_level_Nm_ == pytest.approx(
        1.0 / math.sqrt(np.mean(torque[valid] ** -2.0)), rel=1e-12)
    assert fit.noise_std_Nm_ == pytest.approx(80.0, rel=0.15)
    summary = fit.summary()
    assert summary["noise"]["std_Nm"] == fit.noise_std_Nm_
    assert summary["noise"]["psd_per_hz"] == fit.noise_psd_ > 0.0
    assert set(summary["confidence_intervals_95"]) == {"f0", "A0", "a", "b"}
    with pytest.raises(DataError, match="same length"):
        PSDFit().fit_series(series, FIELD_RATE, valid=valid[:-1])
    with pytest.raises(DataError, match="non-zero"):
        PSDFit().fit_series(series, FIELD_RATE, valid=valid, torque_law=0.0)


def test_values_stay_inside_their_bounds() -> None:
    # A tail flatter than the slope's upper bound (-0.1): Ipopt ends on (or a hair beyond) the
    # bound; the answer is projected onto it and the model can be built.
    frequencies = np.linspace(0.01, 5.0, 500)
    psd = np.where(frequencies < 0.3, 1e-3, 1e-3 * (frequencies / 0.3) ** -0.02)
    for noise in (True, False):
        fit = PSDFit(noise=noise).fit(frequencies, psd)
        for parameter in PaperPSD.PARAMETERS:
            if parameter.name in fit.params_:
                value = fit.params_[parameter.name]
                assert parameter.lower <= value <= parameter.upper, parameter.name
        assert fit.noise_psd_ >= 0.0
        assert fit.model_.a == fit.params_["a"]
