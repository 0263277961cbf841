"""Tests of the PSD models (Eq. 15 of the paper)."""

from __future__ import annotations

import math

import casadi
import numpy as np
import pytest
from scipy import integrate

from drillid.errors import ConfigError
from drillid.model.psd import (
    PSD_MODELS,
    BandLimitedWhitePSD,
    PaperPSD,
    get_psd_model,
    psd_from_dict,
)

PRINTED = {"f0": 0.27, "A0": -7.6, "a": -3.13, "b": -11.67}


def quadrature_variance(model: PaperPSD) -> float:
    """Integral of S on [0, f0] and [f0, inf) by adaptive quadrature (not the class formula)."""
    flat, _ = integrate.quad(lambda f: float(model(f)), 0.0, model.f0, epsabs=0.0, epsrel=1e-12)
    tail, _ = integrate.quad(
        lambda f: float(model(f)), model.f0, np.inf, epsabs=0.0, epsrel=1e-12, limit=200
    )
    return flat + tail


@pytest.mark.parametrize(
    "values",
    [PRINTED, {"f0": 0.5, "A0": -5.0, "a": -1.5, "b": -6.0}, {**PRINTED, "scale": 5.0}],
)
def test_analytic_variance_matches_quadrature(values: dict[str, float]) -> None:
    model = PaperPSD(**values)
    assert model.variance() == pytest.approx(quadrature_variance(model), rel=1e-6)


def test_printed_parameters_give_one_point_four_percent() -> None:
    # Formula written out here, not taken from the class.
    expected = math.exp(-7.6) * 0.27 + math.exp(-11.67) * 0.27 ** (1 - 3.13) / (3.13 - 1)
    model = PaperPSD(**PRINTED)
    assert model.variance() == pytest.approx(expected, rel=1e-12)
    assert model.std() == pytest.approx(0.0141, rel=0.02)
    assert PaperPSD().values == {**PRINTED, "scale": 1.0}  # defaults are the paper's


def test_branches_meet_at_f0_with_natural_log() -> None:
    model = PaperPSD(**PRINTED)
    below = model.log_psd([model.f0 * (1 - 1e-9)])[0]
    above = model.log_psd([model.f0])[0]
    assert below == pytest.approx(-7.6)
    assert abs(above - below) < 0.05  # with log10 the gap would be ~4.7
    assert abs(model.continuity_gap()) < 0.05
    continuous = PaperPSD.continuous(-7.6, -3.13, -11.67)
    assert abs(continuous.continuity_gap()) < 1e-12
    assert continuous.f0 == pytest.approx(math.exp((-7.6 + 11.67) / -3.13), rel=1e-12)


def test_scale_multiplies_standard_deviation() -> None:
    base, scaled = PaperPSD(**PRINTED), PaperPSD(**PRINTED, scale=5.0)
    assert scaled.std() == pytest.approx(5.0 * base.std(), rel=1e-12)
    f = np.array([0.0, 0.1, 0.27, 1.0, 10.0])
    np.testing.assert_allclose(scaled(f), 25.0 * base(f), rtol=1e-12)


def test_values_at_known_frequencies() -> None:
    model = PaperPSD(**PRINTED)
    np.testing.assert_allclose(model([0.0, 0.1]), math.exp(-7.6), rtol=1e-12)
    assert model(1.0) == pytest.approx(math.exp(-11.67), rel=1e-12)
    assert model(2.0) == pytest.approx(math.exp(-3.13 * math.log(2.0) - 11.67), rel=1e-12)


def test_casadi_expression_matches_numpy() -> None:
    model = PaperPSD(**PRINTED, scale=2.0)
    log_f = casadi.SX.sym("log_f")
    theta = casadi.SX.sym("theta", len(PaperPSD.PARAMETERS))
    function = casadi.Function("log_psd", [log_f, theta], [PaperPSD.log_psd_casadi(log_f, theta)])
    for f in (0.01, 0.2, 0.27, 0.5, 3.0, 40.0):
        value = float(function(math.log(f), model.vector()))
        assert value == pytest.approx(float(model.log_psd([f])[0]), abs=1e-12)


def test_parameters_carry_metadata() -> None:
    parameters = PaperPSD().parameters
    assert parameters.names == ["f0", "A0", "a", "b", "scale"]
    for name in ("f0", "A0", "a", "b"):
        assert "Eq. (15)" in parameters[name].citation
    assert parameters["f0"].unit == "Hz"
    assert parameters["f0"].lower > 0.0


def test_round_trip_and_registry() -> None:
    model = PaperPSD(f0=0.3, A0=-7.0, a=-2.5, b=-10.0, scale=3.0)
    assert psd_from_dict(model.to_dict()) == model
    assert PaperPSD.from_values({"a": -2.0}).values["a"] == -2.0
    assert PSD_MODELS["paper"] is PaperPSD
    assert get_psd_model("band_limited_white") is BandLimitedWhitePSD
    with pytest.raises(ConfigError, match="known: band_limited_white, paper"):
        get_psd_model("kolmogorov")


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"f0": 0.0}, "f0 must be > 0"),
        ({"f0": -1.0}, "f0 must be > 0"),
        ({"A0": math.nan}, "must be finite"),
        ({"b": math.inf}, "must be finite"),
        ({"scale": 0.0}, "scale must be > 0"),
        ({"a": "steep"}, "must be a number"),
        ({"a": -20.0}, "outside its bounds"),
    ],
)
def test_invalid_values_are_config_errors(values: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        PaperPSD(**values)  # type: ignore[arg-type]


def test_unknown_parameter_is_rejected() -> None:
    with pytest.raises(ConfigError, match="unknown"):
        PaperPSD.from_values({"slope": -3.0})


def test_divergent_variance_is_an_error() -> None:
    model = PaperPSD(a=-0.8)
    assert np.all(np.isfinite(model([0.1, 1.0, 10.0])))  # the PSD itself is fine
    with pytest.raises(ConfigError, match="infinite"):
        model.variance()


def test_negative_frequencies_are_rejected() -> None:
    with pytest.raises(ConfigError, match="one-sided"):
        PaperPSD()([-1.0])


def test_band_limited_white() -> None:
    model = BandLimitedWhitePSD(level=2e-4, f_cut=4.0)
    np.testing.assert_allclose(model([0.0, 3.9, 4.0, 10.0]), [2e-4, 2e-4, 0.0, 0.0], rtol=1e-12)
    assert model.variance() == pytest.approx(8e-4)
    with pytest.raises(ConfigError, match="level must be > 0"):
        BandLimitedWhitePSD(level=0.0)
