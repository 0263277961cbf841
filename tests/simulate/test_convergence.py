"""The time step chosen by accuracy (drillid.simulate.convergence).

The chosen step is checked against an independent converged answer (the paper's explicit scheme
at a fine step, which shares no stepping code with the exponential scheme), not only against the
check's own reference.
"""

from __future__ import annotations

import json
import math

import pytest

from drillid.errors import ConfigError, SimulationError
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate import convergence
from drillid.simulate.convergence import AUTO, check_speeds, choose_step, resolve_step
from drillid.simulate.runner import Simulator

DURATION = 300.0
SPEEDS = (6.0, 27.0)


@pytest.fixture(scope="module")
def model():
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    return string, parameters.law, parameters.values


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DRILLID_CACHE_DIR", str(tmp_path / "kernels"))
    return tmp_path / "steps"


@pytest.fixture(scope="module")
def independent(model):
    """gamma and period from the paper's scheme at 0.128 ms (converged to about 1e-5)."""
    string, law, values = model
    answers = {}
    for omega in SPEEDS:
        metrics = Simulator(string, law, scheme="paper", dt=0.128e-3).run(
            omega, DURATION, values).metrics()
        answers[omega] = (metrics.gamma, metrics.period_s)
    return answers


def _check_against(choice, model, independent, tolerance):
    string, law, values = model
    for omega in SPEEDS:
        metrics = Simulator(string, law, dt=choice.dt_s).run(omega, DURATION, values).metrics()
        gamma, period = independent[omega]
        assert abs(metrics.gamma / gamma - 1) <= tolerance, omega
        assert abs(metrics.period_s / period - 1) <= tolerance, omega


def test_default_step_is_the_bound_and_accurate(model, independent, cache):
    string, law, values = model
    choice = choose_step(string, law, values, SPEEDS, duration=DURATION)
    assert choice.converged
    # On the field string the output interval (20 ms) is the binding constraint: the measured
    # error there is about 1e-4 relative (docs/validation.md), inside the 5e-4 tolerance.
    assert choice.dt_s == pytest.approx(0.02)
    assert "output interval" in choice.bound_reason
    assert choice.reference_self_error <= 0.1 * choice.tolerance
    # 4x the former fixed 5-ms default, and still within the tolerance of an independent
    # converged answer (the paper's scheme), plus the reference's own small error.
    _check_against(choice, model, independent, 1.5 * convergence.DEFAULT_TOLERANCE)


def test_tight_tolerance_halves_the_step_until_it_passes(model, independent, cache):
    string, law, values = model
    tolerance = 2e-5
    choice = choose_step(string, law, values, SPEEDS, duration=DURATION, tolerance=tolerance)
    assert choice.converged
    assert choice.dt_s < 0.02
    failed = [t for t in choice.trials if not t.ok]
    assert failed, "the bound should have failed the tight tolerance"
    assert all(t.dt_s > choice.dt_s for t in failed)
    _check_against(choice, model, independent, 2 * tolerance)


def test_choice_is_cached_by_structure(model, cache, monkeypatch):
    string, law, values = model
    first = choose_step(string, law, values, (12.6,), duration=100.0)
    assert not first.cached
    files = list(cache.glob("*.json"))
    assert len(files) == 1
    assert json.loads(files[0].read_text())["choice"]["dt_s"] == first.dt_s

    def refuse(*_args, **_kwargs):
        raise AssertionError("a cached answer must not simulate")

    monkeypatch.setattr(Simulator, "run", refuse)
    second = choose_step(string, law, values, (12.6,), duration=100.0)
    assert second.cached and second.dt_s == first.dt_s
    # Another parameter value is another structure: it is checked again.
    with pytest.raises(AssertionError, match="must not simulate"):
        choose_step(string, law, {**values, "b3": values["b3"] * 1.1}, (12.6,), duration=100.0)


def test_input_records_bound_the_step(model, cache):
    string, law, values = model
    choice = choose_step(string, law, values, (12.6,), duration=100.0, input_dt=0.01)
    assert choice.bound_s == pytest.approx(0.01)
    assert "input records" in choice.bound_reason
    assert choice.dt_s <= 0.01


def test_resolve_step(model, cache):
    string, law, values = model
    assert resolve_step(0.004, string, law, values, [12.6]) == (0.004, None)
    assert resolve_step(None, string, law, values, [12.6]) == (None, None)
    # The paper's scheme is run at the paper's step.
    assert resolve_step(AUTO, string, law, values, [12.6], scheme="paper") == (None, None)
    with pytest.raises(ConfigError, match="auto"):
        resolve_step("fast", string, law, values, [12.6])
    with pytest.raises(ConfigError, match="tolerance"):
        choose_step(string, law, values, [12.6], tolerance=0.0)


def test_check_speeds_are_the_ends_and_the_middle():
    assert check_speeds([6.0 + k for k in range(22)]) == [6.0, 17.0, 27.0]
    assert check_speeds([12.6]) == [12.6]
    with pytest.raises(ConfigError):
        check_speeds([])


def test_a_trial_step_whose_run_fails_fails_the_check(model, cache, monkeypatch):
    """A coarse step the law cannot run at is a failed trial: a finer step is chosen, and the
    failure is in the evidence (not an error of the whole check)."""
    string, law, values = model
    real_run = Simulator.run

    def fails_when_coarse(self, *args, **kwargs):
        if self.dt > 0.015:
            raise SimulationError("the implicit bit-torque equation did not converge (test)")
        return real_run(self, *args, **kwargs)

    monkeypatch.setattr(Simulator, "run", fails_when_coarse)
    choice = choose_step(string, law, values, (12.6,), duration=100.0)
    assert choice.converged and choice.dt_s == pytest.approx(0.01)
    failed = [trial for trial in choice.trials if trial.dt_s == pytest.approx(0.02)]
    assert len(failed) == 1 and not failed[0].ok and math.isnan(failed[0].gamma)
    assert "10 ms chosen" in choice.describe()
    # The cached answer, with the failed trial's NaN written as null, reads back.
    again = choose_step(string, law, values, (12.6,), duration=100.0)
    assert again.cached and again.dt_s == choice.dt_s and "10 ms" in again.describe()
