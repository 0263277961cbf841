"""``drillid calibrate``: outputs, round trip into simulate, bad inputs, the real record."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.common import DEFAULT_STRING
from drillid.cli.main import cli
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator
from drillid.synth import law_record

LAW = BitRockLaw.named("paper")


@pytest.fixture(scope="module")
def twin_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("twin") / "twin.csv"
    law_record(LAW, LAW.parameters.defaults(), duration=200.0, seed=4).to_csv(path,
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
    # Enough cycles: their statistics are reported. The twin's cycles are 1-3 s of stick and
    # 3-7 s of slip (law_record's defaults).
    cycles = summary["cycles"]
    assert cycles["n_cycles"] >= 3 and "skipped" not in cycles
    assert 5.0 < cycles["mean_period_s"] < 9.0 and 1.0 < cycles["mean_stick_s"] < 3.0
    assert parameters.metadata["n_cycles"] == cycles["n_cycles"]


def test_noise_floor_is_reported_and_kept_out_of_the_eta_psd(calibrated):
    out, summary_path, report = calibrated
    parameters = ModelParameters.read(out)
    psd = json.loads(summary_path.read_text())["psd"]
    noise = psd["noise"]
    assert noise["fitted"] and noise["psd_per_hz"] > 0.0 and not noise["at_lower_bound"]
    # The twin's sensor noise is 0.5 % of the RMS torque (~60 N m); what T / T_law - 1 shows
    # also holds the law's misfit, so the equivalent white noise is larger, but of that order.
    assert 30.0 < psd["torque_noise_Nm"] < 500.0
    assert parameters.metadata["torque_noise_Nm"] == pytest.approx(psd["torque_noise_Nm"])
    assert parameters.metadata["psd_noise_psd_per_Hz"] == pytest.approx(noise["psd_per_hz"])
    # [psd] (what simulations read) is the eta part alone: at Nyquist (25 Hz) it lies below the
    # floor, which a PSD with the floor folded in never could.
    for name, value in psd["parameters"].items():
        assert parameters.psd.values[name] == pytest.approx(value)
    assert float(parameters.psd(np.array([25.0]))[0]) < noise["psd_per_hz"]
    assert "torque noise" in (report / "summary.md").read_text()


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
    frame = law_record(LAW, LAW.parameters.defaults(), duration=60.0, seed=1)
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


def test_record_without_stick_calibrates_on_defaults(tmp_path):
    """A torsional oscillation that never sticks has no cycles: the slip-sample fit needs none,
    so calibrate works on its defaults and says that the cycle-based outputs are skipped."""
    frame = law_record(LAW, LAW.parameters.defaults(), duration=120.0, stick=False)
    assert frame["bit_speed_rad_s"].min() > 1.0  # never sticks
    path = tmp_path / "no_stick.csv"
    frame.to_csv(path, index=False)
    out, summary_path = tmp_path / "P.toml", tmp_path / "S.json"
    result = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(out),
                                      "--json", str(summary_path)])
    assert result.exit_code == 0, result.output
    summary = json.loads(summary_path.read_text())
    skips = [w for w in summary["warnings"] if "cycle-based outputs" in w and "skipped" in w]
    assert len(skips) == 1 and "0 complete stick-slip cycle" in skips[0]
    assert summary["cycles"]["n_cycles"] == 0 and "skipped" in summary["cycles"]
    assert "mean_period_s" not in summary["cycles"]
    parameters = ModelParameters.read(out)
    assert skips[0] in parameters.metadata["warnings"]
    assert parameters.values["b0"] == pytest.approx(-3478.0, rel=0.3)
    assert "warning: only 0 complete stick-slip cycle(s)" in result.output
    # The mean cycle needs cycles: still a clear error, before any fitting.
    refused = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(tmp_path / "m.toml"),
                                       "--target", "mean_cycle"])
    assert refused.exit_code == 2
    assert "--target mean_cycle" in refused.output and "--target slip" in refused.output
    assert "Traceback" not in refused.output
    negative = CliRunner().invoke(cli, ["calibrate", str(path), "--out", str(out),
                                        "--min-cycles", "-1"])
    assert negative.exit_code == 2 and "--min-cycles" in negative.output


def test_synth_then_calibrate_on_defaults(tmp_path):
    # drillid synth's field record (the paper's printed law never fully sticks, 0.1 s window
    # smoothing, sensor noise) goes straight into drillid calibrate.
    record = tmp_path / "rec.csv"
    made = CliRunner().invoke(cli, ["synth", "--out", str(record), "--duration", "120",
                                    "--seed", "2"])
    assert made.exit_code == 0, made.output
    out, summary_path = tmp_path / "P.toml", tmp_path / "S.json"
    result = CliRunner().invoke(cli, ["calibrate", str(record), "--out", str(out),
                                      "--json", str(summary_path)])
    assert result.exit_code == 0, result.output
    summary = json.loads(summary_path.read_text())
    assert summary["cycles"]["n_cycles"] < 3 and "skipped" in summary["cycles"]
    assert ModelParameters.read(out).values["b0"] == pytest.approx(-3478.0, rel=0.3)
