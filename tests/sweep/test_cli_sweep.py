"""``drillid sweep`` end to end: interrupt and resume, bad input, refusal to mix results."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.sweep.store import ResultStore
from tests.sweep.interrupt import kill_once_stored, run_sweep_command

REPOSITORY = Path(__file__).resolve().parents[2]
SMALL = ["--omega", "6:9:3", "--samples", "2", "--duration", "150", "--no-progress"]


def _sweep_command(out: Path, *options: str) -> list[str]:
    # The console script of the interpreter running the tests (same venv).
    script = Path(sys.executable).with_name("drillid")
    return [str(script), "sweep", "--out", str(out), *options]


@pytest.mark.slow
def test_interrupted_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    """Kill the sweep (SIGKILL, its whole process group) once some rows are stored, rerun the
    same command: the table equals an uninterrupted run, and nothing is computed twice."""
    options = ["--omega", "6:12:2", "--samples", "30", "--duration", "400", "--workers", "1",
               "--chunk", "2", "--no-progress"]
    interrupted = tmp_path / "interrupted"
    stored_before = kill_once_stored(interrupted, options)
    assert 0 < stored_before < 120
    computed, already = run_sweep_command(interrupted, options)
    assert already == stored_before and computed == 120 - stored_before

    reference = tmp_path / "reference"
    run_sweep_command(reference, options)
    resumed, uninterrupted = ResultStore(interrupted).table(), ResultStore(reference).table()
    assert not resumed.duplicated(["omega_index", "sample"]).any()
    assert len(resumed) == 120
    pd.testing.assert_frame_equal(resumed, uninterrupted, check_exact=True)
    summary = json.loads((interrupted / "summary.json").read_text())
    assert [row["n"] for row in summary["per_omega"]] == [30, 30, 30, 30]
    assert set(summary["per_omega"][0]) >= {"omega", "n", "gamma_mean", "gamma_q05",
                                            "gamma_q95", "p_exceed", "p_exceed_low",
                                            "p_exceed_high"}


@pytest.mark.parametrize(("options", "message"), [
    (["--omega", "27:6:1"], "empty or reversed"),
    (["--omega", "6:5.5:1"], "empty or reversed"),
    (["--samples", "0"], "samples must be at least 1"),
    (["--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"],
     "cannot reach the Dask scheduler"),
])
def test_bad_input_is_refused_and_nothing_is_written(tmp_path, options, message):
    out = tmp_path / "out"
    arguments = ["sweep", "--out", str(out), "--omega", "6:9:3", "--samples", "2",
                 "--duration", "150", "--no-progress", *options]
    result = CliRunner().invoke(cli, arguments)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not out.exists()


def test_folder_of_another_configuration_is_refused(tmp_path):
    out = tmp_path / "out"
    runner = CliRunner()
    first = runner.invoke(cli, ["sweep", "--out", str(out), *SMALL, "--workers", "1"])
    assert first.exit_code == 0, first.output
    parts = sorted(p.name for p in (out / "results").iterdir())
    second = runner.invoke(cli, ["sweep", "--out", str(out), *SMALL, "--workers", "1",
                                 "--seed", "3"])
    assert second.exit_code == 2
    assert "different configuration" in second.output and "root_seed" in second.output
    assert sorted(p.name for p in (out / "results").iterdir()) == parts
    assert (out / "envelope.png").is_file() and (out / "convergence.png").is_file()
