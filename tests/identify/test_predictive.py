"""Posterior predictive check at the string level (issue 25, part 2)."""

from __future__ import annotations

import pytest

from drillid.identify.calibration import calibrate_file
from drillid.identify.posterior import Posterior
from drillid.identify.predictive import predictive_check
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, resource_path
from drillid.synth import generate


def _check(tmp_path, hidden):
    record = generate(hidden=hidden, duration=300.0, seed=7)
    path = tmp_path / f"{hidden}.csv"
    record.frame.to_csv(path, index=False)
    result = calibrate_file(path, min_cycles=0)
    posterior = Posterior(60, method="laplace", seed=1).fit(result["fit"], result["psd_fit"])
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    return predictive_check(posterior.draws_, result["fit"].law_, string,
                            result["measurements"].frame, n_runs=40)


@pytest.mark.slow
def test_the_draws_bracket_the_cycles_of_a_record_the_model_can_make(tmp_path):
    check = _check(tmp_path, None)
    assert check["runs"] == 40 and check["failed"] == 0
    assert check["all_bracketed"], check["statistics"]


@pytest.mark.slow
def test_a_hidden_stiction_shows_in_the_stick_share(tmp_path):
    # The paper's law, fitted to the slip samples of a record with stiction, makes the bit
    # stick for less of the time than the record shows: the check says the record's share
    # lies above every simulated one.
    check = _check(tmp_path, "stiction")
    stick = check["statistics"]["stick_share"]
    assert stick["bracketed"] is False and stick["rank"] == 1.0, check["statistics"]
