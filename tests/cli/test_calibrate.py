"""``drillid calibrate``: outputs, round trip into simulate, bad inputs, the real record."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.common import DEFAULT_STRING
from drillid.cli.main import cli
from drillid.identify.lawfit import synthetic_record
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

LAW = BitRockLaw.named("paper")


@pytest.fixture(scope="module")
def twin_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("twin") / "twin.csv"
    synthetic_record(LAW, LAW.parameters.defaults(), duration=200.0, seed=4).to_csv(path,
                                                                                  index=False)
    return path


@pytest.fixture(scope="module")
def calibrated(twin_csv, tmp_path_factory):
    folder = tmp_path_factory.mktemp("out")
    out, summary, report = folder / "params.toml", folder / "summary.json", folder / "report"
    result = CliRunner().invoke(cli, ["calibrate", str(twin_csv), "--out", str(out),
                                      "--json", str(summary), "--report", str(report),
                                      "--starts", "2"])
    assert result.exit_code == 0, result.output
    return out, summary, report


def test_calibrate_writes_parameters_summary_and_report(calibrated, twin_csv):
    out, summary_path, report = calibrated
    parameters = ModelParameters.read(out)
    assert parameters.law.effect_names == ["hysteresis"]
    assert parameters.values["b0"] == pytest.approx(-3478.0, rel=0.3)
    assert parameters.std_errors["b0"] > 0
    assert len(parameters.metadata["data_sha256"]) == 64
    assert parameters.metadata["drillid_version"]
    assert parameters.psd is not None
    summary = json.loads(summary_path.read_text())
    for key in ("parameters", "std_errors", "fit_rmse_Nm", "n_samples_used", "n_samples_masked",
                "ipopt_status"):
        assert key in summary
    assert summary["n_samples_used"] + summary["n_samples_masked"] == len(
        open(twin_csv).readlines()) - 1
    for name in ("torque_speed.png", "residuals.png", "psd_fit.png", "summary.md"):
        assert (report / name).stat().st_size > 0


def test_calibrated_file_round_trips_into_simulate(calibrated):
    out, _, _ = calibrated
    parameters = ModelParameters.read(out)
    string = StringDescription.from_toml(DEFAULT_STRING)
    result = Simulator(string, parameters.law).run(12.6, 100.0, parameters.values)
    assert np.isfinite(result.bit_speed).all() and result.bit_speed.max() > 12.6
    command = CliRunner().invoke(cli, ["simulate", "--params", str(out), "--omega", "12.6",
                                       "--duration", "100"])
    assert command.exit_code == 0, command.output
    assert "gamma" in command.output


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--columns", "time=time_s,bit_speed=bit_speed_rad_s,torque_on_bit=TORQUE"], "TORQUE"),
        (["--effects", "no_such_effect"], "unknown effect 'no_such_effect'"),
        (["--law", "magic"], "unknown law 'magic'"),
        (["--fix", "b1"], "NAME=VALUE"),
    ],
)
def test_bad_inputs_give_clear_errors(twin_csv, tmp_path, arguments, message):
    result = CliRunner().invoke(cli, ["calibrate", str(twin_csv), "--out",
                                      str(tmp_path / "p.toml"), *arguments])
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output


def test_missing_torque_column_names_the_column(tmp_path):
    frame = synthetic_record(LAW, LAW.parameters.defaults(), duration=60.0, seed=1)
    path = tmp_path / "no_torque.csv"
    frame.drop(columns=["torque_on_bit_Nm"]).to_csv(path, index=False)
    result = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(tmp_path / "p.toml")])
    assert result.exit_code == 2
    assert "torque_on_bit_Nm" in result.output and "--columns" in result.output


@pytest.mark.realdata
@pytest.mark.slow
def test_real_lab_record_mat_and_csv_agree(lab_data_dir):
    from drillid.reports.lab_calibration import calibrate_lab

    results = calibrate_lab(lab_data_dir)
    mat, csv = results["mat"]["fit"], results["csv"]["fit"]
    for fit in (mat, csv):
        assert fit.ipopt_status_ == "Solve_Succeeded"
        # Torques are 0.5-4 N m; a fit worse than 0.25 N m would miss the loop entirely.
        assert fit.fit_rmse_Nm_ < 0.25
        assert -3.0 < fit.params_["b0"] < 0.0  # lab scale, not the field's -3478
    for name in csv.free_:
        assert mat.params_[name] == pytest.approx(csv.params_[name], rel=1e-5)


def test_records_without_full_stick_calibrate_with_min_cycles_zero(tmp_path):
    """The paper's printed law never fully sticks: the default check refuses such a record and
    says how to accept it; ``--min-cycles 0`` (what ``drillid diagnose`` prints) fits it."""
    from drillid import synth

    path = tmp_path / "no_stick.csv"
    synth.generate(duration=120.0, seed=2).frame.to_csv(path, index=False)
    refused = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(tmp_path / "a.toml"),
                                       "--starts", "1"])
    assert refused.exit_code == 2
    assert "too few stick-slip cycles" in refused.output and "--min-cycles 0" in refused.output
    out = tmp_path / "b.toml"
    accepted = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(out), "--starts",
                                        "1", "--min-cycles", "0"])
    assert accepted.exit_code == 0, accepted.output
    assert ModelParameters.read(out).values["b0"] == pytest.approx(-3478.0, rel=0.3)
    negative = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(out),
                                        "--min-cycles", "-1"])
    assert negative.exit_code == 2 and "--min-cycles" in negative.output
