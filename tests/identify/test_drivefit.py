"""The drive fit: a PI drive's gains and inertia recovered from its top speed and torque."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.errors import DataError
from drillid.identify.drivefit import TopDriveFit
from drillid.model.gaussian import GaussianProcess
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate.runner import Simulator

TRUE = dict(inertia_kg_m2=1500.0, kp_N_m_s_rad=20000.0, ki_N_m_rad=3000.0)


@pytest.fixture(scope="module")
def twin() -> pd.DataFrame:
    """The paper's string and stochastic law driven by a PI drive (sticking and slipping at
    12.6 rad/s), 50 Hz, with sensor noise on the top speed (0.01 rad/s) and torque (100 N m)."""
    string = StringDescription.from_toml(resource_path(FIELD_STRING)).with_top_drive(
        "pi", **TRUE)
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    eta = GaussianProcess(parameters.psd, dt=0.02, duration=600.0).sample(1)
    result = Simulator(string, parameters.law).run(12.6, 600.0, parameters.values, eta=eta)
    assert result.metrics().gamma > 0.9  # stick-slip: the top speed swings
    frame = result.frame()
    frame = frame[frame["time_s"] >= 100.0].reset_index(drop=True)
    generator = np.random.default_rng(0)
    frame["top_speed_rad_s"] += generator.normal(0.0, 0.01, len(frame))
    frame["top_torque_Nm"] += generator.normal(0.0, 100.0, len(frame))
    return frame


def test_the_pi_gains_inertia_and_set_speed_are_recovered(twin):
    fit = TopDriveFit().fit(twin)
    assert fit.params_["kp_N_m_s_rad"] == pytest.approx(TRUE["kp_N_m_s_rad"], rel=0.01)
    assert fit.params_["ki_N_m_rad"] == pytest.approx(TRUE["ki_N_m_rad"], rel=0.03)
    assert fit.params_["inertia_kg_m2"] == pytest.approx(TRUE["inertia_kg_m2"], rel=0.05)
    assert fit.set_speed_ == pytest.approx(12.6, abs=1e-3)
    for name, value in TRUE.items():  # the truth within 4 standard errors (or 1 %)
        assert abs(fit.params_[name] - value) <= max(4 * fit.std_errors_[name], 0.01 * value)
    assert fit.r_squared_ > 0.99 and not fit.at_bound_
    assert fit.describe().startswith("the drive is a PI with inertia_kg_m2 = ")


def test_a_mean_top_speed_instead_of_the_fitted_set_speed_would_bias_the_integral_gain(twin):
    """Why the set speed is fitted: the mean top speed of this twin's noise-free 500 s is off
    by 1.2e-3 rad/s, and a set speed off by 1e-3 rad/s biases ki by more than 10 %."""
    offset = TopDriveFit(set_speed=float(twin["top_speed_rad_s"].mean()) + 1e-3).fit(twin)
    assert abs(offset.params_["ki_N_m_rad"] / TRUE["ki_N_m_rad"] - 1) > 0.1


def test_calibrate_level_drive_writes_a_driven_string_file(twin, tmp_path):
    data, out, summary = tmp_path / "top.csv", tmp_path / "driven.toml", tmp_path / "fit.json"
    twin.to_csv(data, index=False)
    result = CliRunner().invoke(cli, ["calibrate", str(data), "--level", "drive", "--out",
                                      str(out), "--json", str(summary)])
    assert result.exit_code == 0, result.output
    assert "the drive is a PI with" in result.output
    string = StringDescription.from_toml(out)
    assert string.top_drive.name == "pi"
    given = dict(string.top_drive.given)
    assert given["kp_N_m_s_rad"] == pytest.approx(TRUE["kp_N_m_s_rad"], rel=0.01)
    assert json.loads(summary.read_text())["top_drive"]["values"]["ki_N_m_rad"] == \
        pytest.approx(TRUE["ki_N_m_rad"], rel=0.03)


def test_a_record_without_top_torque_or_with_a_constant_top_is_refused(twin):
    with pytest.raises(DataError, match="no top_torque_Nm: map them with --columns"):
        TopDriveFit().fit(twin.drop(columns=["top_torque_Nm"]))
    constant = twin.assign(top_speed_rad_s=12.6)
    with pytest.raises(DataError, match="does not vary"):
        TopDriveFit().fit(constant)
    broken = twin.copy()
    broken.loc[10, "top_torque_Nm"] = np.nan
    with pytest.raises(DataError, match="NaN"):
        TopDriveFit().fit(broken)


def test_the_diagnosis_names_the_drive_when_the_record_has_its_torque(twin):
    from drillid.diagnose.dynamic import identify_drive

    found = identify_drive(twin)
    assert found["fitted"] and found["description"].startswith("the drive is a PI with")
    assert found["values"]["kp_N_m_s_rad"] == pytest.approx(TRUE["kp_N_m_s_rad"], rel=0.01)
    assert "[top_drive]" in found["top_drive_table"]
    assert identify_drive(twin.drop(columns=["top_torque_Nm"])) is None
    constant = identify_drive(twin.assign(top_speed_rad_s=12.6))
    assert not constant["fitted"] and "does not vary" in constant["reason"]


@pytest.mark.parametrize(("arguments", "message"), [
    ([], "missing DATA: --level drive fits the record's top speed and top torque"),
    (["{record_without_torque}"], "no top_torque_Nm: map them with --columns"),
    (["{record}", "--string", "{driven_string}"], "already has a [top_drive] table"),
])
def test_calibrate_level_drive_refuses_bad_input_with_its_reason(twin, tmp_path, arguments,
                                                                 message):
    paths = {"record": tmp_path / "top.csv", "record_without_torque": tmp_path / "bit.csv",
             "driven_string": tmp_path / "driven.toml"}
    twin.to_csv(paths["record"], index=False)
    twin.drop(columns=["top_torque_Nm"]).to_csv(paths["record_without_torque"], index=False)
    paths["driven_string"].write_text(resource_path(FIELD_STRING).read_text()
                                      + '\n[top_drive]\nname = "pi"\n')
    filled = [argument.format(**paths) for argument in arguments]
    result = CliRunner().invoke(cli, ["calibrate", *filled, "--level", "drive", "--out",
                                      str(tmp_path / "out.toml")])
    assert result.exit_code != 0
    assert message in result.output
    assert not (tmp_path / "out.toml").exists()  # nothing written
