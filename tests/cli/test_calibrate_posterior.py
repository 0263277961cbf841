"""``drillid calibrate --posterior N --posterior-out FILE``: the draws file and its checks."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.model.draws import PSD_COLUMNS, read_draws
from drillid.model.params_io import ModelParameters
from drillid.synth import generate


@pytest.mark.parametrize(("extra", "message"), [
    (["--posterior", "30"], "go together"),
    (["--posterior-out", "d.csv"], "go together"),
    (["--posterior", "30", "--posterior-out", "d.txt"], ".csv or\n.parquet|.csv or .parquet"),
    (["--posterior", "5", "--posterior-out", "d.csv"], "5 is not in the range|x>=20"),
    (["--posterior", "30", "--posterior-out", "d.csv", "--level", "drive"], "law level"),
])
def test_bad_posterior_options_are_refused_before_any_fit(tmp_path, extra, message):
    record = tmp_path / "r.csv"
    record.write_text("time_s,bit_speed_rad_s,torque_on_bit_Nm\n0,1,1\n")
    result = CliRunner().invoke(cli, ["calibrate", str(record), "--out",
                                      str(tmp_path / "p.toml"), *extra])
    assert result.exit_code != 0
    assert any(part in result.output.replace("\n", " ") for part in message.split("|")), \
        result.output


@pytest.mark.slow
def test_calibrate_writes_posterior_draws_with_their_diagnostics(tmp_path):
    record = tmp_path / "twin.csv"
    generate(duration=200.0, seed=4).frame.to_csv(record, index=False)
    draws_path = tmp_path / "draws.parquet"
    summary_path = tmp_path / "c.json"
    result = CliRunner().invoke(cli, [
        "calibrate", str(record), "--out", str(tmp_path / "p.toml"), "--posterior", "30",
        "--posterior-out", str(draws_path), "--posterior-method", "laplace", "--json",
        str(summary_path)])
    assert result.exit_code == 0, result.output
    law = ModelParameters.paper().law
    draws = read_draws(draws_path, law)
    assert draws.n == 30
    assert list(draws.frame.columns) == [*law.parameters.names, *PSD_COLUMNS]
    # b1 is fixed by default: every draw holds the calibrated value.
    fitted = ModelParameters.read(tmp_path / "p.toml")
    assert (draws.frame["b1"] == fitted.values["b1"]).all()
    assert draws.frame["b0"].std() > 0 and draws.frame["a"].std() > 0
    posterior = json.loads(summary_path.read_text())["posterior"]
    assert posterior["method"] == {"law": "laplace", "psd": "laplace"}
    assert set(posterior["diagnostics"]["law"]) >= {"k_hat", "converged"}
    assert posterior["not_drawn"]["b1"] == "fixed"
    assert "Posterior: 30 draws" in result.output
    assert "give --string" in result.output
    assert isinstance(pd.read_parquet(draws_path), pd.DataFrame)
