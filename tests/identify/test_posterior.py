"""Posterior of the law's and the PSD's parameters: likelihood, draws file, sampler."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from drillid.errors import ConfigError, DataError
from drillid.identify.posterior import AdjustedLikelihood, Posterior
from drillid.model.draws import MIN_DRAWS, PSD_COLUMNS, ParameterDraws, read_draws
from drillid.model.params_io import ModelParameters


def _numerical_hessian(function, x, step=1e-4):
    k = x.size
    hessian = np.zeros((k, k))
    for i in range(k):
        for j in range(k):
            e_i, e_j = np.eye(k)[i] * step, np.eye(k)[j] * step
            hessian[i, j] = (function(x + e_i + e_j) - function(x + e_i - e_j)
                             - function(x - e_i + e_j) + function(x - e_i - e_j)) / (4 * step**2)
    return hessian


def test_the_adjusted_likelihood_has_the_sandwich_curvature():
    # Linear regression with AR(1) errors: the naive curvature X'X / s2 understates the
    # covariance; the adjusted likelihood's curvature must be the inverse of the sandwich
    # (X'X)^-1 X' S X (X'X)^-1, computed here from the AR(1) covariance S itself.
    n, rho, s2 = 400, 0.9, 1.0
    t = np.linspace(0, 1, n)
    design = np.column_stack([np.ones(n), t, t**2])
    lags = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    correlated = s2 * rho**lags
    xtx = design.T @ design
    sandwich = np.linalg.solve(xtx, design.T @ correlated @ design) @ np.linalg.inv(xtx)
    y = design @ np.array([1.0, -2.0, 0.5])
    centre = np.linalg.solve(xtx, design.T @ y)

    def log_likelihood(beta):
        r = y - design @ beta
        return -0.5 * float(r @ r) / s2

    adjusted = AdjustedLikelihood(log_likelihood, centre, xtx / s2, sandwich)
    curvature = -_numerical_hessian(adjusted, centre)
    assert np.allclose(curvature, np.linalg.inv(sandwich), rtol=1e-4)
    assert adjusted(centre) == pytest.approx(0.0, abs=1e-12)
    # The naive curvature is far sharper (the correlation length is ~19 samples).
    assert np.trace(xtx / s2) > 5 * np.trace(np.linalg.inv(sandwich))


def _draws(n=MIN_DRAWS, law=None, **changes):
    law = law or ModelParameters.paper().law
    values = law.parameters.defaults()
    row = {**values, "f0": 0.27, "A0": -7.6, "a": -3.13, "b": -11.67}
    frame = pd.DataFrame([row] * n)
    for name, value in changes.items():
        frame[name] = value
    return ParameterDraws(frame, {"method": {"law": "laplace"}, "converged": True})


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_draws_files_round_trip_with_their_diagnostics(tmp_path, suffix):
    draws = _draws(25)
    draws.frame["b0"] = np.linspace(-3600, -3400, 25)
    path = draws.write(tmp_path / f"draws{suffix}")
    again = read_draws(path, ModelParameters.paper().law)
    assert again.n == 25 and again.converged
    names = ModelParameters.paper().law.parameters.names
    assert list(again.frame.columns) == [*names, *PSD_COLUMNS]
    assert np.array_equal(again.frame["b0"].to_numpy(), draws.frame["b0"].to_numpy())
    assert again.metadata["method"] == {"law": "laplace"}


def test_bad_draws_files_name_the_column_or_the_count(tmp_path):
    law = ModelParameters.paper().law
    with pytest.raises(DataError, match="at least 20"):
        _draws(5).check(law)
    with pytest.raises(DataError, match="draw 3 has a non-finite b3"):
        bad = _draws()
        bad.frame.loc[3, "b3"] = math.nan
        bad.check(law)
    with pytest.raises(DataError, match="wob_gain.*not parameters"):
        _draws(wob_gain=1.0).check(law)
    with pytest.raises(DataError, match="no column for the law parameter.*beta2"):
        ParameterDraws(_draws().frame.drop(columns=["beta2"])).check(law)
    with pytest.raises(DataError, match="f0, A0"):
        ParameterDraws(_draws().frame.drop(columns=["f0", "A0"])).check(law)
    with pytest.raises(ConfigError, match=".csv or .parquet"):
        _draws().write(tmp_path / "draws.txt")
    (tmp_path / "text.csv").write_text("b0,b1\nx,y\n")
    with pytest.raises(DataError, match="non-numeric"):
        read_draws(tmp_path / "text.csv")


@pytest.mark.parametrize(("settings", "message"), [
    ({"n_draws": 5}, "at least 20 draws"),
    ({"method": "nuts"}, "not one of"),
    ({"walkers": 2}, "walkers"),
])
def test_posterior_settings_are_checked_in_fit(settings, message):
    with pytest.raises(ConfigError, match=message):
        Posterior(**settings).fit(None, None)


def test_a_psd_without_covariance_is_held_and_said_so():
    # The real lab record's PSD band determines no covariance: the law's posterior is still
    # drawn, the PSD's columns hold its fit, and the output names why.
    from types import SimpleNamespace

    from drillid.identify import posterior as module

    law = ModelParameters.paper().law
    block = module.Block("law", ["x"], np.zeros(1), np.eye(1), lambda x: -0.45 * float(x @ x),
                         lambda x: True, lambda x: {**law.parameters.defaults(),
                                                    "b0": float(x[0])})
    original = module.law_block
    module.law_block = lambda fit: block
    try:
        fit = SimpleNamespace(law_=law)
        psd = SimpleNamespace(covariance_=None,
                              params_={"f0": 0.3, "A0": -7.0, "a": -3.0, "b": -11.0})
        posterior = Posterior(40, method="laplace").fit(fit, psd)
    finally:
        module.law_block = original
    frame = posterior.draws_.frame
    assert frame["b0"].std() > 0.5 and (frame["a"] == -3.0).all()
    assert posterior.method_["psd"] == "held" and posterior.converged_
    assert "does not determine" in posterior.not_drawn_["a"]
    assert any("psd: not drawn" in w for w in posterior.warnings_)
