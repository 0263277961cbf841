"""Unit conversions, column mappings and data cards."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from drillid.data.columns import (
    COLUMNS,
    normalise_mapping,
    parse_column_mapping,
    read_data_card,
    resolve_columns,
)
from drillid.data.units import (
    canonical_unit,
    conversion_factor,
    file_number,
    known_units,
    to_si,
)
from drillid.errors import ConfigError, DataError


@pytest.mark.parametrize(
    ("quantity", "unit", "value", "expected"),
    [
        ("time", "s", 2.5, 2.5),
        ("time", "ms", 250.0, 0.25),
        ("angular_speed", "rad/s", 3.0, 3.0),
        ("angular_speed", "rpm", 60.0, 2 * math.pi),
        ("angular_speed", "RPM", 30.0, math.pi),
        ("angular_speed", "deg/s", 180.0, math.pi),
        ("torque", "N m", 4.0, 4.0),
        ("torque", "Nm", 4.0, 4.0),
        ("torque", "N.m", 4.0, 4.0),
        ("torque", "kN m", 1.5, 1500.0),
        ("torque", "kNm", 1.5, 1500.0),
        ("torque", "kN.m", 1.5, 1500.0),
        ("force", "N", 700.0, 700.0),
        ("force", "kN", 0.7, 700.0),
        ("length", "m", 12.0, 12.0),
        ("length", "ft", 10.0, 3.048),
    ],
)
def test_unit_conversion_against_hand_value(quantity, unit, value, expected):
    assert to_si([value], quantity, unit)[0] == pytest.approx(expected, rel=1e-12)


def test_unit_spellings_map_to_registry_names():
    assert canonical_unit("torque", "kNm") == "kN m"
    assert canonical_unit("angular_speed", "rev/min") == "rpm"
    assert known_units("force") == ["N", "kN"]
    assert conversion_factor("time", "s") == 1.0


def test_unknown_unit_names_quantity_and_known_units():
    with pytest.raises(DataError, match=r"unknown angular speed unit 'rps'.*rad/s, rpm, deg/s"):
        to_si(np.ones(2), "angular_speed", "rps")


def test_time_unit_is_not_a_length():
    with pytest.raises(DataError, match="unknown time unit 'm'"):
        conversion_factor("time", "m")


CLI = (
    "time=Time_Sample_175_complete,bit_speed=Bit_Speed_Sample_175_complete:rpm,"
    "torque_on_bit=Bit_Torque_Sample_175_complete:N m,top_speed=Top_Speed_Sample_175_complete:rpm,"
    "wob=WOB_Sample_175_complete:N"
)


def test_parse_cli_mapping():
    mapping = parse_column_mapping(CLI)
    assert set(mapping) == {"time", "bit_speed", "torque_on_bit", "top_speed", "wob"}
    assert mapping["time"].source == "Time_Sample_175_complete"
    assert mapping["time"].unit == "s"  # default: the canonical unit
    assert mapping["bit_speed"].unit == "rpm"
    assert mapping["torque_on_bit"].unit == "N m"


def test_unknown_mapping_key_lists_valid_keys():
    with pytest.raises(DataError, match=r"unknown column key 'bitspeed'; valid keys: time, bit_"):
        parse_column_mapping("time=T,bitspeed=V:rpm")


def test_mapping_item_without_equals_is_rejected():
    with pytest.raises(DataError, match="has no '='"):
        parse_column_mapping("time=T,bit_speed")


def test_unknown_unit_in_mapping():
    with pytest.raises(DataError, match="unknown torque unit 'lbf ft'"):
        parse_column_mapping("torque_on_bit=Tq:lbf ft")


def test_duplicate_mapping_key():
    with pytest.raises(DataError, match="mapped twice"):
        parse_column_mapping("time=T,time_s=T2")


def test_dict_mapping_forms():
    mapping = normalise_mapping(
        {"time": "t:ms", "bit_speed": ("w", "rpm"), "torque_on_bit": {"name": "tq"}}
    )
    assert mapping["time"].unit == "ms"
    assert mapping["bit_speed"].unit == "rpm"
    assert mapping["torque_on_bit"].unit == "N m"


def test_resolve_uses_canonical_names_when_no_mapping():
    resolved = resolve_columns(["time_s", "bit_speed_rad_s", "torque_on_bit_Nm", "x"], None)
    assert [spec.source for spec in resolved.values()] == [
        "time_s",
        "bit_speed_rad_s",
        "torque_on_bit_Nm",
    ]


def test_missing_required_column_lists_available_and_syntax():
    with pytest.raises(
        DataError,
        match=r"required column 'torque_on_bit_Nm'.*missing.*Available columns: time_s, "
        r"bit_speed_rad_s, Torque.*--columns",
    ):
        resolve_columns(["time_s", "bit_speed_rad_s", "Torque"], None)


def test_mapped_column_absent_from_file():
    mapping = parse_column_mapping("torque_on_bit=Tq")
    with pytest.raises(DataError, match=r"mapped column 'Tq' \(for torque_on_bit\) is not in"):
        resolve_columns(["time_s", "bit_speed_rad_s"], mapping)


def test_data_card_paths_are_relative_to_card(tmp_path):
    folder = tmp_path / "cards"
    folder.mkdir()
    card = folder / "rig.toml"
    card.write_text(
        """
