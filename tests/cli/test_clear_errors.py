"""Inputs that used to end in a Python traceback end in one message naming problem and fix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.errors import ConfigError
from drillid.resources import PAPER_PARAMETERS, resource_path
from tests.cli.helpers import assert_clean_error

SHORT = ["--omega", "12.6", "--duration", "20"]


def _run(*arguments: str):
    return CliRunner().invoke(cli, list(arguments))


@pytest.mark.parametrize("folds", ["0", "1", "-3"])
def test_diagnose_refuses_fewer_than_two_folds(folds: str, tmp_path: Path) -> None:
    # The record is never read: the option is refused first (it used to divide by zero).
    result = _run("diagnose", str(tmp_path / "never_read.csv"), "--law", "paper", "--folds",
                  folds, "--json", str(tmp_path / "d.json"))
    assert_clean_error(result, "--folds", "x>=2")
    assert not (tmp_path / "d.json").exists()


@pytest.mark.parametrize("folds", [0, 1, 2.5, True])
def test_the_cross_validation_refuses_fewer_than_two_whole_blocks(folds: object) -> None:
    from drillid.diagnose.crossval import block_folds

    with pytest.raises(ConfigError, match="at least 2"):
        block_folds(np.linspace(0.0, 100.0, 1000), folds)  # type: ignore[arg-type]


@pytest.mark.parametrize("option", ["--report", "--figures"])
def test_a_figure_folder_that_cannot_be_created_is_refused(option: str, tmp_path: Path) -> None:
    regular = tmp_path / "a_file"
    regular.write_text("not a folder")
    result = _run("simulate", *SHORT, option, str(regular / "figures"))
    assert_clean_error(result, option, "is a file", "choose another folder")
    assert regular.read_text() == "not a folder"


def test_a_summary_under_a_regular_file_is_refused(tmp_path: Path) -> None:
    regular = tmp_path / "a_file"
    regular.write_text("")
    result = _run("simulate", *SHORT, "--json", str(regular / "s.json"))
    assert_clean_error(result, "--json", "is a file")


def test_a_non_numeric_parameter_value_is_one_line_without_traceback(tmp_path: Path) -> None:
    text = resource_path(PAPER_PARAMETERS).read_text()
    assert "value = -3478.0" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("value = -3478.0", 'value = "minus 3478"', 1))
    result = _run("simulate", *SHORT, "--params", str(bad))
    assert_clean_error(result, "b0", bad.name)
    error_lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(error_lines) == 1, result.output


def test_a_time_step_beyond_the_accuracy_limit_is_refused() -> None:
    result = _run("simulate", *SHORT, "--dt", "5")
    assert_clean_error(result, "--dt", "ConfigError")
    assert "regime" not in result.output  # nothing was simulated


@pytest.mark.parametrize(("value", "words"), [
    ("fast", ("'fast' is neither a number of seconds nor 'auto'",)),
    ("-0.01", ("positive number of seconds",)),
    ("nan", ("positive number of seconds",)),
])
def test_a_time_step_that_is_not_a_step_or_auto_is_refused(value: str, words) -> None:
    # Refused while the options are parsed: nothing is simulated, no folder is made.
    for arguments in (["simulate", *SHORT], ["sweep", "--duration", "20", "--out", "unused"]):
        result = _run(*arguments, "--dt", value)
        assert_clean_error(result, "--dt", *words)
