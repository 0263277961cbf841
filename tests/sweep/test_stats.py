"""Sweep statistics against published values, analytic cases and fixed-seed simulations."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from drillid.errors import SweepError
from drillid.sweep.stats import (
    convergence_function,
    crossing_speed,
    gamma_matrix,
    summarize,
    wilson_interval,
)


@pytest.mark.parametrize(
    ("successes", "trials", "low", "high"),
    [  # Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (Wilson score, no correction)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_matches_published_values(successes, trials, low, high):
    lower, upper = wilson_interval(successes, trials)
    assert lower == pytest.approx(low, abs=6e-5)
    assert upper == pytest.approx(high, abs=6e-5)


def test_wilson_interval_covers_at_its_nominal_level():
    """Fixed-seed binomial experiment: 95 % intervals at p = 0.05, n = 100 cover the truth in
    93-97 % of 4000 trials (the Wilson interval's coverage there is about 95-96 %)."""
    rng = np.random.default_rng(20240601)
    counts = rng.binomial(100, 0.05, size=4000)
    covered = [lo <= 0.05 <= hi for lo, hi in (wilson_interval(int(k), 100) for k in counts)]
    assert 0.93 <= np.mean(covered) <= 0.97


def test_wilson_interval_edge_cases():
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    assert wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(SweepError):
        wilson_interval(11, 10)


def test_convergence_function_analytic():
    """gamma_i(w) = c_i sqrt(w): int_a^b gamma_i^2 dw = c_i^2 (b^2 - a^2) / 2, which the
    trapezoidal rule integrates exactly (the integrand is linear)."""
    omegas = np.arange(6.0, 28.0)
    c = np.array([0.1, 0.3, 0.2, 0.5])
    gamma = c[:, None] * np.sqrt(omegas)[None, :]
    expected = np.cumsum(c**2) / np.arange(1, 5) * (27.0**2 - 6.0**2) / 2
    np.testing.assert_allclose(convergence_function(gamma, omegas), expected, rtol=1e-12)


def test_convergence_function_needs_matching_shapes():
    with pytest.raises(SweepError, match="shape"):
        convergence_function(np.ones((3, 4)), [1.0, 2.0, 3.0])
    with pytest.raises(SweepError, match=">= 2 speeds"):
        convergence_function(np.ones((3, 1)), [1.0])


def test_crossing_speed_linear_and_outside_the_range():
    omegas = [10.0, 20.0, 30.0]
    speed, _ = crossing_speed(omegas, [0.5, 0.25, 0.0], 0.05)
    assert speed == pytest.approx(28.0)  # 0.25 - (w - 20) * 0.025 = 0.05
    speed, note = crossing_speed(omegas, [0.9, 1.0, 1.0], 0.05)
    assert speed is None and "above" in note
    speed, note = crossing_speed(omegas, [0.0, 0.0, 0.0], 0.05)
    assert speed is None and "never" in note


def _table(rows):
    return pd.DataFrame(rows, columns=["omega_index", "omega", "sample", "status", "gamma",
                                       "n_stick"])


def test_summarize_counts_failures_and_exceedances():
    rows = [(0, 6.0, j, "ok", g, 0) for j, g in enumerate([0.2, 0.6, 0.7, 0.4])]
    rows.append((0, 6.0, 4, "blow-up", math.nan, 0))
    rows += [(1, 7.0, j, "ok", 0.1, 1) for j in range(5)]
    summary = summarize(_table(rows), [6.0, 7.0], threshold=0.5)
    first, second = summary.iloc[0], summary.iloc[1]
    assert (first["n"], first["n_failed"], first["p_exceed"]) == (4, 1, 0.5)
    assert first["gamma_mean"] == pytest.approx(0.475)
    assert (first["p_exceed_low"], first["p_exceed_high"]) == wilson_interval(2, 4)
    assert (second["p_exceed"], second["stick_fraction"]) == (0.0, 1.0)


def test_summarize_quantiles_of_a_uniform_sample():
    """5 and 95 % quantiles of 20000 fixed-seed uniform draws are 0.05 and 0.95 to within
    4 standard errors (sqrt(p (1 - p) / n) = 0.0015)."""
    gamma = np.random.default_rng(5).uniform(size=20000)
    table = _table([(0, 6.0, j, "ok", g, 0) for j, g in enumerate(gamma)])
    row = summarize(table, [6.0]).iloc[0]
    assert row["gamma_q05"] == pytest.approx(0.05, abs=0.006)
    assert row["gamma_q95"] == pytest.approx(0.95, abs=0.006)


def test_gamma_matrix_keeps_complete_samples_only():
    rows = [(i, 6.0 + i, j, "ok", 0.1 * (i + j), 0) for i in range(3) for j in range(3)]
    rows[4] = (1, 7.0, 1, "failed", math.nan, 0)  # sample 1 fails at the second speed
    matrix = gamma_matrix(_table(rows), 3)
    np.testing.assert_allclose(matrix, [[0.0, 0.1, 0.2], [0.2, 0.3, 0.4]])
