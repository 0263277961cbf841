"""``drillid control-report --quick``: the page, its figure and its computed claims."""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli


@pytest.mark.slow
def test_the_quick_control_page_reports_every_drive_with_computed_numbers(tmp_path):
    out = tmp_path / "docs" / "control.md"
    result = CliRunner().invoke(cli, ["control-report", "--quick", "--workers", "1",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert (tmp_path / "docs" / "figures" / "control_drives.png").stat().st_size > 10_000
    assert "**Quick run**" in text and "nan" not in text.lower()
    # The mechanism's numbers: the pipe's impedance and the printed law's slope at 12.6 rad/s.
    assert "Z = J sqrt(G rho) = 465 N m s/rad" in text
    assert "falls with the bit speed at 118 N m s/rad" in text
    # Deterministic severity of the printed law at 1, 6, 12.6, 20.5, 27 rad/s, drive by drive.
    printed = text[text.index("## Printed law"):text.index("## Reconstructed law")]
    rows: dict[str, str] = {}
    for drive, values in re.findall(r"^\| (constant|pi|softtorque|ztorque) \| ([\d., ]+) \|",
                                    printed, re.MULTILINE):
        rows.setdefault(drive, values)  # the severity table comes first
    clamped = [float(v) for v in rows["constant"].split(",")]
    matched = [float(v) for v in rows["ztorque"].split(",")]
    assert clamped[2] == pytest.approx(1.007, abs=0.002)  # the paper's case sticks and slips
    assert max(matched[1:]) < 0.05  # the matched drive removes it from 6 rad/s up
    for section in ("## Printed law", "## Reconstructed law", "## Where it fails"):
        assert section in text
