"""Bad inputs of drillid compare / diagnose give clear errors (exit code 2 or usage error)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.model.law import BitRockLaw
from drillid.synth import law_record


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> Path:
    law = BitRockLaw.named("paper")
    frame = law_record(law, law.parameters.defaults(), duration=60.0, seed=1)
    path = tmp_path_factory.mktemp("data") / "record.csv"
    frame.to_csv(path, index=False)
    return path


def _run(*args: str):
    return CliRunner().invoke(cli, list(args))


def test_needs_exactly_one_of_params_and_law(record: Path, tmp_path: Path) -> None:
    neither = _run("diagnose", str(record), "--json", str(tmp_path / "o.json"))
    assert neither.exit_code != 0 and "exactly one of --params" in neither.output
    both = _run("diagnose", str(record), "--law", "base", "--params", "calibration/paper.toml",
                "--json", str(tmp_path / "o.json"))
    assert both.exit_code != 0 and "exactly one of --params" in both.output


def test_unknown_effect_and_law(record: Path, tmp_path: Path) -> None:
    result = _run("diagnose", str(record), "--law", "paper", "--effects", "magic",
                  "--json", str(tmp_path / "o.json"))
    assert result.exit_code == 2 and "unknown effect 'magic'" in result.output
    result = _run("diagnose", str(record), "--law", "quantum", "--json", str(tmp_path / "o.json"))
    assert result.exit_code == 2 and "unknown law 'quantum'" in result.output


def test_missing_column_for_an_effect(record: Path, tmp_path: Path) -> None:
    result = _run("diagnose", str(record), "--law", "paper", "--effects", "wob_coupling",
                  "--json", str(tmp_path / "o.json"))
    assert result.exit_code == 2 and "wob_N" in result.output and "--columns" in result.output


def test_diagnose_writes_the_json_document(record: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "d.json"
    result = _run("diagnose", str(record), "--law", "paper", "--effects", "viscous",
                  "--folds", "3", "--json", str(out))
    assert result.exit_code == 0, result.output
    document = json.loads(out.read_text())
    assert set(document) >= {"model", "baseline", "candidates", "verdict"}
    assert document["candidates"][0]["effect"] == "viscous"
    for key in ("cv_rmse_Nm", "improvement", "folds_improved", "n_folds", "significant",
                "identifiable", "parameters", "explanation"):
        assert key in document["candidates"][0]


def test_compare_writes_predictions(record: Path, tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "pred.csv"
    result = _run("compare", str(record), "--predictions", str(out), "--no-dynamic")
    assert result.exit_code == 0, result.output
    predictions = pd.read_csv(out)
    assert list(predictions.columns[:6]) == ["time_s", "torque_on_bit_Nm", "torque_model_Nm",
                                             "residual_Nm", "phase", "used"]
