"""Robust minimum speed: statistics, the search logic on known risk curves, and agreement with
a brute-force grid on the real model."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.stats
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.design.design_vector import DesignVectorStudy
from drillid.design.robust_speed import RobustSpeed, one_sided_bounds
from drillid.design.sampler import CommonRandomSampler
from drillid.errors import DesignError
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription

ROOT = Path(__file__).resolve().parents[2]


class KnownRiskSampler:
    """gamma_j(Omega) = 1 if u_j < P(Omega) else 0 with u_j uniform: common random numbers
    with an exactly known exceedance probability P(Omega)."""

    def __init__(self, probability, seed=0):
        self.probability = probability
        self.uniform = np.random.default_rng(seed).random(100_000)
        self.computed = 0
        self.failed = 0
        self.parameters = SimpleNamespace(values={"b0": -1.0})
        self._seen: dict = {}

    def gammas(self, omega, n, changes=None):
        scale = abs((changes or {}).get("b0", -1.0))
        key = (round(omega, 9), scale)
        self.computed += max(0, n - self._seen.get(key, 0))
        self._seen[key] = max(self._seen.get(key, 0), n)
        p = self.probability(omega, scale)
        return np.where(self.uniform[:n] < p, 1.0, 0.0)


def test_one_sided_wilson_bound_closed_form():
    # No exceedance: the upper bound is z^2 / (n + z^2).
    z = scipy.stats.norm.ppf(0.95)
    assert one_sided_bounds(0, 59, 0.95)[1] == pytest.approx(z**2 / (59 + z**2), rel=1e-12)
    low, high = one_sided_bounds(10, 100, 0.95)
    assert low < 0.1 < high
    # Coverage of the one-sided upper bound at p = 0.05, n = 200 is close to nominal.
    rng = np.random.default_rng(0)
    draws = rng.binomial(200, 0.05, 4000)
    covered = np.mean([one_sided_bounds(k, 200, 0.95)[1] >= 0.05 for k in draws])
    assert 0.92 <= covered <= 0.98


def falling(omega, scale=1.0):
    """P falls from 1 to 0 around 20.5 rad/s (the paper's answer), logistic width 0.5."""
    return 1 / (1 + math.exp((omega - 20.5) / 0.5))


def test_finds_the_boundary_of_a_falling_risk_with_fewer_realizations():
    sampler = KnownRiskSampler(falling)
    search = RobustSpeed(omega_range=(6, 27), resolution=0.125).fit(sampler)
    # The true speed where P = 0.05 (the answer needs the upper bound, so it lies above).
    true = 20.5 + 0.5 * math.log(1 / 0.05 - 1)
    assert search.status_ == "found"
    assert search.omega_star_low_ < search.omega_star_ <= search.omega_star_high_
    assert search.omega_star_high_ - search.omega_star_low_ <= 0.125 + 1e-9
    assert true - 0.25 <= search.omega_star_ <= true + 1.0
    assert search.realizations_ < search.grid_realizations_ / 5
    assert len(search.safe_intervals_) == 1 and search.safe_intervals_[0].end == 27


def test_rising_and_non_monotone_risk_give_several_intervals_or_none():
    def bump(omega, scale=1.0):  # safe below 9 and above 15, unsafe in between
        return 1.0 if 9.5 < omega < 14.5 else 0.0

    search = RobustSpeed(omega_range=(6, 20), resolution=0.25).fit(KnownRiskSampler(bump))
    assert [(round(i.start, 2), round(i.end, 2)) for i in search.safe_intervals_] == [
        (6.0, 9.5), (14.5, 20.0)]
    assert search.status_ == "range-start"
    assert "bottom of the searched range" in search.message()

    always = RobustSpeed(omega_range=(6, 27)).fit(KnownRiskSampler(lambda w, s: 0.5))
    assert always.status_ == "none" and always.omega_star_ is None
    assert "No speed" in always.message()


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"risk": 0.0}, "risk must lie strictly between 0 and 1"),
        ({"risk": 1.2}, "risk must lie strictly between 0 and 1"),
        ({"threshold": 0.0}, "threshold must be a positive"),
        ({"omega_range": (27, 6)}, "empty or reversed"),
        ({"omega_range": (6, 6)}, "empty or reversed"),
        ({"max_samples": 20}, "cannot certify"),
    ],
)
def test_bad_settings(settings, message):
    with pytest.raises(DesignError, match=message):
        RobustSpeed(**settings).fit(KnownRiskSampler(falling))


def test_design_vector_finds_the_analytic_optimum_and_names_active_constraints():
    # P rises with Omega and with the WOB scale, logit-linear (which the quadratic logistic
    # surrogate can represent): P = 0.05 on the line Omega = 10 - 4 (s - 1).
    def probability(omega, scale):
        logit = (omega - 10 + 4 * (scale - 1)) / 1.0 + math.log(0.05 / 0.95)
        return 1 / (1 + math.exp(-logit))

    sampler = KnownRiskSampler(probability)
    study = DesignVectorStudy(omega_range=(6, 14), scale_range=(0.6, 1.4), objective="max-rop",
                              gamma_max=10.0, grid=(7, 5), samples=200, verify_samples=200,
                              ridge=1e-3)
    study.fit(sampler)
    assert study.status_ == "optimal"
    assert any(name.startswith("risk") for name in study.active_constraints_)
    # On the boundary the product Omega s is largest at the Omega end of the box here.
    omega, scale = study.x_
    boundary = 10 - 4 * (scale - 1)
    assert omega == pytest.approx(boundary, abs=0.6)
    assert study.verification_["samples"] == 200


