"""``drillid calibrate --level cycles``: its files, its JSON and its errors."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.model.params_io import ModelParameters
from drillid.resources import FIELD_STRING, PAPER_FIELD_CYCLES, resource_path
from tests.cli.helpers import assert_clean_error

STRING = str(resource_path(FIELD_STRING))
TARGETS = str(resource_path(PAPER_FIELD_CYCLES))


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def test_published_targets_give_a_labelled_parameter_file_and_the_json_summary(runner,
                                                                                tmp_path):
    out, summary = tmp_path / "p.toml", tmp_path / "s.json"
    result = runner.invoke(cli, [
        "calibrate", "--level", "cycles", "--targets", TARGETS, "--string", STRING,
        "--free", "b2,b5", "--cycle-starts", "1", "--duration", "300", "--out", str(out),
        "--json", str(summary)])
    assert result.exit_code == 0, result.output
    assert "| stick_s | 2.82 |" in result.output
    document = json.loads(summary.read_text())
    for key in ("period_s", "stick_s", "slip_s", "gamma"):
        assert key in document["cycles"]["measured"] and key in document["cycles"]["model"]
    assert document["cycles"]["measured"]["stick_s"] == 2.82
    assert set(document["determined_by"]) == {"b2", "b5"} == set(document["free"])
    assert document["n_simulations"] > 0
    parameters = ModelParameters.read(out)
    assert parameters.metadata["level"] == "cycles"
    assert "paper_field_cycles.toml" in parameters.metadata["description"]
    assert parameters.values["b2"] == pytest.approx(document["parameters"]["b2"])
    # Only the fitted values changed; the others are the start's (the printed set).
    assert parameters.values["b3"] == 0.38 and parameters.values["b0"] == -3478.0


@pytest.mark.parametrize(("arguments", "words"), [
    (["--targets", TARGETS], ["--targets", "--level cycles"]),
    (["--level", "cycles", "--targets", TARGETS], ["--string"]),
    (["--level", "cycles", "--string", STRING], ["DATA", "--targets"]),
    (["--level", "cycles", "--targets", TARGETS, "--string", STRING, "--free", "b2,b9"],
     ["'b9'"]),
    (["--level", "cycles", "--targets", TARGETS, "--string", STRING, "--fix", "b1=900"],
     ["--fix"]),
    ([], ["DATA"]),
    (["--level", "cycles", "--targets", TARGETS, "--string", STRING, "--search-range", "1"],
     ["--search-range", "1"]),
])
def test_bad_cycle_level_input_is_named(runner, tmp_path, arguments, words):
    out = tmp_path / "p.toml"
    result = runner.invoke(cli, ["calibrate", *arguments, "--out", str(out)])
    assert_clean_error(result, *words)
    assert not out.exists()


def test_a_record_without_stick_is_refused_before_any_fit(runner, tmp_path):
    from drillid.synth import write_record

    data, _ = write_record(tmp_path / "nostick.csv", None, duration=120.0)
    result = runner.invoke(cli, ["calibrate", str(data), "--level", "cycles", "--string",
                                 STRING, "--out", str(tmp_path / "p.toml")])
    assert_clean_error(result, "complete stick-slip cycle", "--level law", "--targets")
    assert not (tmp_path / "p.toml").exists()
