"""The core commands end to end: simulate, demo, validate, bench."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from tests.test_reconstruction_report import check_quick_reconstruction_section

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def runner() -> CliRunner:
    return CliRunner()


def test_simulate_writes_summary_series_and_figures(runner, tmp_path):
    result = runner.invoke(cli, [
        "simulate", "--omega", "12.6", "--duration", "200",
        "--out", str(tmp_path / "run.parquet"), "--json", str(tmp_path / "summary.json"),
        "--report", str(tmp_path / "figures"),
    ])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("natural_frequencies_hz", "gamma_ss", "period_s", "stick_durations_s",
                "slip_durations_s", "scheme", "dt_s", "wall_s"):
        assert key in summary
    assert len(summary["natural_frequencies_hz"]) == 10
    assert summary["scheme"] == "exponential"
    assert summary["gamma_ss"] == pytest.approx(1.007, abs=0.005)  # design notes: 1.007
    frame = pd.read_parquet(tmp_path / "run.parquet")
    assert {"time_s", "bit_speed_rad_s", "torque_on_bit_Nm"} <= set(frame.columns)
    assert len(frame) == 200 * 50 + 1
    assert (tmp_path / "figures" / "torque_speed.png").stat().st_size > 10_000


def test_simulate_stochastic_run_differs_from_deterministic(runner, tmp_path):
    outputs = []
    for extra in ([], ["--seed", "1"]):
        path = tmp_path / f"s{len(extra)}.json"
        result = runner.invoke(cli, ["simulate", "--omega", "12.6", "--duration", "200",
                                     "--json", str(path), *extra])
        assert result.exit_code == 0, result.output
        outputs.append(json.loads(path.read_text())["gamma_ss"])
    assert outputs[0] != outputs[1]


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--omega", "12.6", "--scheme", "rk4"], "rk4"),
        (["--omega", "-3"], "omega must be a positive"),
        # A step the scheme cannot resolve, or one that skips output rows, is refused before
        # the run (it used to be accepted and blow up, or print "regime: None").
        (["--omega", "12.6", "--duration", "100", "--scheme", "paper", "--dt", "0.2"],
         "accuracy limit"),
        (["--omega", "12.6", "--duration", "100", "--scheme", "paper", "--dt", "0.05"],
         "output interval"),
        (["--omega", "12.6", "--string", "missing.toml"], "not found"),
    ],
)
def test_simulate_bad_input(runner, arguments, message):
    result = runner.invoke(cli, ["simulate", *arguments])
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output


def test_simulate_rejects_a_file_that_is_not_a_parameter_file(runner, tmp_path):
    bad = tmp_path / "params.toml"
    bad.write_text("[law]\neffects = []\n")
    result = runner.invoke(cli, ["simulate", "--omega", "12", "--params", str(bad)])
    assert result.exit_code == 2 and "not a drillid parameter file" in result.output


@pytest.mark.slow  # 32-33 s measured (two workers, idle): over the marker's 20 s
def test_demo_runs_and_saves_figures(runner, tmp_path):
    result = runner.invoke(cli, ["demo", "--report", str(tmp_path), "--duration", "200",
                                 "--quick"])
    assert result.exit_code == 0, result.output
    assert "gamma" in result.output
    assert (tmp_path / "response" / "bit_speed.png").exists()
    assert json.loads((tmp_path / "response_summary.json").read_text())["scheme"]
    # The discrepancy story on the shipped record. Its data card says how it was made (hidden
    # effect and true values); the analysis never reads that part, the test checks against it.
    card = tomllib.loads((ROOT / "field_data" / "synthetic_field_record.toml").read_text())
    how_made = card["data"]["how_made"]
    hidden, truth = how_made["hidden_effect"], how_made["true_values"]
    story = json.loads((tmp_path / "story_summary.json").read_text())
    assert story["window_s"] == [0.0, 200.0] and story["n_folds"] == 3
    assert story["compare"]["where_it_fails"], "the written summary is missing"
    assert story["verdict"] == hidden
    assert f"verdict: {hidden}" in result.output
    # gamma and the regime are defined; the hidden effect is confirmed from the card, after
    # the verdict.
    assert "gamma, the stick-slip severity: (w_max - w_min) / (2 Omega)" in result.output
    assert "regime 1: periodic" in result.output
    reveal = f"the diagnosis found the hidden effect, {hidden}"
    assert result.output.index(reveal) > result.output.index(f"verdict: {hidden}")
    assert story["hidden_effect"] == {"card_says": hidden, "found": True}
    winner = story["diagnosis"]["candidates"][0]
    assert winner["effect"] == hidden and winner["significant"] and winner["identifiable"]
    # The fitted strength of the effect is the generator's within 20 % (200 s of eta-driven
    # data; measured 3 % off for the gain and speed).
    for name, value in winner["parameters"].items():
        if name in truth:
            assert value == pytest.approx(truth[name], rel=0.2), name
    error = story["error"]
    # The cross-validated error with the hidden effect must fall clearly: measured 306 -> 245
    # N m (20 %); the test asks for at least 10 %.
    assert error["cv_rmse_after_Nm"] < 0.9 * error["cv_rmse_before_Nm"]
    assert error["fit_rmse_after_Nm"] < error["fit_rmse_before_Nm"]
    for name in ("residual_maps_paper.png", "before_after.png", "error_by_version.png",
                 f"residual_maps_{hidden}.png"):
        assert (tmp_path / "story" / name).stat().st_size > 10_000, name


@pytest.mark.slow  # 56-64 s measured (two workers, idle): over the marker's 20 s
def test_validate_quick_writes_the_report(runner, tmp_path):
    out = tmp_path / "validation.md"
    result = runner.invoke(cli, ["validate", "--quick", "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    for heading in ("## Natural frequencies", "## Deterministic response", "## Convergence",
                    "## Severity against top speed"):
        assert heading in text
    assert (tmp_path / "figures" / "validation_gamma.png").exists()
    check_quick_reconstruction_section(text, tmp_path / "figures")


def test_bench_quick_prints_table_and_json(runner, tmp_path):
    out = tmp_path / "bench.json"
    result = runner.invoke(cli, ["bench", "--cases", "B1", "--quick", "--json", str(out)])
    assert result.exit_code == 0, result.output
    payload = json.loads(out.read_text())
    case = payload["cases"]["B1"]
    assert case["schemes"]["exponential"]["wall_s"] > 0
    assert "compile, cold" in result.output
    # The default runs at the step chosen by accuracy, and that step keeps its promise against
    # the converged reference; the hand-written reference agrees with drillid's paper scheme.
    assert case["step_choice"]["converged"]
    assert case["schemes"]["exponential"]["dt_s"] == case["step_choice"]["dt_s"]
    for entry in case["schemes"].values():
        assert abs(entry["gamma_error"]) <= 5e-4 and abs(entry["period_error"]) <= 5e-4
    independent = case["schemes"]["reference (hand-written C, paper scheme)"]
    assert independent["gamma"] == pytest.approx(case["schemes"]["paper"]["gamma"], rel=1e-6)
    assert case["speedup_vs_reference"] > 1
    result = runner.invoke(cli, ["bench", "--cases", "B9"])
    assert result.exit_code == 2 and "unknown case" in result.output
