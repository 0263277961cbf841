"""Every command that takes files or settings refuses bad ones with a clear message."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["validate", "--params", "missing.toml", "--quick", "--out", "v.md"],
         "parameter file not found"),
        (["validate", "--string", "missing.toml", "--quick", "--out", "v.md"], "not found"),
        (["design-report", "--params", "missing.toml", "--quick", "--workers", "1", "--out",
          "d.md"], "parameter file not found"),
        (["robust-design", "--omega-range", "9:4"], "empty or reversed"),
        (["robust-design", "--grid", "6by4"], "--grid must look like 6x4"),
        (["robust-design", "--risk", "2", "--workers", "1", "--duration", "20"],
         "risk must lie strictly between 0 and 1"),
        (["robust-design", "--params", "missing.toml", "--workers", "1"],
         "parameter file not found"),
        (["stochastic", "--omega", "12.6", "--params", "missing.toml", "--out", "x"],
         "missing.toml"),
        (["demo", "--record", "missing.toml", "--duration", "5"], "missing.toml"),
        (["simulate", "--duration", "20"], "Missing option '--omega'"),
        (["simulate", "--omega", "12.6", "--duration", "-5"],
         "Invalid value for '--duration': must be a positive number of seconds, got -5"),
    ],
)
def test_bad_input_is_a_clear_error(arguments, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, arguments)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output
