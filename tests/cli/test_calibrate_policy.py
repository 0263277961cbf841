"""``calibrate --effects`` follows the one fitting policy: the effect's constants are held."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.model.law import BitRockLaw

TRUE_B0 = BitRockLaw.named("paper").parameters["b0"].default


@pytest.mark.slow
def test_calibrate_with_wob_coupling_recovers_b0_within_its_standard_error(
        tmp_path: Path) -> None:
    record = tmp_path / "wob.csv"
    runner = CliRunner()
    made = runner.invoke(cli, ["synth", "--hidden", "wob_coupling", "--duration", "300",
                               "--seed", "5", "--out", str(record)])
    assert made.exit_code == 0, made.output
    summary_path = tmp_path / "s.json"
    result = runner.invoke(cli, ["calibrate", str(record), "--effects", "wob_coupling",
                                 "--out", str(tmp_path / "p.toml"), "--json",
                                 str(summary_path)])
    assert result.exit_code == 0, result.output
    summary = json.loads(summary_path.read_text())
    parameters, errors = summary["parameters"], summary["std_errors"]
    # The reference WOB is a data constant: held, never fitted (no standard error).
    assert "wob_reference_N" in summary["fixed"]
    assert errors.get("wob_reference_N") is None
    assert abs(parameters["b0"] - TRUE_B0) < 2.0 * errors["b0"], (parameters["b0"], errors["b0"])
    assert parameters["wob_exponent"] == pytest.approx(1.0, abs=max(3 * errors["wob_exponent"],
                                                                     0.05))


def _hopeless(kind: str, tmp_path: Path) -> Path:
    import numpy as np

    from drillid.synth import law_record

    law = BitRockLaw.named("paper")
    frame = law_record(law, law.parameters.defaults(), duration=120.0, seed=2)
    rng = np.random.default_rng(2)
    if kind == "constant_speed":
        frame["bit_speed_rad_s"] = 12.6 + rng.normal(0.0, 0.02, len(frame))
    elif kind == "torque_without_speed":
        frame["torque_on_bit_Nm"] = 7000.0 + rng.normal(0.0, 300.0, len(frame))
    elif kind == "one_cycle":
        # The first stick phase and the slip that follows it, nothing more.
        stick = frame.attrs["stick"]
        starts = np.flatnonzero(np.diff(stick.astype(int)) == 1) + 1
        frame = frame.iloc[: starts[1] if starts[0] == 0 else starts[0]].copy()
        if len(frame) < 200:  # the record began in slip: keep the first full slip instead
            frame = law_record(law, law.parameters.defaults(), duration=12.0, seed=2)
    path = tmp_path / f"{kind}.csv"
    frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(("kind", "message"), [
    ("constant_speed", "bit speed spans only"),
    ("torque_without_speed", "does not depend on the bit speed"),
    ("one_cycle", "slip phase"),
])
def test_hopeless_records_get_a_message_naming_what_they_lack(kind: str, message: str,
                                                              tmp_path: Path) -> None:
    path = _hopeless(kind, tmp_path)
    result = CliRunner().invoke(cli, ["calibrate", str(path), "--out",
                                      str(tmp_path / "p.toml")])
    assert result.exit_code == 2, result.output
    assert message in result.output, result.output
    assert not (tmp_path / "p.toml").exists()


@pytest.mark.parametrize("value", ["fast", "-1", "0"])
def test_a_bad_smoothing_is_refused_with_the_allowed_values(value: str, tmp_path: Path) -> None:
    record = _hopeless("constant_speed", tmp_path)  # never read: the option fails first
    result = CliRunner().invoke(cli, ["calibrate", str(record), "--smoothing", value, "--out",
                                      str(tmp_path / "p.toml")])
    assert result.exit_code == 2, result.output
    assert "--smoothing" in result.output
    assert "auto, none or a window in seconds" in result.output or "positive time" in (
        result.output)
