"""Dynamic-level diagnosis (top_drive): twin records whose drive is known to the generator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from drillid import synth
from drillid.cli.main import cli
from drillid.diagnose.auto import AutoDiagnosis
from drillid.diagnose.dynamic import (
    INERT_FRACTION,
    dominant_period,
    score_dynamic_effect,
    simulate_record,
    slow_speed,
)
from drillid.errors import ConfigError, DataError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

STRING = StringDescription.from_toml(synth.FIELD_STRING)
LAW = BitRockLaw.named("paper")
BLOCKS = [(0.0, 50.0), (50.0, 100.0), (100.0, 150.0), (150.0, 200.0)]


@pytest.fixture(scope="module")
def simulator() -> Simulator:
    return Simulator(STRING, LAW, output_dt=0.02)


@pytest.fixture(scope="module")
def driven():
    return synth.generate(hidden="top_drive", duration=200.0, seed=5)


@pytest.fixture(scope="module")
def constant():
    return synth.generate(hidden=None, duration=200.0, seed=5)


def test_the_measured_drive_reproduces_a_top_drive_record(driven, simulator) -> None:
    """With the true law, driving by the measured top speed follows the slow bit speed."""
    score = score_dynamic_effect("top_drive", driven.frame, LAW, driven.values, STRING, BLOCKS,
                                 simulator=simulator)
    assert score["significant"] and score["identifiable"], score
    assert score["folds_improved"] == len(BLOCKS)
    assert score["improvement"] > 0.5
    # The generator's wander is 5 % of Omega: the effect moves the slow speed far above the
    # inertness floor.
    assert score["details"]["slow_speed_change_rms_rad_s"] > 10 * INERT_FRACTION * 12.6
    # The string level, reported beside the tests: the record's cycles are means over its
    # cycles (drillid.data.cycles.record_cycles, the one definition calibrate --level cycles
    # fits too), and the slow 5 % wander of the set speed averages out of them: the true law
    # reproduces the record's mean cycle (period, gamma, peak speed, torques; this law does
    # not stick) within 1 % with either drive. The drive shows in the slow speed, above.
    cycles = score["details"]["cycle_statistics"]
    assert cycles["n_scored_statistics"] >= 3
    assert cycles["mean_abs_relative_error_with"] < 0.01
    assert cycles["mean_abs_relative_error_without"] < 0.01


def test_a_constant_drive_is_inert_and_never_a_discovery(constant, simulator) -> None:
    score = score_dynamic_effect("top_drive", constant.frame, LAW, constant.values, STRING,
                                 BLOCKS, simulator=simulator)
    assert not score["identifiable"]
    assert "does nothing on these data" in score["reasons"][0]
    assert not score["significant"]
    cycles = score["details"]["cycle_statistics"]  # a constant drive leaves the cycles alone
    assert abs(cycles["mean_abs_relative_error_with"]
               - cycles["mean_abs_relative_error_without"]) < 0.005


def test_simulated_record_follows_the_generators_noise_free_truth(driven, simulator) -> None:
    """Against the generator's own noise-free run (same law, true top speed, with eta): the
    slow bit speed of the driven simulation stays within a fifth of the constant drive's error
    (measured 0.081 vs 0.48 rad/s at seed 5)."""
    period = dominant_period(driven.frame["bit_speed_rad_s"].to_numpy(), 50.0)
    assert 8.0 < period < 10.5  # the field cycle at 12.6 rad/s (about 9 s)
    window = int(round(3 * period * 50.0))
    truth = slow_speed(driven.truth.bit_speed, window)
    errors = {}
    for drive in ([], ["top_drive"]):
        run = simulate_record(driven.frame, LAW, driven.values, STRING, drive,
                              simulator=simulator)
        errors[bool(drive)] = float(np.sqrt(np.nanmean((slow_speed(run.bit_speed, window)
                                                        - truth) ** 2)))
    assert errors[True] < 0.2 * errors[False], errors


def test_bad_inputs_are_named(driven, simulator) -> None:
    with pytest.raises(ConfigError, match="law-level effect"):
        simulate_record(driven.frame, LAW, driven.values, STRING, ["viscous"],
                        simulator=simulator)
    with pytest.raises(ConfigError, match="already in the model"):
        score_dynamic_effect("top_drive", driven.frame, LAW.with_effects("top_drive"),
                             driven.values, STRING, BLOCKS)
    with pytest.raises(DataError, match="top_speed_rad_s"):
        simulate_record(driven.frame.drop(columns=["top_speed_rad_s"]), LAW, driven.values,
                        STRING, simulator=simulator)
    short = [(0.0, 1.0), (1.0, 2.0)]
    with pytest.raises(DataError, match="complete"):
        score_dynamic_effect("top_drive", driven.frame, LAW, driven.values, STRING, short,
                             simulator=simulator)


def test_cli_scores_top_drive_only_with_a_string(driven, tmp_path: Path) -> None:
    record = tmp_path / "driven.csv"
    driven.frame.to_csv(record, index=False)
    args = ["diagnose", str(record), "--law", "paper", "--effects", "top_drive,viscous",
            "--folds", "4"]
    out, report = tmp_path / "with.json", tmp_path / "report"
    result = CliRunner().invoke(cli, [*args, "--string", str(synth.FIELD_STRING),
                                      "--json", str(out), "--report", str(report)])
    assert result.exit_code == 0, result.output
    payload = json.loads(out.read_text())
    assert payload["verdict"] == "top_drive"
    best = payload["candidates"][0]
    assert best["level"] == "dynamic" and best["significant"] and best["identifiable"]
    # The report draws the slow speeds the verdict was scored on, and no torque model for it
    # (the law is unchanged).
    page = (report / "diagnosis.md").read_text()
    assert "dynamic_top_drive.png" in page
    assert (report / "dynamic_top_drive.png").stat().st_size > 20_000
    assert "**Verdict: top_drive**" in page
    out = tmp_path / "without.json"
    result = CliRunner().invoke(cli, [*args, "--json", str(out)])
    assert result.exit_code == 0, result.output
    payload = json.loads(out.read_text())
    assert payload["verdict"] is None
    assert "--string" in payload["not_scored"]["top_drive"]
    result = CliRunner().invoke(cli, [*args, "--string", str(tmp_path / "missing.toml"),
                                      "--json", str(out)])
    assert result.exit_code != 0
    assert "missing.toml" in result.output


@pytest.mark.slow
def test_auto_adds_top_drive_then_stops(driven) -> None:
    auto = AutoDiagnosis("paper", effects=["top_drive", "viscous"], n_folds=4,
                         string=STRING).fit(driven.frame)
    assert auto.added_ == ["top_drive"]
    assert auto.final_law_.effect_names == ["hysteresis", "top_drive"]
    last = auto.steps_[-1].diagnosis
    assert last["verdict"] is None
    assert [c["effect"] for c in last["candidates"]] == ["viscous"]


def test_dynamic_comparison_of_the_true_model_matches_the_cycles(driven, simulator) -> None:
    """``drillid compare``'s dynamic level on a twin: the true law and drive give the record's
    period and peak speed (eta and noise are the only differences)."""
    from drillid.diagnose.compare import dynamic_comparison

    result = dynamic_comparison(driven.frame, LAW, driven.values, STRING, simulator=simulator)
    assert result["drive"] == "measured"
    assert abs(result["relative_errors"]["period_s"]) < 0.05, result["relative_errors"]
    assert abs(result["relative_errors"]["peak_speed_rad_s"]) < 0.05, result["relative_errors"]
    with pytest.raises(ConfigError, match="drive must be"):
        dynamic_comparison(driven.frame, LAW, driven.values, STRING, drive="wrong")


def test_add_command_for_law_and_dynamic_verdicts() -> None:
    from drillid.diagnose.report import add_command

    assert add_command("r.csv", ["hysteresis"], "stiction") == (
        "drillid calibrate r.csv --law paper --effects stiction --min-cycles 0 --out "
        "calibrated.toml")
    # A dynamic verdict leaves the law as it is and drives the simulation by the top speed.
    assert add_command("r.csv", ["hysteresis"], "top_drive", "s.toml") == (
        "drillid calibrate r.csv --law paper --min-cycles 0 --out calibrated.toml && drillid "
        "compare r.csv --params calibrated.toml --string s.toml")
    assert add_command("r.csv", ["top_drive"], "stiction") == (
        "drillid calibrate r.csv --law base --effects stiction --min-cycles 0 --out "
        "calibrated.toml")