[data]
file = "../raw/rig.csv"
description = "a rig"
synthetic = true
sample_rate_hz = 200
source = "tests"

[columns]
time = {name = "t", unit = "ms"}
bit_speed = {name = "w", unit = "rpm"}
torque_on_bit = {name = "tq", unit = "kNm"}
""",
        encoding="utf-8",
    )
    parsed = read_data_card(card)
    assert parsed.file == (tmp_path / "raw" / "rig.csv").resolve()
    assert parsed.synthetic is True
    assert parsed.sample_rate_hz == 200.0
    assert parsed.columns["torque_on_bit"].unit == "kN m"


def test_data_card_unknown_key(tmp_path):
    card = tmp_path / "bad.toml"
    card.write_text('[data]\nfile = "x.csv"\nsynthetic = false\nrate = 5\n', encoding="utf-8")
    with pytest.raises(DataError, match=r"unknown key\(s\) rate in \[data\]; valid keys:"):
        read_data_card(card)


def test_data_card_unknown_column_key(tmp_path):
    card = tmp_path / "bad.toml"
    card.write_text(
        '[data]\nfile = "x.csv"\nsynthetic = false\n[columns]\nspeed = {name = "w"}\n',
        encoding="utf-8",
    )
    with pytest.raises(DataError, match="unknown column key 'speed'; valid keys"):
        read_data_card(card)


def test_data_card_must_declare_synthetic(tmp_path):
    card = tmp_path / "bad.toml"
    card.write_text('[data]\nfile = "x.csv"\n', encoding="utf-8")
    with pytest.raises(DataError, match="must set 'synthetic'"):
        read_data_card(card)


def test_every_column_has_a_known_si_unit():
    assert {column.unit for column in COLUMNS.values()} == {"s", "rad/s", "N m", "N", "m"}


def test_file_number_accepts_numbers_and_refuses_lookalikes():
    assert file_number(3, "f.toml: [a] b", "m") == 3.0
    assert isinstance(file_number(3, "f.toml: [a] b", "m"), float)
    assert file_number(7, "f.toml: [a] n", integer=True) == 7
    # TOML's booleans are Python ints; a count of `true` must not become 1.
    for value, shown in ((True, "true (a boolean)"), ("2.5", '"2.5" (a string)'),
                         ([1.0], "[1.0] (an array)"), ({"x": 1}, "a table")):
        with pytest.raises(ConfigError, match=re.escape(f"f.toml: [a] b = {shown}; expected")):
            file_number(value, "f.toml: [a] b", "m")
    with pytest.raises(ConfigError, match=re.escape("= 2.0 (a float); expected a whole number")):
        file_number(2.0, "f.toml: [a] n", integer=True)
    with pytest.raises(ConfigError, match="expected a dimensionless number$"):
        file_number(False, "f.toml: [a] ratio", "1")
