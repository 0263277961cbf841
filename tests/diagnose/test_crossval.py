"""Blocked cross-validation: folds, correlation time, significance rule, weighted fits."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.data.prepared import prepare_data
from drillid.diagnose.crossval import (
    CVScore,
    block_folds,
    compare_scores,
    correlation_time,
    required_folds,
)
from drillid.diagnose.fitting import FitOutcome, WeightedLawProblem
from drillid.errors import ConfigError
from drillid.identify.policy import held_fixed
from drillid.model.law import BitRockLaw
from drillid.synth import law_record


def test_blocks_are_contiguous_equal_and_gapped() -> None:
    time = np.arange(0.0, 600.0, 0.1)
    folds = block_folds(time, 5, gap_s=5.0)
    assert len(folds) == 5
    covered = np.zeros(time.size, dtype=int)
    for fold in folds:
        covered += fold.test
        assert fold.end_s - fold.start_s == pytest.approx(time[-1] / 5)
        test_times = time[fold.test]
        assert test_times.max() - test_times.min() == pytest.approx(119.9, abs=0.11)
        # No training sample within the gap of the test block.
        train_times = time[fold.train]
        distance = np.minimum(np.abs(train_times - fold.start_s), np.abs(train_times - fold.end_s))
        inside = (train_times >= fold.start_s) & (train_times <= fold.end_s)
        assert not inside.any()
        assert distance.min() > 5.0 - 1e-9
    assert np.all(covered == 1)


def test_bad_fold_settings_are_refused() -> None:
    time = np.arange(0.0, 100.0, 0.1)
    with pytest.raises(ConfigError, match="n_folds"):
        block_folds(time, 1)
    with pytest.raises(ConfigError, match="half a block"):
        block_folds(time, 5, gap_s=15.0)


def test_correlation_time_of_an_ar1_process() -> None:
    # AR(1) x_k = phi x_{k-1} + e_k has autocorrelation phi^k; integral time
    # dt (1/2 + phi / (1 - phi)).
    rng = np.random.default_rng(3)
    phi, dt, n = 0.9, 0.02, 200_000
    noise = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = noise[0]
    for k in range(1, n):
        x[k] = phi * x[k - 1] + noise[k]
    expected = dt * (0.5 + phi / (1 - phi))
    assert correlation_time(x, dt) == pytest.approx(expected, rel=0.1)


def _score(mse: list[float]) -> CVScore:
    outcome = FitOutcome({}, 0.0, "Solve_Succeeded", True)
    return CVScore(np.array(mse), np.full(len(mse), 100), [], outcome, 1.0)


def test_significance_rule() -> None:
    base = _score([1.0, 1.0, 1.0, 1.0, 1.0])
    assert required_folds(5) == 4
    # 10 % better in 4 of 5 folds: significant.
    good = compare_scores(base, _score([0.9, 0.9, 0.9, 0.9, 1.0]))
    assert good["significant"] and good["folds_improved"] == 4
    assert good["improvement"] == pytest.approx(0.08)
    # A large gain carried by one block only: not significant.
    lucky = compare_scores(base, _score([0.3, 1.0, 1.01, 1.0, 1.0]))
    assert lucky["improvement"] > 0.1 and not lucky["significant"]
    # Consistent but below the 2 % threshold: not significant.
    small = compare_scores(base, _score([0.99] * 5))
    assert not small["significant"]


def test_weighted_fit_recovers_the_law_from_a_wrong_start() -> None:
    law = BitRockLaw.named("paper")
    truth = {**law.parameters.defaults(), "b0": -3000.0, "b2": 2.0, "beta1": 0.2}
    frame = law_record(law, truth, duration=200.0, seed=5, noise_fraction=0.002,
                       eta_psd=None)
    prepared = prepare_data(frame, [])
    # The exponents are held at the truth: with them free the paper's law has a flat ridge
    # (b2, b3, b4, b5 trade off) that says nothing about the weighted fit itself.
    fixed = {**held_fixed(law, frame), "b3": 0.38, "b4": 0.78, "b5": 1.1}
    start = {**truth, "b0": -2000.0, "b2": 3.0, "beta1": 0.05, "beta2": 5.0}
    problem = WeightedLawProblem(law, prepared, fixed, scale_values=start)
    outcome = problem.solve([start])
    assert outcome.success
    assert outcome.values["b0"] == pytest.approx(-3000.0, rel=0.05)
    assert outcome.values["beta1"] == pytest.approx(0.2, rel=0.15)
    # A fold (weights zero on the first half) still fits the same law.
    weights = (prepared.time[prepared.used] > 100.0).astype(float)
    half = problem.solve([outcome.z], weights=weights, fold=True)
    assert half.values["b0"] == pytest.approx(-3000.0, rel=0.08)
