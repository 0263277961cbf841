"""Tests of the PSD identification (Eq. 14, Eq. 15, Fig. 6): twin experiments with fixed seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillid.errors import DataError, FitError
from drillid.identify.psdfit import PSDFit, eta_from_torque, welch_psd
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
    assert fit.initial_ == FAR_START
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


def test_guess_is_a_usable_start() -> None:
    truth = PaperPSD()
    eta = GaussianProcess(truth, dt=1.0 / RATE, duration=4000.0).sample(3)
    estimate = welch_psd(eta, RATE)
    start = PSDFit().guess(estimate.frequencies[2:], estimate.psd[2:])
    assert set(start) == {"A0", "a", "b"}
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
    assert estimate.bin_correlation[1] == pytest.approx(4.0 / 9.0, rel=1e-6)
    # Observed scatter of log PSD matches the chi2(dof) prediction (trigamma(dof/2)).
    from scipy.special import polygamma

    predicted = math.sqrt(float(polygamma(1, estimate.dof / 2)))
    assert np.std(np.log(psd[10:-10])) == pytest.approx(predicted, rel=0.15)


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
