"""The shared law-fit NLP (drillid.identify.problem) against closed-form and numerical truth."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.lawfit import LawFit
from drillid.identify.problem import (
    EXPONENT_GAP,
    LawProblem,
    LawSamples,
    normalising_scales,
)
from drillid.model.law import BitRockLaw
from drillid.synth import law_record

#: Eq. (11) of the paper with its printed values, written out here independently of the code.
PAPER = {"b0": -3478.0, "b1": 938.0, "b2": 2.56, "b3": 0.38, "b4": 0.78, "b5": 1.1}


def eq11_unit(speed: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """Eq. (11) torque per unit ``b0``: tob = b0 * f(w) with the sign convention tob > 0."""
    return -(np.tanh(p["b1"] * speed)
             + p["b2"] * speed ** p["b4"] / (1.0 + p["b3"] * speed ** p["b5"]))


def linear_case(seed: int = 0, n: int = 400) -> tuple[BitRockLaw, LawSamples, np.ndarray]:
    """Base law with only b0 free: the model is b0 * f(w), linear in the unknown."""
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.5, 25.0, n)
    f = eq11_unit(speed, PAPER)
    # Torque = law times a noisy factor, so the fit does not pass through every sample.
    torque = PAPER["b0"] * f * (1.0 + 0.1 * rng.standard_normal(n))
    samples = LawSamples(speed, np.zeros(n), np.arange(n) * 0.02, torque)
    return BitRockLaw.named("base"), samples, f


def fixed_but_b0() -> dict[str, float]:
    return {k: v for k, v in PAPER.items() if k != "b0"}


@pytest.mark.parametrize("hessian", ["exact", "gauss_newton"])
def test_single_free_parameter_matches_the_closed_form(hessian: str) -> None:
    law, samples, f = linear_case()
    problem = LawProblem(law, samples, fixed_but_b0(), hessian=hessian)
    expected = float(np.sum(samples.torque * f) / np.sum(f**2))
    # A start a factor 3 off the answer.
    solution = problem.solve(problem.z_of({"b0": expected / 3.0}))
    assert solution.success
    assert problem.values_of(solution.z)["b0"] == pytest.approx(expected, rel=1e-7)
    # The objective is half the mean squared residual in RMS-torque units.
    residual = samples.torque - expected * f
    rms = np.sqrt(np.mean(samples.torque**2))
    assert solution.objective == pytest.approx(0.5 * np.mean((residual / rms) ** 2), rel=1e-7)


def test_weights_select_and_weigh_samples() -> None:
    law, samples, f = linear_case(seed=1)
    n = samples.n
    torque = samples.torque.copy()
    torque[n // 2:] *= 3.0  # a second half that would pull b0 far off if it counted
    samples = LawSamples(samples.speed, samples.acceleration, samples.time, torque)
    problem = LawProblem(law, samples, fixed_but_b0())
    start = problem.z_of({"b0": -1000.0})
    first_half = np.r_[np.ones(n // 2), np.zeros(n - n // 2)]
    selected = problem.values_of(problem.solve(start, first_half).z)["b0"]
    keep = slice(0, n // 2)
    assert selected == pytest.approx(np.sum(torque[keep] * f[keep]) / np.sum(f[keep] ** 2),
                                     rel=1e-7)
    # General weights: b0 = sum(v T f) / sum(v f^2); their overall scale does not matter.
    weights = np.random.default_rng(2).uniform(0.0, 5.0, n)
    weighted = problem.values_of(problem.solve(start, 7.0 * weights).z)["b0"]
    assert weighted == pytest.approx(np.sum(weights * torque * f) / np.sum(weights * f**2),
                                     rel=1e-7)
    unweighted = problem.values_of(problem.solve(start).z)["b0"]
    assert unweighted == pytest.approx(np.sum(torque * f) / np.sum(f**2), rel=1e-7)
    assert abs(selected / unweighted - 1.0) > 0.3  # the selection really changed the answer


def test_a_bound_holds_the_solution() -> None:
    law, samples, f = linear_case(seed=3)
    expected = float(np.sum(samples.torque * f) / np.sum(f**2))
    # b0 < 0, so 1.2 * b0 lies below the answer and the box (-1e7, 1.2 b0) excludes it.
    upper = 1.2 * expected
    problem = LawProblem(law, samples, fixed_but_b0(), bounds={"b0": (-1e7, upper)})
    assert problem.upper[0] * problem.scales[0] == pytest.approx(upper)
    # The objective is convex in b0, so the constrained optimum is the bound itself.
    solution = problem.solve(problem.z_of({"b0": 2.0 * expected}))
    assert solution.success
    assert problem.values_of(solution.z)["b0"] == pytest.approx(upper, rel=1e-6)


def test_exponent_order_is_enforced() -> None:
    # Data made with b4 > b5 (not allowed by Eq. 11): the fit must keep b5 - b4 >= the gap.
    law = BitRockLaw.named("base")
    rng = np.random.default_rng(4)
    speed = rng.uniform(0.5, 25.0, 300)
    wrong = {**PAPER, "b4": 1.3, "b5": 0.6}
    torque = wrong["b0"] * eq11_unit(speed, wrong)
    samples = LawSamples(speed, np.zeros(speed.size), np.zeros(speed.size), torque)
    fixed = {k: PAPER[k] for k in ("b0", "b1", "b2", "b3")}
    problem = LawProblem(law, samples, fixed)
    values = problem.values_of(problem.solve(problem.z_of(PAPER)).z)
    # Ipopt relaxes constraints by 1e-8 (bound_relax_factor).
    assert values["b5"] - values["b4"] >= EXPONENT_GAP - 1e-7


def jacobian_case() -> tuple[LawProblem, np.ndarray]:
    # The paper's law with hysteresis and a viscous term (a torque parameter not in N m).
    law = BitRockLaw.named("paper", ["viscous"])
    rng = np.random.default_rng(5)
    n = 200
    speed = rng.uniform(0.5, 25.0, n)
    acceleration = rng.normal(0.0, 5.0, n)
    values = {**law.parameters.defaults(), "viscous_coefficient": 120.0}
    torque = law.evaluate(speed, acceleration, values) * (1.0 + 0.05 * rng.standard_normal(n))
    samples = LawSamples(speed, acceleration, np.arange(n) * 0.02, torque)
    problem = LawProblem(law, samples, {"b1": 938.0}, scale_values=values)
    # A point that is not the start of the scaling (every z away from 1).
    z = problem.z_of(values) * rng.uniform(0.8, 1.2, len(problem.free))
    return problem, z


def test_jacobian_matches_central_differences() -> None:
    problem, z = jacobian_case()
    analytic = problem.jacobian(z)
    assert analytic.shape == (problem.n, len(problem.free))
    step = 1e-6
    for k, name in enumerate(problem.free_names):
        dz = np.zeros_like(z)
        dz[k] = step
        numeric = (problem.model(z + dz) - problem.model(z - dz)) / (2.0 * step)
        column = analytic[:, k]
        scale = max(float(np.max(np.abs(column))), 1e-12)
        assert np.max(np.abs(column - numeric)) <= 1e-6 * scale, name


def test_model_is_the_law_in_physical_units() -> None:
    # values <-> z and the torque unit: model(z) * torque_scale is the law evaluated with
    # values_of(z). A viscous coefficient (N m s/rad) must enter in its own unit.
    problem, z = jacobian_case()
    values = problem.values_of(z)
    samples = problem.samples
    direct = problem.law.evaluate(samples.speed, samples.acceleration, values, samples.time)
    assert np.allclose(problem.model(z) * problem.torque_scale, direct, rtol=1e-12, atol=0.0)
    assert np.allclose(problem.z_of(values), z, rtol=1e-14, atol=0.0)
    assert np.allclose(problem.residual(z) * problem.torque_scale, samples.torque - direct,
                       rtol=0.0, atol=1e-9 * problem.torque_scale)


def test_lawfit_recovers_a_viscous_coefficient() -> None:
    # Twin experiment: the record is made with a known viscous term; the fit starts from the
    # effect's default (50), not the truth (200).
    law = BitRockLaw.named("paper", ["viscous"])
    truth = {**law.parameters.defaults(), "viscous_coefficient": 200.0}
    record = law_record(law, truth, duration=200.0, seed=4, eta_psd=None,
                        noise_fraction=0.002)
    # b0 and b2 trade off (correlation 0.996 on this record), so b2 is held with the shape.
    fixed = {k: truth[k] for k in ("b1", "b2", "b3", "b4", "b5", "beta1", "beta2")}
    fit = LawFit(law, fixed=fixed, starts=1).fit(record)
    assert fit.params_["viscous_coefficient"] == pytest.approx(200.0, rel=0.1)
    assert fit.params_["b0"] == pytest.approx(truth["b0"], rel=0.05)
    used = fit.data_.used
    predicted_rmse = np.sqrt(np.mean((fit.predict()[used] - fit.data_.torque[used]) ** 2))
    assert predicted_rmse == pytest.approx(fit.fit_rmse_Nm_, rel=1e-6)


def test_scaling_rules() -> None:
    law = BitRockLaw.named("paper", ["stiction", "sensor_lag"])
    values = {**law.parameters.defaults(), "stiction_gain": 0.0, "lag_tau": 0.0, "b0": -0.5}
    names = ["b0", "b2", "stiction_gain", "lag_tau"]
    start = normalising_scales(law, names, values, 1000.0, "start")
    assert start.tolist() == [0.5, 2.56, 1.0, 1.0]
    guarded = normalising_scales(law, names, values, 1000.0, "guarded")
    # b0 floored at 1e-3 RMS torque, a zero torque at 0.1 RMS, a zero lag at a tenth of its
    # bound range (-0.2, 0.2).
    assert guarded == pytest.approx([1.0, 2.56, 100.0, 0.04])
    with pytest.raises(ConfigError, match="scaling rule"):
        normalising_scales(law, names, values, 1000.0, "median")  # type: ignore[arg-type]


def test_bad_input_is_refused_with_a_clear_error() -> None:
    law, samples, _ = linear_case(n=50)
    problem = LawProblem(law, samples, fixed_but_b0())
    z0 = problem.z_of({"b0": -3000.0})
    with pytest.raises(FitError, match="shape"):
        problem.solve(z0, np.ones(samples.n + 1))
    with pytest.raises(FitError, match=">= 0"):
        problem.solve(z0, -np.ones(samples.n))
    with pytest.raises(FitError, match="positive sum"):
        problem.solve(z0, np.zeros(samples.n))
    with pytest.raises(ConfigError, match="hessian"):
        problem.solve(z0, hessian="newton")  # type: ignore[arg-type]
    with pytest.raises(FitError, match="nothing to fit"):
        LawProblem(law, samples, PAPER)
    with pytest.raises(FitError, match="not parameters"):
        LawProblem(law, samples, {**fixed_but_b0(), "b9": 1.0})
    with pytest.raises(ConfigError, match="bounds"):
        LawProblem(law, samples, fixed_but_b0(), bounds={"b9": (0.0, 1.0)})
    with pytest.raises(ConfigError, match="torque_scale"):
        LawProblem(law, samples, fixed_but_b0(), torque_scale=-1.0)
    speed = samples.speed.copy()
    speed[3] = np.nan
    with pytest.raises(DataError, match="non-finite speed"):
        LawSamples(speed, samples.acceleration, samples.time, samples.torque)
    with pytest.raises(DataError, match="one length"):
        LawSamples(samples.speed[:-1], samples.acceleration, samples.time, samples.torque)
    with pytest.raises(DataError, match="wob_N"):
        LawProblem(BitRockLaw.named("paper", ["wob_coupling"]), samples, {"b1": 938.0})
    zero = LawSamples(samples.speed, samples.acceleration, samples.time, 0.0 * samples.torque)
    with pytest.raises(DataError, match="zero"):
        LawProblem(law, zero, fixed_but_b0())
