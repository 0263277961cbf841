"""Design under both uncertainties: posterior draws and eta (issue 25, part 3)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.design.posterior import PosteriorSampler, risk_sources, variance_decomposition
from drillid.design.sampler import CommonRandomSampler
from drillid.errors import DesignError
from drillid.model.draws import ParameterDraws
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import resource_path

DURATION = 40.0


@pytest.fixture(scope="module")
def model():
    return (ModelParameters.paper(),
            StringDescription.from_toml(resource_path("field_string.toml")))


def _draws(parameters, n, converged=True, **columns):
    psd = parameters.psd.values
    row = {**parameters.values, **{k: psd[k] for k in ("f0", "A0", "a", "b")}}
    frame = pd.DataFrame([row] * n)
    for name, values in columns.items():
        frame[name] = values
    return ParameterDraws(frame, {"converged": converged, "method": {"law": "laplace"}})


def test_draws_equal_to_the_point_estimate_give_its_realizations_bit_for_bit(model):
    parameters, string = model
    point = CommonRandomSampler(parameters, string, duration=DURATION, root_seed=3)
    drawn = PosteriorSampler(_draws(parameters, 20), parameters=parameters, string=string,
                             duration=DURATION, root_seed=3)
    for omega in (8.0, 20.0):
        assert np.array_equal(point.gammas(omega, 12), drawn.gammas(omega, 12))


def test_deterministic_runs_are_the_point_estimates(model):
    parameters, string = model
    b0 = parameters.values["b0"]
    drawn = PosteriorSampler(_draws(parameters, 20, b0=np.linspace(0.5, 1.5, 20) * b0),
                             parameters=parameters, string=string, duration=DURATION)
    point = CommonRandomSampler(parameters, string, duration=DURATION)
    assert drawn.deterministic_gamma(12.0) == point.deterministic_gamma(12.0)


def test_each_draw_serves_its_block_of_realizations_at_every_speed(model):
    # Draws alternate between the printed Coulomb level and one a third of it (realizations
    # 0-4 use draw 0, 5-9 draw 1, ...): the gammas of a block are those of its draw's model.
    parameters, string = model
    b0 = parameters.values["b0"]
    levels = np.where(np.arange(20) % 2 == 0, b0, b0 / 3)
    drawn = PosteriorSampler(_draws(parameters, 20, b0=levels), parameters=parameters,
                             string=string, duration=DURATION, root_seed=3)
    weak = ModelParameters(parameters.law, {**parameters.values, "b0": b0 / 3}, psd=parameters.psd)
    strong = CommonRandomSampler(parameters, string, duration=DURATION, root_seed=3)
    other = CommonRandomSampler(weak, string, duration=DURATION, root_seed=3)
    other._dt = drawn._step()  # a posterior run keeps the point estimate's time step
    gammas = drawn.gammas(12.0, 10)
    assert np.array_equal(gammas[:5], strong.gammas(12.0, 10)[:5])
    assert np.array_equal(gammas[5:], other.gammas(12.0, 10)[5:])
    assert list(drawn.groups(10)) == [0] * 5 + [1] * 5


def test_the_variance_decomposition_recovers_a_known_split():
    # Y = mu_k + e_kj with Var mu = 1 and Var e = 2: the parameters' share is 1/3.
    rng = np.random.default_rng(0)
    groups = np.repeat(np.arange(2000), 5)
    values = rng.normal(0, 1, 2000)[groups] + rng.normal(0, np.sqrt(2), groups.size)
    split = variance_decomposition(values, groups)
    assert split["parameters"] == pytest.approx(1 / 3, abs=0.03)
    assert split["parameters"] + split["eta"] == pytest.approx(1.0)
    # No group effect at all: the estimate is near zero (clipped at zero when negative).
    flat = variance_decomposition(rng.normal(0, 1, groups.size), groups)
    assert flat["parameters"] < 0.03
    assert variance_decomposition(values[:5], groups[:5])["parameters"] is None


def test_risk_from_the_parameters_is_told_from_risk_from_eta(model):
    parameters, string = model
    b0 = parameters.values["b0"]
    # Half the draws stick-slip harder (gamma 1.05-1.15 over this short window at 12 rad/s),
    # half softer (0.92-0.93): with the threshold between them, the parameters make the risk.
    levels = np.where(np.arange(20) % 2 == 0, b0 * 1.5, b0 / 4)
    drawn = PosteriorSampler(_draws(parameters, 20, b0=levels), parameters=parameters,
                             string=string, duration=DURATION, root_seed=3)
    split = risk_sources(drawn.gammas(12.0, 40), drawn.groups(40), 1.0)
    assert split["severe"]["parameters"] > 0.8
    assert split["p_hat"] == pytest.approx(0.5, abs=0.1)


def test_a_design_change_scales_each_draw(model):
    parameters, string = model
    b0 = parameters.values["b0"]
    drawn = PosteriorSampler(_draws(parameters, 20, b0=np.full(20, 2 * b0)),
                             parameters=parameters, string=string, duration=DURATION)
    spec = drawn._spec({"b0": 0.5 * b0})
    assert spec.factors == (("b0", 0.5),)
    with pytest.raises(DesignError, match="point value is 0"):
        zero = ModelParameters(parameters.law, {**parameters.values, "beta1": 0.0},
                               psd=parameters.psd)
        PosteriorSampler(_draws(zero, 20), parameters=zero, string=string,
                         duration=DURATION)._spec({"beta1": 0.1})


def _write(tmp_path, draws, name="draws.csv"):
    return draws.write(tmp_path / name)


def test_robust_speed_refuses_unconverged_or_mismatched_draws(tmp_path, model):
    parameters, _ = model
    params = tmp_path / "paper.toml"
    parameters.write(params)
    common = ["robust-speed", "--params", str(params), "--duration", "40", "--omega", "10:12"]
    unconverged = _write(tmp_path, _draws(parameters, 20, converged=False))
    result = CliRunner().invoke(cli, [*common, "--posterior", str(unconverged)])
    assert result.exit_code != 0
    assert "not converged" in result.output and "--accept-unconverged" in result.output
    frame = _draws(parameters, 20).frame.rename(columns={"beta2": "gamma2"})
    mismatched = _write(tmp_path, ParameterDraws(frame, {"converged": True}), "other.csv")
    result = CliRunner().invoke(cli, [*common, "--posterior", str(mismatched)])
    assert result.exit_code != 0 and "gamma2" in result.output
    few = _write(tmp_path, _draws(parameters, 20), "few.csv")
    text = few.read_text().splitlines()
    few.write_text("\n".join(text[:10]) + "\n")
    result = CliRunner().invoke(cli, [*common, "--posterior", str(few)])
    assert result.exit_code != 0 and "at least 20" in result.output


def test_robust_speed_with_a_posterior_reports_both_answers_and_the_split(tmp_path, model):
    parameters, _ = model
    params = tmp_path / "paper.toml"
    parameters.write(params)
    b0 = parameters.values["b0"]
    rng = np.random.default_rng(1)
    spread = _write(tmp_path, _draws(parameters, 40, b0=b0 * rng.uniform(0.7, 1.3, 40)))
    out = tmp_path / "rs.json"
    result = CliRunner().invoke(cli, [
        "robust-speed", "--params", str(params), "--duration", "40", "--omega", "8:16:2",
        "--max-samples", "40", "--risk", "0.2", "--threshold", "1.0", "--workers", "1",
        "--posterior", str(spread), "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    posterior = summary["posterior"]
    assert summary["point_estimate"]["status"] in ("found", "range-start", "none")
    assert posterior["draws"] == 40 and posterior["etas_per_draw"] == 5
    sources = posterior["risk_sources"]
    assert sources["realizations"] >= 20
    assert "with the point estimate alone" in result.output
    assert "from eta" in result.output or "cannot be split" in result.output
