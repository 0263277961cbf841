"""The bit-rock law against an independent numpy implementation of Eq. (11)-(12)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw

PAPER = dict(b0=-3478.0, b1=938.0, b2=2.56, b3=0.38, b4=0.78, b5=1.1, beta1=0.14, beta2=10.6)


def reference_tob(w, a, p=PAPER, hysteresis=True):
    """Eq. (11)-(12) written out independently; torque on bit = -T."""
    w = np.asarray(w, dtype=float)
    positive = np.clip(w, 0.0, None)
    speed_term = p["b2"] * positive ** p["b4"] / (1 + p["b3"] * positive ** p["b5"])
    factor = 1 + p["beta1"] * np.tanh(p["beta2"] * np.asarray(a)) if hysteresis else 1.0
    return -p["b0"] * (np.tanh(p["b1"] * w) + speed_term * factor)


def test_paper_law_matches_eq_11_12():
    law = BitRockLaw.named("paper")
    w = np.array([0.01, 0.5, 1.0, 5.0, 12.6, 20.0, 27.0])
    a = np.array([0.0, 3.0, -3.0, 0.05, -0.05, 10.0, -10.0])
    np.testing.assert_allclose(law.evaluate(w, a), reference_tob(w, a), rtol=1e-12)


def test_base_law_has_no_hysteresis():
    law = BitRockLaw.named("base")
    assert "beta1" not in law.parameters
    w = np.array([1.0, 10.0])
    values = {k: v for k, v in PAPER.items() if not k.startswith("beta")}
    np.testing.assert_allclose(law.evaluate(w, [5.0, -5.0], values),
                               reference_tob(w, 0.0, hysteresis=False), rtol=1e-12)


def test_hysteresis_loop_is_bounded_by_one_plus_minus_beta1():
    law = BitRockLaw.named("paper")
    w = 10.0
    coulomb = -PAPER["b0"] * np.tanh(PAPER["b1"] * w)
    up = law.evaluate([w], [100.0])[0] - coulomb
    down = law.evaluate([w], [-100.0])[0] - coulomb
    assert up / down == pytest.approx((1 + 0.14) / (1 - 0.14), rel=1e-9)


def test_negative_speed_meets_coulomb_torque_only_and_is_continuous():
    law = BitRockLaw.named("paper")
    w = np.array([-2.0, -0.1, -1e-4])
    tob = law.evaluate(w, 0.0)
    np.testing.assert_allclose(tob, -PAPER["b0"] * np.tanh(PAPER["b1"] * w), rtol=1e-12)
    assert np.all(tob < 0)  # opposes the backward motion
    assert abs(law.evaluate([0.0], [0.0])[0]) < 1e-2  # continuous through zero (N m)


def test_derivatives_are_finite_at_zero_and_negative_speed():
    law = BitRockLaw.named("paper")
    w, a, t, channels, p = law.symbols()
    tob = law.expression(w, a, t, channels, p)
    gradient = ca.Function("g", [w, a, p], [ca.gradient(tob, ca.vertcat(w, a, p))])
    for speed in (-1.0, 0.0, 1e-12):
        values = np.asarray(gradient(speed, 0.0, law.vector())).ravel()
        assert np.all(np.isfinite(values)), speed


def test_bad_names_and_values():
    with pytest.raises(ConfigError, match="unknown law"):
        BitRockLaw.named("quadratic")
    with pytest.raises(ConfigError, match="unknown effect"):
        BitRockLaw.named("paper", ["telepathy"])
    with pytest.raises(ConfigError, match="outside its bounds"):
        BitRockLaw.named("paper").vector({"beta1": 2.0})
    with pytest.raises(ConfigError, match="unknown parameter"):
        BitRockLaw.named("base").vector({"beta1": 0.1})
