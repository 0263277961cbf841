"""Run sizes are checked before a long run starts: the duration against the steady-state
window, and an estimate of the time when the run is long (issue 27)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from drillid.cli import sweep as sweep_command
from drillid.cli.common import check_steady_window, format_seconds
from drillid.cli.main import cli
from drillid.errors import ConfigError
from drillid.model.string import StringDescription
from tests.cli.helpers import assert_clean_error

#: The shipped field string's first torsional mode: 0.132 Hz, a period of 7.6 s.
FIELD_PERIOD = "7.6 s"


@pytest.mark.parametrize("command", [
    ["sweep", "--samples", "10000000", "--out", "{tmp}/sweep"],
    ["stochastic", "--omega", "12.6", "--report", "{tmp}/stochastic"],
    ["robust-speed", "--workers", "1"],
    ["robust-design", "--workers", "1"],
])
def test_a_run_shorter_than_the_steady_window_is_refused(command: list[str],
                                                         tmp_path: Path) -> None:
    arguments = [part.format(tmp=tmp_path) for part in command] + ["--duration", "0.5"]
    result = CliRunner().invoke(cli, arguments)
    assert_clean_error(result, "--duration 0.5 s is too short", "lasts 0.25 s", FIELD_PERIOD,
                       "Give --duration 16 or more")
    assert not any(tmp_path.iterdir()), "nothing may be written"


def test_an_explicit_steady_window_is_checked_from_its_start(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["sweep", "--duration", "100", "--steady-from", "95",
                                      "--out", str(tmp_path / "sweep")])
    assert_clean_error(result, "95-100 s from --steady-from", "lasts 5 s",
                       "Give --duration 103 or more")


def test_a_window_of_one_period_is_accepted() -> None:
    string = StringDescription.from_toml("calibration/field_string.toml")
    check_steady_window(string, 16.0)
    check_steady_window(string, 108.0, steady_from=100.0)
    with pytest.raises(ConfigError, match="Give --duration 16 or more"):
        check_steady_window(string, 15.0)


def test_a_long_sweep_says_how_long_before_it_starts(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    def options(samples: int) -> list[str]:
        return ["sweep", "--omega", "10:10:1", "--samples", str(samples), "--duration", "20",
                "--workers", "1", "--no-progress", "--out", str(tmp_path / "sweep")]

    quiet = CliRunner().invoke(cli, options(2))
    assert quiet.exit_code == 0, quiet.output
    assert "estimated" not in quiet.stderr, "a short sweep says nothing"
    monkeypatch.setattr(sweep_command, "LONG_RUN_S", 0.0)  # every sweep is long now
    resumed = CliRunner().invoke(cli, options(3))
    assert resumed.exit_code == 0, resumed.output
    assert "estimated " in resumed.stderr
    # Only what is left is estimated.
    assert "1 realizations (2 already stored) of 20 s" in resumed.stderr
    assert "on 1 worker." in resumed.stderr
    assert "Ctrl-C stops, and the same command resumes" in resumed.stderr


def test_format_seconds() -> None:
    assert format_seconds(45) == "45 s"
    assert format_seconds(600) == "10 min"
    assert format_seconds(7500) == "2 h 05 min"
    assert format_seconds(5 * 86400) == "5.0 days"