@pytest.mark.slow
def test_brute_force_grid_agrees_with_the_search_on_the_real_model():
    """Paper's law, short runs: the search's boundary bracket agrees with a full grid at the same
    resolution, using the same realizations.

    Near the boundary the estimated risk need not be monotone in Omega (with the realizations
    of the 20-ms step, one exceedance in 60 at 5.125 rad/s and none at 5.25), so the check is
    what the bisection guarantees: on the brute-force grid the bracket's lower end is safe, its
    upper end unsafe, one resolution apart, and no unsafe grid speed lies below the safe set's
    start."""
    parameters = ModelParameters.read(ROOT / "calibration" / "paper.toml")
    string = StringDescription.from_toml(ROOT / "calibration" / "field_string.toml")
    sampler = CommonRandomSampler(parameters, string, duration=300.0)
    search = RobustSpeed(omega_range=(4.5, 6.5), grid_step=0.5, resolution=0.125,
                         initial_samples=20, batch=20, max_samples=60).fit(sampler)
    used = search.realizations_
    grid = np.arange(4.5, 6.5 + 1e-9, 0.125)
    safe = []
    for omega in grid:
        gammas = sampler.gammas(float(omega), 60)
        high = one_sided_bounds(int(np.sum(gammas > 0.5)), 60, 0.95)[1]
        safe.append(high <= 0.05)
    assert safe[0] and not safe[-1]
    first_unsafe = grid[np.argmin(safe)]
    interval = search.safe_intervals_[0]
    assert interval.end_bracket is not None
    low, high = interval.end_bracket

    def at(omega: float) -> bool:
        return safe[int(round((omega - grid[0]) / 0.125))]

    assert at(low) and not at(high)
    assert high - low == pytest.approx(0.125)
    assert first_unsafe <= high + 1e-9
    assert used < len(grid) * 60


def test_cli_bad_input_and_empty_answer(tmp_path):
    runner = CliRunner()
    result = runner.invoke(cli, ["robust-speed", "--risk", "0"])
    assert result.exit_code == 2 and "risk must lie strictly" in result.output
    result = runner.invoke(cli, ["robust-speed", "--omega-range", "9:6"])
    assert result.exit_code == 2 and "empty or reversed" in result.output
    result = runner.invoke(cli, ["robust-speed", "--threshold", "-1"])
    assert result.exit_code == 2 and "threshold must be a positive" in result.output
    # Paper's law: every speed from 8 to 10 rad/s is unsafe: a clear "none" answer.
    out = tmp_path / "rs.json"
    result = runner.invoke(cli, ["robust-speed", "--omega-range", "8:10", "--duration", "300",
                                 "--workers", "1", "--json", str(out), "--report",
                                 str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "No speed in 8-10 rad/s" in result.output
    import json

    payload = json.loads(out.read_text())
    assert payload["omega_star"] is None and payload["safe_intervals"] == []
    assert (tmp_path / "risk_curve.png").exists()


class BistableSampler(KnownRiskSampler):
    """A known risk curve plus a bistable band: the realizations are safe there, but the
    deterministic model ends in stick-slip from rest and in steady rotation after a kick."""

    def __init__(self, probability, band):
        super().__init__(probability)
        self.band = band
        self.checked: list[float] = []

    def bistability(self, omega, threshold):
        from drillid.simulate.start import Bistability

        self.checked.append(omega)
        inside = self.band[0] <= omega <= self.band[1]
        return Bistability(omega, threshold, {"rest": 1.0 if inside else 0.0, "kicked": 0.0})


@pytest.mark.parametrize("allow", [False, True])
def test_a_bistable_speed_is_not_safe_unless_allowed(allow):
    # Risk falls at 20.5 rad/s, but 20.5-24 rad/s is bistable.
    sampler = BistableSampler(falling, band=(20.5, 24.0))
    search = RobustSpeed(omega_range=(6, 27), resolution=0.125, allow_bistable=allow)
    search.fit(sampler)
    # Only speeds whose realizations were safe are checked.
    assert sampler.checked and min(sampler.checked) > 20.5
    assert search.bistable_speeds_ and all(20.5 <= w <= 24 for w in search.bistable_speeds_)
    states = {d.state for d in search.decisions_.values() if 20.5 <= d.omega <= 24}
    if allow:
        assert search.omega_star_ < 23 and "bistable" not in states
    else:
        assert 24 < search.omega_star_ <= 24.25 and "safe" not in states
        assert search.status_ == "found" and search.omega_star_low_ >= 24 - 1e-9
    document = search.to_dict()
    assert document["bistable_allowed"] is allow
    assert document["bistable_speeds"] == search.bistable_speeds_


class BistableDesignSampler(BistableSampler):
    """BistableSampler for a design study (its gammas take design changes, the bistability
    check takes them too)."""

    def gammas(self, omega, n, changes=None, drive=None):
        return super().gammas(omega, n, changes)

    def bistability(self, omega, threshold, changes=None):
        return super().bistability(omega, threshold)


@pytest.mark.parametrize("allow", [False, True])
def test_a_bistable_design_optimum_is_not_verified_unless_allowed(allow):
    # The risk falls at 20.5 rad/s; the whole searched range is bistable.
    sampler = BistableDesignSampler(falling, band=(0.0, 100.0))
    study = DesignVectorStudy(omega_range=(18.0, 27.0), scale_range=(0.9, 1.1), grid=(6, 3),
                              samples=40, verify_samples=100, gamma_max=10.0,
                              allow_bistable=allow)
    study.fit(sampler)
    verification = study.verification_
    assert verification is not None and verification["bistable"] is True
    assert verification["bistability"]["gamma"] == {"rest": 1.0, "kicked": 0.0}
    assert verification["risk_met"] is allow
