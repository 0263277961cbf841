"""Twin experiments for the law fit: recovery, stick exclusion, coverage, failures."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from drillid.bench.reference import law_curve_error
from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.lawfit import LawFit
from drillid.identify.psdfit import PSDFit
from drillid.identify.spectrum import welch_psd
from drillid.model.effects import Effect, register_effect
from drillid.model.effects.base import parameter
from drillid.model.law import BitRockLaw
from drillid.parameters import ParameterSet
from drillid.synth import law_record

LAW = BitRockLaw.named("paper")
TRUTH = LAW.parameters.defaults()


@pytest.fixture(scope="module")
def realistic_fit():
    # 300 s at 50 Hz with eta (paper PSD), 0.5 % torque noise, 0.02 rad/s speed noise and a
    # 5-sample moving average; the acceleration is estimated from the noisy speed.
    frame = law_record(LAW, TRUTH, duration=300.0, seed=3)
    return frame, LawFit(starts=FAR_START).fit(frame)


#: A start far from the truth in every shape parameter (b0 then follows from the data).
FAR_START = [{"b2": 1.2, "b3": 0.9, "b4": 0.5, "b5": 1.6, "beta1": 0.3, "beta2": 3.0}]


def test_twin_recovers_the_law_from_a_start_that_is_not_the_answer(realistic_fit):
    frame, fit = realistic_fit
    start = fit.starts_[0]["values"]
    for name in ("b0", "b2", "b3", "b4", "b5", "beta1", "beta2"):
        assert abs(start[name] / TRUTH[name] - 1.0) > 0.2, name
    assert fit.ipopt_status_ == "Solve_Succeeded"
    for name in ("b0", "b2", "b3", "b4", "b5", "beta1"):
        error = fit.std_errors_[name]
        assert abs(fit.params_[name] - TRUTH[name]) < 4.0 * error, name
    # Stated tolerances (relative): b0, b2 are correlated at 0.999 and move together; b4 and
    # b5 trade off along the curve (standard errors about 10 % and 7 %).
    tolerance = {"b0": 0.3, "b2": 0.4, "b3": 0.15, "b4": 0.12, "b5": 0.08, "beta1": 0.1}
    for name, relative in tolerance.items():
        assert fit.params_[name] == pytest.approx(TRUTH[name], rel=relative), name
    # beta2 is NOT recovered from 50 Hz smoothed data: the switch tanh(beta2 a) lasts about
    # one sample at the speed peaks, shorter than the smoothing window. Fitted at the turning
    # points, the switch would follow the acceleration estimate's errors and come out softer;
    # they are left out (drillid.identify.preprocessing), and the fit says only that it is
    # sharp: beta2 on its upper bound, held there, with no standard error.
    assert fit.params_["beta2"] >= TRUTH["beta2"]
    assert fit.smoothing_.turning_points.n_masked > 0
    assert "beta2" in fit.held_flat_ and np.isnan(fit.std_errors_["beta2"])
    assert any("sharper than the record resolves" in w for w in fit.warnings_)
    # The torque curve is right on both branches (the default smoothing's goal: 1 %).
    assert law_curve_error(TRUTH, fit.params_) < 0.01
    # The torque prediction is right where it matters.
    law_torque = frame.attrs["law_torque"]
    used = fit.data_.used
    assert np.sqrt(np.mean((fit.predict()[used] - law_torque[used]) ** 2)) < 0.02 * np.sqrt(
        np.mean(law_torque[used] ** 2))
    # eta, sensor noise and smoothing give residuals of a few per cent of the torque.
    assert 0.005 < fit.fit_rmse_Nm_ / fit.torque_scale_Nm_ < 0.05


def test_stick_samples_are_excluded_and_do_not_matter(realistic_fit):
    frame, fit = realistic_fit
    stick = frame.attrs["stick"]
    assert not np.any(fit.data_.used & stick)
    assert fit.n_samples_masked_ >= stick.sum()
    assert fit.data_.reasons["stick_or_near_stick"] >= stick.sum() * 0.9
    # Same record with a wildly different stick torque (set by the string, 3x): same fit.
    # The margin must cover the 5-sample smoothing, which leaks stick torque into the first
    # and last two slip samples.
    other = law_record(LAW, TRUTH, duration=300.0, seed=3, stick_torque_factor=3.0)
    assert not np.allclose(other["torque_on_bit_Nm"], frame["torque_on_bit_Nm"])
    fit = LawFit(starts=FAR_START, margin_s=0.1).fit(frame)
    refit = LawFit(starts=FAR_START, margin_s=0.1).fit(other)
    for name in fit.free_:
        assert refit.params_[name] == pytest.approx(fit.params_[name], rel=1e-3), name


def test_fit_reports_correlation_and_identifiability(realistic_fit):
    _, fit = realistic_fit
    assert list(fit.correlation_.index) == fit.free_
    assert np.allclose(np.diag(fit.correlation_.to_numpy()), 1.0)
    # In the paper's coordinates b0 and b2 are nearly degenerate; in the fit coordinates (the
    # two amplitudes -b0 and -b0 b2) they are not, and no warning is raised about them.
    assert fit.correlation_.loc["b0", "b2"] > 0.99
    assert abs(fit.fit_correlation_.loc["coulomb_Nm", "speed_Nm"]) < fit.correlation_.loc[
        "b0", "b2"]
    assert not any("b0 and b2" in w for w in fit.warnings_)
    assert fit.condition_number_ < 1e8
    assert np.isnan(fit.std_errors_["b1"]) and fit.params_["b1"] == TRUTH["b1"]
    summary = fit.summary()
    for key in ("parameters", "std_errors", "fit_rmse_Nm", "n_samples_used", "n_samples_masked",
                "ipopt_status"):
        assert key in summary


@pytest.mark.slow
def test_standard_errors_cover_the_truth_at_about_the_nominal_rate():
    # 30 twins (different eta, noise and cycles). The acceleration is given exactly and the
    # speed is noise-free, so the only errors are in the torque (eta, correlated over seconds,
    # plus white noise): the setting the standard errors are for. Errors in the speed bias
    # beta2 (see the recovery test), which no standard error covers.
    # Band: for 30 seeds the binomial sd of a 95 % coverage is 0.04, so [0.8, 1.0] per
    # parameter fails a correct method rarely (P < 1 %), while the iid formula (coverage
    # about 0.3-0.5 here) fails it.
    hits, hits_iid = [], []
    for seed in range(30):
        frame = law_record(LAW, TRUTH, duration=200.0, seed=100 + seed,
                           speed_noise_rad_s=0.0, smoothing_samples=1)
        frame["bit_acceleration_rad_s2"] = frame.attrs["true_acceleration"]
        fit = LawFit(starts=2).fit(frame)
        errors = np.array([fit.std_errors_[n] for n in fit.free_])
        iid = np.sqrt(np.diag(fit.uncertainty_.details["iid_covariance"]))
        deviation = np.abs([fit.params_[n] - TRUTH[n] for n in fit.free_])
        hits.append(deviation < 1.96 * errors)
        hits_iid.append(deviation < 1.96 * iid)
    coverage = np.mean(hits, axis=0)
    assert np.all(coverage >= 0.8), dict(zip(LAW.parameters.names[2:], coverage, strict=False))
    assert 0.85 <= np.mean(hits) <= 1.0
    assert np.mean(hits_iid) < 0.75


def test_psd_of_eta_is_recovered_end_to_end():
    # Law fit, eta = T / T_law - 1 (Eq. 14), Welch and the Eq. (15) fit. No stick (eta is then
    # defined everywhere) and a small sensor noise (a white floor would flatten the tail).
    frame = law_record(LAW, TRUTH, duration=1000.0, seed=7, stick=False,
                       noise_fraction=2e-4, speed_noise_rad_s=0.0, smoothing_samples=1)
    frame["bit_acceleration_rad_s2"] = frame.attrs["true_acceleration"]
    fit = LawFit(starts=1).fit(frame)
    eta = fit.eta()
    assert np.isfinite(eta).all()
    psd = PSDFit(f_max=3.0).fit_series(eta, 50.0)
    assert psd.params_["f0"] == pytest.approx(0.27, rel=0.3)
    assert psd.params_["A0"] == pytest.approx(-7.6, abs=0.4)
    assert psd.params_["a"] == pytest.approx(-3.13, abs=0.5)
    # Independent check: the same spectrum from the true eta.
    true_psd = welch_psd(frame.attrs["eta"], 50.0)
    band = (true_psd.frequencies > 0.05) & (true_psd.frequencies < 0.2)
    fitted_level = np.exp(psd.params_["A0"])
    assert np.median(true_psd.psd[band]) == pytest.approx(fitted_level, rel=0.5)


def test_ipopt_failure_is_a_fit_error_with_status_and_hints():
    frame = law_record(LAW, TRUTH, duration=60.0, seed=1)
    with pytest.raises(FitError, match="Maximum_Iterations_Exceeded.*Hints"):
        LawFit(max_iter=1, starts=2).fit(frame)


def test_bad_inputs_give_clear_errors():
    frame = law_record(LAW, TRUTH, duration=60.0, seed=1)
    with pytest.raises(DataError, match="torque_on_bit_Nm"):
        LawFit().fit(frame.drop(columns=["torque_on_bit_Nm"]))
    with pytest.raises(ConfigError, match="unknown parameter"):
        LawFit(fixed={"b9": 1.0}).fit(frame)
    with pytest.raises(ConfigError, match="b4 < b5"):
        LawFit(fixed={"b4": 1.2, "b5": 1.1}).fit(frame)
    with pytest.raises(ConfigError, match="unknown law"):
        LawFit(law="nonsense").fit(frame)
    with pytest.raises(ConfigError, match="target"):
        LawFit(target="everything").fit(frame)


def test_base_law_and_mean_cycle_target():
    base = BitRockLaw.named("base")
    truth = base.parameters.defaults()
    # Identical cycles (fixed peak and durations): the mean cycle is then the cycle itself and
    # the law must come back. With cycles of different amplitude the phase average of torque
    # is not the law at the averaged speed (measured: b0 off by 40 %), which is why "slip"
    # is the default target.
    frame = law_record(base, truth, duration=200.0, seed=5, peak_speed_range=(20, 20),
                       slip_range_s=(5.0, 5.0), stick_range_s=(2.0, 2.0))
    fit = LawFit(law="base", target="mean_cycle").fit(frame)
    assert "beta1" not in fit.params_
    assert fit.n_target_points_ < 200  # slip bins of the mean cycle
    assert fit.ipopt_status_ in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # b0 and b2 are correlated at 0.999 and ~140 bins cannot pin them separately: check the
    # law itself over the slip speeds instead of single parameters.
    speed = np.linspace(4.0, 19.0, 50)  # few bins below 4 rad/s (the bit accelerates fast)
    assert np.allclose(fit.predict(speed), base.evaluate(speed, 0.0, truth), rtol=0.03)


class WobScale(Effect):
    """Test effect: torque proportional to a power of the weight on bit.

    Registered only by the ``wob_scale_effect`` fixture, never at import: a registration left
    in the process-global registry would be an extra candidate in every later diagnosis.
    """

    name = "test_wob_scale"
    summary = "test only: torque scales with (wob / 1000 N)^k"
    requires = ("wob_N",)
    parameters = ParameterSet.of([parameter("k", "1", 0.0, -3.0, 3.0, "test", "exponent")])

    def torque_scale(self, inputs, p):
        return (inputs.channels["wob_N"] / 1000.0) ** p["k"]


@pytest.fixture
def wob_scale_effect(effect_registry) -> str:
    """``WobScale`` registered for one test; ``effect_registry`` unregisters it afterwards."""
    register_effect(WobScale)
    return WobScale.name


def test_effects_with_channels_are_fitted_like_the_base_parameters(wob_scale_effect):
    law = BitRockLaw.named("paper", [wob_scale_effect])
    assert law.channels == ["wob_N"]
    frame = law_record(LAW, TRUTH, duration=200.0, seed=9)
    rng = np.random.default_rng(9)
    wob = 1000.0 + 300.0 * np.sin(2 * np.pi * frame["time_s"] / 47.0) + rng.normal(0, 5, len(frame))
    frame["wob_N"] = wob
    frame["torque_on_bit_Nm"] *= (wob / 1000.0) ** 0.7
    fit = LawFit(law).fit(frame)
    assert fit.params_["test_wob_scale_k"] == pytest.approx(0.7, abs=4 * max(
        fit.std_errors_["test_wob_scale_k"], 0.01))
    assert fit.params_["test_wob_scale_k"] == pytest.approx(0.7, abs=0.1)
    with pytest.raises(DataError, match="wob_N"):
        LawFit(law).fit(frame.drop(columns=["wob_N"]))


def test_predict_and_unfitted_errors():
    with pytest.raises(FitError, match="not fitted"):
        LawFit().predict(np.array([1.0]))
    frame = law_record(LAW, TRUTH, duration=60.0, seed=2)
    fit = LawFit(starts=1).fit(frame)
    speed = np.array([5.0, 10.0])
    assert np.allclose(fit.predict(speed, 0.0), LAW.evaluate(speed, 0.0, fit.params_))
    assert isinstance(fit.data_.frame, pd.DataFrame)


@pytest.mark.slow
def test_polishing_on_every_sample_keeps_the_screened_optimum(tmp_path):
    """A long record is fitted from every start on a subset of its samples (screening), and the
    best is polished on all of them. On this 600-s sticking twin (the CYCLES benchmark's) that
    best rests on a bound (beta2 = 500, the hysteresis a step); Ipopt's default bound push
    moved it, and the polish ended 12 times above its start's objective on every sample, with
    b2 = b3 = beta1 = 0, while reporting success. Polished as the warm start it is, its
    objective stays that of the screened optimum."""
    from drillid.identify.calibration import calibrate_file
    from drillid.resources import FIELD_STRING, resource_path
    from drillid.synth import write_record

    truth = {"b2": 2.0, "b3": 2.0, "b4": 0.3, "b5": 1.1}
    data, _ = write_record(tmp_path / "twin.csv", None, law_values=truth, duration=600.0,
                           seed=5)
    fit = calibrate_file(data, string=resource_path(FIELD_STRING))["fit"]
    screened = min(s["objective"] for s in fit.starts_ if s["stage"] == "screen")
    polished = [s for s in fit.starts_ if s["stage"] == "full"]
    assert len(polished) == 1  # the record is long enough to be screened
    assert fit.objective_ <= 1.05 * screened
    assert fit.params_["b2"] > 0.5 and fit.params_["beta1"] > 0.05  # not the collapsed law
