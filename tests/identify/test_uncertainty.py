"""HAC and block-bootstrap standard errors against AR(1) cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.errors import FitError
from drillid.identify.uncertainty import (
    block_bootstrap_weights,
    bootstrap_covariance,
    hac_covariance,
    integrated_autocorrelation_time,
)

RHO = 0.9


def ar1(n: int, rng: np.random.Generator, rho: float = RHO) -> np.ndarray:
    """Stationary AR(1) with unit marginal variance."""
    shocks = rng.normal(0.0, np.sqrt(1.0 - rho**2), n)
    x = np.empty(n)
    x[0] = rng.normal()
    for i in range(1, n):
        x[i] = rho * x[i - 1] + shocks[i]
    return x


def analytic_mean_variance(n: int, rho: float = RHO) -> float:
    # Var(mean) of a stationary AR(1) with unit variance, large n: (1 + rho) / (1 - rho) / n.
    return (1.0 + rho) / (1.0 - rho) / n


def test_hac_standard_error_of_a_mean_matches_the_ar1_formula():
    rng = np.random.default_rng(0)
    n = 40_000
    y = ar1(n, rng)
    estimate = hac_covariance(np.ones((n, 1)), y - y.mean())
    truth = np.sqrt(analytic_mean_variance(n))
    assert estimate.std_errors[0] == pytest.approx(truth, rel=0.2)
    iid = np.sqrt(estimate.details["iid_covariance"][0, 0])
    # The iid formula is too small by sqrt(19) = 4.4 for rho = 0.9.
    assert estimate.std_errors[0] / iid > 3.0


def test_integrated_autocorrelation_time_of_ar1():
    rng = np.random.default_rng(1)
    y = ar1(50_000, rng)
    # tau = 1/2 + rho / (1 - rho) = 9.5 samples for rho = 0.9.
    assert integrated_autocorrelation_time(y) == pytest.approx(9.5, rel=0.15)


@pytest.mark.parametrize("with_gaps", [False, True])
def test_hac_coverage_of_a_regression_with_ar1_errors(with_gaps):
    # 300 independent records; the 95 % interval of the slope should cover the truth in about
    # 95 % of them. Band [0.90, 0.99]: binomial sd at n = 300 is 0.013, so a correct method
    # fails with probability < 1e-3, while the iid formula (coverage ~0.45 here) cannot pass.
    rng = np.random.default_rng(2)
    n, covered, covered_iid = 2000, 0, 0
    x = np.linspace(-1.0, 1.0, n)
    keep = np.ones(n, dtype=bool)
    if with_gaps:
        # Stick-like holes: drop 40 samples out of every 100.
        keep = (np.arange(n) % 100) < 60
    positions = np.flatnonzero(keep)
    design = np.column_stack([np.ones(n), x])[keep]
    for _ in range(300):
        y = 2.0 + 0.5 * x + ar1(n, rng)
        beta, *_ = np.linalg.lstsq(design, y[keep], rcond=None)
        residual = y[keep] - design @ beta
        estimate = hac_covariance(design, residual, positions, n_grid=n)
        error = estimate.std_errors[1]
        covered += abs(beta[1] - 0.5) < 1.96 * error
        covered_iid += abs(beta[1] - 0.5) < 1.96 * np.sqrt(
            estimate.details["iid_covariance"][1, 1])
    assert 0.90 <= covered / 300 <= 0.99
    assert covered_iid / 300 < 0.7


def test_block_bootstrap_weights_have_the_record_length():
    rng = np.random.default_rng(3)
    counts = block_bootstrap_weights(1000, 37, 50, rng)
    assert counts.shape == (50, 1000)
    assert np.all(counts.sum(axis=1) == 1000)
    # Circular blocks draw every sample equally often on average.
    assert counts.mean() == pytest.approx(1.0)
    assert abs(counts[:, :50].mean() - counts[:, 450:500].mean()) < 0.25


def test_block_bootstrap_standard_error_of_a_mean():
    rng = np.random.default_rng(4)
    n = 20_000
    y = ar1(n, rng)

    def refit(weights):
        return np.array([np.sum(weights * y) / np.sum(weights)])

    estimate = bootstrap_covariance(refit, y - y.mean(), np.arange(n), n, n_replicates=300,
                                    seed=5)
    assert estimate.std_errors[0] == pytest.approx(np.sqrt(analytic_mean_variance(n)), rel=0.25)


def test_bad_shapes_raise_fit_error():
    with pytest.raises(FitError, match="do not match"):
        hac_covariance(np.ones((10, 2)), np.ones(9))
    with pytest.raises(FitError, match="cannot determine"):
        hac_covariance(np.ones((2, 2)), np.ones(2))
