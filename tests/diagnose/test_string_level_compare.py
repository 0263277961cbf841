"""String level of ``drillid compare``: cycle statistics, torques included, measured vs simulated.

The record is a 250-s twin with hidden stiction (the bit sticks: 27 complete cycles), smoothed
over 0.1 s with the generator's default sensor noise (100 N m on the torque, 0.05 rad/s on the
speed) and eta (std 1.4 %). Simulated with the TRUE law and values, the only differences from
the record are eta and the sensor noise, so the torque statistics must agree within the
sampling error of the record's cycle mean.

Measured tolerance (seeds 0-19 of this record, 27-28 cycles each): the simulated-minus-measured
relative error of ``torque_stick_onset_Nm`` was at most 0.67 % (std 0.32 %) and that of
``torque_slip_top_Nm`` at most 2.2 % (std 0.96 %, mean -0.5 %), never more than 3.1 standard
errors of the record's cycle mean (spread / sqrt(cycles): 0.2-0.35 % and 0.65-1.2 %). The
tolerances below are 1.5 % and 3 %; seed 0 gives +0.30 % and +0.55 %. The paper's law (no
stiction) is 1.9 % off at the stick onset: beyond the tolerance, so the check discriminates.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from drillid import synth
from drillid.cli.common import DEFAULT_PARAMS
from drillid.cli.compare import echo_dynamic_level
from drillid.cli.main import cli
from drillid.data.cycles import CycleTargets
from drillid.diagnose.compare import dynamic_comparison
from drillid.diagnose.dynamic import TORQUE_STATISTICS
from drillid.diagnose.report import compare_markdown
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription

STRING = StringDescription.from_toml(synth.FIELD_STRING)
PAPER = ModelParameters.paper()
#: Relative tolerance of the true model's torque statistics (module docstring).
TOLERANCE = {"torque_stick_onset_Nm": 0.015, "torque_slip_top_Nm": 0.03}


@pytest.fixture(scope="module")
def sticking() -> synth.SyntheticRecord:
    return synth.generate(hidden="stiction", duration=250.0, seed=0)


@pytest.fixture(scope="module")
def true_result(sticking) -> dict:
    return dynamic_comparison(sticking.frame, sticking.law, sticking.values, STRING)


@pytest.fixture(scope="module")
def paper_result(sticking) -> dict:
    return dynamic_comparison(sticking.frame, PAPER.law, PAPER.values, STRING)


def test_true_model_reproduces_the_records_torque_statistics(sticking, true_result) -> None:
    measured, simulated = true_result["measured"], true_result["simulated"]
    # The existing statistics are all still there.
    for key in ("period_s", "stick_s", "slip_s", "gamma", "peak_speed_rad_s",
                "min_speed_rad_s"):
        assert key in measured and key in simulated
    targets = CycleTargets.from_record(sticking.frame, true_result["omega_rad_s"],
                                       threshold_rad_s=true_result["stick_threshold_rad_s"])
    for key in TORQUE_STATISTICS:
        assert math.isfinite(measured[key]) and math.isfinite(simulated[key]), key
        # The measured value is CycleTargets' on the record, with the comparison's threshold.
        assert measured[key] == pytest.approx(targets.statistics[key].value)
        error = true_result["relative_errors"][key]
        assert error == pytest.approx((simulated[key] - measured[key]) / abs(measured[key]))
        assert abs(error) < TOLERANCE[key], (key, error)
    assert np.all(np.isfinite(true_result["simulated_torque"]))
    assert true_result["n_scored_statistics"] == 7  # all but the lowest speed


def test_the_paper_law_misses_the_stick_onset_torque(paper_result) -> None:
    """The law without stiction never sticks: its stick lasts 0 s (a -100 % error where the
    record sticks, counted in the mean, not left out of it), it slips for the whole cycle, and
    its torque approaching stick is outside the true model's tolerance."""
    simulated = paper_result["simulated"]
    assert simulated["stick_s"] == 0.0 and simulated["slip_s"] == simulated["period_s"]
    assert paper_result["relative_errors"]["stick_s"] == -1.0
    assert abs(paper_result["relative_errors"]["torque_stick_onset_Nm"]) > TOLERANCE[
        "torque_stick_onset_Nm"]
    assert paper_result["n_scored_statistics"] == 7


def test_fewer_than_two_cycles_gives_nan_torques(sticking) -> None:
    short = sticking.frame.iloc[:600].reset_index(drop=True)  # 12 s: at most one cycle
    result = dynamic_comparison(short, sticking.law, sticking.values, STRING, warmup_s=20.0)
    for key in TORQUE_STATISTICS:
        assert math.isnan(result["measured"][key])
        assert math.isnan(result["relative_errors"][key])


