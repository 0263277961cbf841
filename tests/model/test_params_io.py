"""Parameter files: a value of the wrong type is a ConfigError naming file, key, value, unit."""

from __future__ import annotations

import math

import pytest

from drillid.errors import ConfigError
from drillid.model.params_io import ModelParameters
from drillid.model.string import Section, StringDescription
from drillid.serialize import write_toml


def paper_file(tmp_path, change=None):
    """The paper's parameters written to a file, after ``change(document)`` edits the tables."""
    document = ModelParameters.paper().to_document()
    if change is not None:
        change(document)
    return write_toml(tmp_path / "params.toml", document)


def test_paper_parameters_round_trip(tmp_path):
    read = ModelParameters.read(paper_file(tmp_path))
    paper = ModelParameters.paper()
    assert read.values == paper.values
    assert read.psd.values == paper.psd.values
    assert all(math.isnan(error) for error in read.std_errors.values())


def law_value(name, value):
    def change(document):
        document["law"]["parameters"][name]["value"] = value

    return change


def psd_value(name, value):
    def change(document):
        document["psd"]["parameters"][name]["value"] = value

    return change


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        # the case: a word where a law parameter's number belongs
        (
            law_value("b0", "abc"),
            '[law.parameters.b0] value = "abc" (a string); expected a number in N m; '
            "write it without quotes",
        ),
        # a number in quotes is still a string to TOML
        (law_value("beta2", "10.6"), '[law.parameters.beta2] value = "10.6" (a string)'),
        (
            law_value("b1", True),
            "[law.parameters.b1] value = true (a boolean); expected a number in s/rad",
        ),
        (
            psd_value("f0", [0.27, 0.3]),
            "[psd.parameters.f0] value = [0.27, 0.3] (an array); expected a number in Hz",
        ),
        (
            psd_value("a", "steep"),
            '[psd.parameters.a] value = "steep" (a string); expected a dimensionless number',
        ),
    ],
)
def test_wrong_values_name_file_key_value_and_unit(tmp_path, change, expected):
    path = paper_file(tmp_path, change)
    with pytest.raises(ConfigError) as raised:
        ModelParameters.read(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: ")
    assert expected in message


def test_std_error_and_string_table_are_checked(tmp_path):
    def std_error(document):
        document["law"]["parameters"]["b4"]["std_error"] = "unknown"

    with pytest.raises(ConfigError, match=r'\[law.parameters.b4\] std_error = "unknown"'):
        ModelParameters.read(paper_file(tmp_path, std_error))

    def damping(document):
        document["string"] = {"damping_ratios": [0.005, "0.03"]}

    with pytest.raises(
        ConfigError,
        match=r'\[string\] damping_ratios\[1\] = "0.03" \(a string\); expected a dimensionless',
    ):
        ModelParameters.read(paper_file(tmp_path, damping))


def test_bare_psd_numbers_and_effects_are_checked(tmp_path):
    def bare(document):
        document["psd"]["parameters"] = {"f0": 0.3, "scale": False}

    with pytest.raises(
        ConfigError, match=r"\[psd.parameters\] scale = false \(a boolean\); expected a dimension"
    ):
        ModelParameters.read(paper_file(tmp_path, bare))

    def effects(document):
        document["law"]["effects"] = "hysteresis"

    with pytest.raises(ConfigError, match=r"\[law\] effects = 'hysteresis'; expected an array"):
        ModelParameters.read(paper_file(tmp_path, effects))


def test_values_outside_bounds_name_the_file(tmp_path):
    path = paper_file(tmp_path, law_value("b0", math.inf))
    with pytest.raises(ConfigError, match=rf"^{path}: .*'b0' must be finite"):
        ModelParameters.read(path)


def test_string_table_applies_checked_ratios(tmp_path):
    def damping(document):
        document["string"] = {"damping_ratios": [0.01, 0.02], "damping_ratio_rest": 0.004}

    parameters = ModelParameters.read(paper_file(tmp_path, damping))
    pipe = Section("pipe", 1000.0, 0.05, 0.07, 210e9, 0.3, 7850.0)
    string = parameters.apply_to_string(StringDescription(sections=(pipe,), elements=20, modes=4))
    assert string.damping_ratios == (0.01, 0.02)
    assert string.damping_ratio_rest == 0.004
