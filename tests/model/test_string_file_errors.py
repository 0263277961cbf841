"""String description files: a value of the wrong type names the file, key, value and unit."""

from __future__ import annotations

import pytest

from drillid.errors import ConfigError
from drillid.model.string import StringDescription

TEMPLATE = """
name = "two sections"

[[sections]]
name = "pipe"
length_m = {pipe_length}
inner_radius_m = 0.05
outer_radius_m = 0.07
youngs_modulus_Pa = 210e9
poisson_ratio = 0.3
density_kg_m3 = 7850.0
elements = {pipe_elements}

[[sections]]
name = "BHA"
length_m = 100.0
inner_radius_m = 0.03
outer_radius_m = 0.08
youngs_modulus_Pa = 210e9
poisson_ratio = {poisson}
density_kg_m3 = 7850.0

[mesh]
elements = 20

[modes]
count = {count}
damping_ratios = {ratios}
damping_ratio_rest = 0.005

[bit]
inertia_kg_m2 = {inertia}
"""

GOOD = {
    "pipe_length": "1000.0",
    "pipe_elements": "16",
    "poisson": "0.3",
    "count": "4",
    "ratios": "[0.005, 0.03]",
    "inertia": "0.0",
}


def string_file(tmp_path, **changes):
    path = tmp_path / "string.toml"
    path.write_text(TEMPLATE.format(**{**GOOD, **changes}), encoding="utf-8")
    return path


def test_good_file_reads(tmp_path):
    string = StringDescription.from_toml(string_file(tmp_path))
    assert string.length_m == 1100.0
    assert string.element_counts() == [16, 4]
    assert string.damping_ratios == (0.005, 0.03)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            {"pipe_length": '"1000"'},
            "[[sections]] entry 0 ('pipe') length_m = \"1000\" (a string); expected a number "
            "in m; write it without quotes",
        ),
        (
            {"pipe_length": "true"},
            "[[sections]] entry 0 ('pipe') length_m = true (a boolean); expected a number in m",
        ),
        (
            {"poisson": "[0.3]"},
            "[[sections]] entry 1 ('BHA') poisson_ratio = [0.3] (an array); expected a "
            "dimensionless number",
        ),
        (
            {"pipe_elements": "16.0"},
            "[[sections]] entry 0 ('pipe') elements = 16.0 (a float); expected a whole number",
        ),
        ({"count": "true"}, "[modes] count = true (a boolean); expected a whole number"),
        (
            {"ratios": '[0.005, "high"]'},
            '[modes] damping_ratios[1] = "high" (a string); expected a dimensionless number',
        ),
        ({"ratios": "0.03"}, "[modes] damping_ratios = 0.03; expected an array"),
        (
            {"inertia": '"none"'},
            '[bit] inertia_kg_m2 = "none" (a string); expected a number in kg m^2',
        ),
        # a number of the right type but out of range still names the file
        ({"poisson": "0.7"}, "section 'BHA': poisson_ratio must lie in (-1, 0.5), got 0.7"),
    ],
)
def test_wrong_values_name_file_key_value_and_unit(tmp_path, change, expected):
    path = string_file(tmp_path, **change)
    with pytest.raises(ConfigError) as raised:
        StringDescription.from_toml(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: ")
    assert expected in message