def test_tables_of_one_and_two_models(true_result, paper_result, capsys) -> None:
    echo_dynamic_level([("before", PAPER.law.label, paper_result)])
    single = capsys.readouterr().out
    header = single.splitlines()[1].split()
    assert header == ["statistic", "measured", "model", "error"]
    assert "torque_slip_top_Nm" in single and "over 7" in single

    echo_dynamic_level([("before", PAPER.law.label, paper_result),
                        ("after", "true", true_result)])
    double = capsys.readouterr().out
    assert "before (error %)" in double and "after (error %)" in double
    assert "over 7" in double

    text = compare_markdown({"rmse_Nm": 1.0, "nrmse": 0.1, "cv_rmse_Nm": 1.0, "n_used": 1,
                             "n_samples": 1}, [], PAPER.law.label, [], paper_result,
                            dynamic_after=true_result, after_label="true")
    assert f"| before: {PAPER.law.label} | error | after: true | error |" in text
    row = next(line for line in text.splitlines() if line.startswith("| torque_stick_onset_Nm"))
    assert row.count("|") == 7


def test_compare_after_shows_the_string_level_before_and_after(sticking, tmp_path: Path
                                                               ) -> None:
    data, _ = synth.write_record(tmp_path / "record.csv", record=sticking)
    true_params = ModelParameters(law=sticking.law, values=sticking.values).write(
        tmp_path / "true.toml")
    out = tmp_path / "compare.json"
    # A fixed smoothing and the first 200 s keep the two law-level comparisons fast.
    result = CliRunner().invoke(cli, [
        "compare", str(data), "--params", str(DEFAULT_PARAMS),
        "--after", str(true_params), "--smoothing", "0.1", "--window", "0:200",
        "--json", str(out)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    heading = next(i for i, line in enumerate(lines) if line.startswith("dynamic level"))
    assert lines[heading + 1].split() == ["statistic", "measured", "before", "(error", "%)",
                                          "after", "(error", "%)"]
    table = "\n".join(lines[heading:])
    for key in ("period_s", "stick_s", *TORQUE_STATISTICS):
        assert key in table
    # No --string: the output and the JSON say the shipped field string was used.
    assert "string of the dynamic level: the shipped field string" in result.output
    payload = json.loads(out.read_text())
    before, after = payload["dynamic_level"], payload["dynamic_level_after"]
    assert before["string"] == "the shipped field string (default)"
    assert after["model"] == sticking.law.label and before["model"] == PAPER.law.label
    assert set(TORQUE_STATISTICS) <= set(after["simulated"])
    assert after["mean_abs_relative_error"] < before["mean_abs_relative_error"]
    assert after["n_scored_statistics"] == before["n_scored_statistics"] == 7


def test_demo_string_level_before_and_after(sticking, tmp_path: Path, capsys) -> None:
    """The demo's step after the refit: the paper's law and the law with the effect, measured
    vs model, in the story summary's ``string_level``."""
    from drillid.cli.demo import _string_level
    from drillid.data import load_measurements

    _, card = synth.write_record(tmp_path / "record.csv", record=sticking)
    record = load_measurements(card, min_cycles=0)
    level = _string_level(record, PAPER, sticking.law, sticking.values)
    out = capsys.readouterr().out
    assert "before (error %)" in out and "after (error %)" in out
    assert set(level) == {"measured", "before", "after"}
    assert level["before"]["model"] == PAPER.law.label
    assert level["after"]["model"] == sticking.law.label
    assert (level["after"]["mean_abs_relative_error"]
            < level["before"]["mean_abs_relative_error"])


def test_compare_and_the_cycle_calibration_read_one_set_of_cycle_statistics(
        sticking, true_result, tmp_path: Path) -> None:
    """``drillid compare`` (its string level's measured column) and ``drillid calibrate --level
    cycles`` (its targets) measure a record's cycles with one definition
    (:func:`drillid.data.cycles.record_cycles`): the same numbers for the same record."""
    from drillid.data import load_measurements
    from drillid.identify.calibration import _record_frame

    data, _ = synth.write_record(tmp_path / "record.csv", record=sticking)
    record = load_measurements(data, nan_policy="mask", min_cycles=0)
    compared = dynamic_comparison(record, sticking.law, sticking.values, STRING)
    targets = CycleTargets.from_record(_record_frame(record), compared["omega_rad_s"])
    for name, statistic in targets.statistics.items():
        assert compared["measured"][name] == pytest.approx(statistic.value, rel=1e-12), name
    assert compared["stick_threshold_rad_s"] == pytest.approx(targets.threshold_rad_s)
    assert {"period_s", "stick_s", "gamma"} <= set(targets.statistics)
