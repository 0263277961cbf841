"""A unit message gives the command line's way to keep the declared units (--no-unit-check)
and the Python way, and the option exists on every command that reads a record (issue 27)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.data.checks import check_speed_units
from drillid.errors import DataError
from tests.cli.helpers import assert_clean_error
from tests.data.test_load import stick_slip_record, write_csv


@pytest.fixture
def fast_record(tmp_path: Path) -> Path:
    """A lab-scale record whose bit really turns at up to 70 rad/s (above the rpm suspicion)."""
    record = stick_slip_record(duration_s=60.0, peak_rad_s=70.0)
    return Path(write_csv(record, tmp_path / "fast.csv"))


def test_the_unit_message_gives_the_cli_and_the_python_way() -> None:
    frame = stick_slip_record(peak_rad_s=200.0)
    with pytest.raises(DataError) as caught:
        check_speed_units(frame, {"bit_speed_rad_s": "W"})
    message = str(caught.value)
    assert "--columns 'bit_speed=W:rpm'" in message
    assert "give --no-unit-check" in message and "check_units=False" in message


#: Each command reading a record, with options that make it stop soon after the record is
#: loaded (an error of its own), and that error: reaching it proves the record was accepted.
AFTER_LOADING = [
    (["diagnose", "--law", "paper", "--json", "{tmp}/d.json", "--string", "{tmp}/none.toml"],
     "none.toml"),
    (["calibrate", "--out", "{tmp}/p.toml", "--target", "mean_cycle", "--window", "0:3"],
     "--target mean_cycle averages complete stick-slip cycles"),
    (["calibrate", "--level", "drive", "--out", "{tmp}/s.toml"], "top_torque"),
]


@pytest.mark.parametrize(("command", "later_error"), AFTER_LOADING)
def test_every_record_command_refuses_then_accepts_with_no_unit_check(
        command: list[str], later_error: str, fast_record: Path, tmp_path: Path) -> None:
    arguments = [command[0], str(fast_record), *(part.format(tmp=tmp_path)
                                                 for part in command[1:])]
    refused = CliRunner().invoke(cli, arguments)
    assert_clean_error(refused, "looks like it is in rpm", "--no-unit-check")
    accepted = CliRunner().invoke(cli, [*arguments, "--no-unit-check"])
    assert_clean_error(accepted, later_error)
    assert "looks like it is in rpm" not in accepted.output


def test_compare_with_no_unit_check_scores_the_record(fast_record: Path, tmp_path: Path) -> None:
    summary = tmp_path / "compare.json"
    arguments = ["compare", str(fast_record), "--no-dynamic", "--json", str(summary)]
    assert_clean_error(CliRunner().invoke(cli, arguments), "looks like it is in rpm",
                       "--no-unit-check")
    result = CliRunner().invoke(cli, [*arguments, "--no-unit-check"])
    assert result.exit_code == 0, result.output
    assert json.loads(summary.read_text())  # the record was scored
