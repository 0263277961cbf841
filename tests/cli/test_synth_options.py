"""``drillid synth --law-values`` and ``--top-oscillation``: what they make and how they refuse.

``--law-values`` exists to make records the printed law cannot (a velocity-weakening law whose
bit fully sticks); ``--top-oscillation`` to make a top speed that is one clean spectral line.
The records are short (60-120 s) so that the tests stay fast.
"""

from __future__ import annotations

import shlex
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.cli.common import parse_assignments
from drillid.cli.main import cli
from drillid.errors import ConfigError
from tests.cli.helpers import assert_clean_error

#: A velocity-weakening law: strong weakening (b3, b5) over a slow rise (b4), so the bit sticks.
STICKING_LAW = {"b2": 2.0, "b3": 2.0, "b4": 0.3, "b5": 1.1}


def _synth(tmp_path: Path, name: str, *options: str) -> tuple[pd.DataFrame, dict]:
    """Run ``drillid synth`` into ``tmp_path / name``; the record and its data card."""
    out = tmp_path / name
    result = CliRunner().invoke(cli, ["synth", "--out", str(out), *options])
    assert result.exit_code == 0, result.output
    card = tomllib.loads(out.with_suffix(".toml").read_text(encoding="utf-8"))
    return pd.read_csv(out), card


def test_law_values_make_a_law_whose_bit_fully_sticks(tmp_path: Path) -> None:
    text = ",".join(f"{name}={value}" for name, value in STICKING_LAW.items())
    sticking, card = _synth(tmp_path, "sticking.csv", "--law-values", text,
                            "--duration", "120", "--omega", "12.6")
    how_made = card["data"]["how_made"]
    for name, value in STICKING_LAW.items():
        assert how_made["true_values"][name] == pytest.approx(value)
    # The card's command makes the record again: the option is in it, not a Python-only note.
    assert f"--law-values '{text}'" in how_made["command"]
    assert "Python-only" not in how_made["command"]
    # The physics the option is for: the printed law never stops the bit at 12.6 rad/s, the
    # velocity-weakening one does (sensor noise puts a stuck bit's reading around zero).
    default, _ = _synth(tmp_path, "default.csv", "--duration", "120", "--omega", "12.6")
    assert default["bit_speed_rad_s"].min() > 0.5
    assert sticking["bit_speed_rad_s"].min() < 0.3


def test_top_oscillation_is_one_spectral_line_of_the_given_amplitude(tmp_path: Path) -> None:
    amplitude, period = 0.1, 5.0
    record, card = _synth(tmp_path, "oscillating.csv", "--hidden", "top_drive",
                          "--top-oscillation", f"{amplitude}:{period}", "--duration", "60")
    time = record["time_s"].to_numpy()
    top_speed = record["top_speed_rad_s"].to_numpy()
    fluctuation = top_speed - top_speed.mean()
    frequencies = np.fft.rfftfreq(time.size, d=time[1] - time[0])
    dominant = frequencies[np.argmax(np.abs(np.fft.rfft(fluctuation)))]
    assert abs(dominant - 1.0 / period) <= frequencies[1]
    # The line's amplitude by a least-squares sine and cosine at the set frequency: the sensor
    # noise (0.02 rad/s) is small beside the 1.26 rad/s oscillation.
    phase = 2.0 * np.pi * time / period
    basis = np.column_stack([np.sin(phase), np.cos(phase), np.ones_like(time)])
    sine, cosine, mean = np.linalg.lstsq(basis, top_speed, rcond=None)[0]
    assert np.hypot(sine, cosine) / mean == pytest.approx(amplitude, rel=0.15)

    how_made = card["data"]["how_made"]
    assert how_made["top_speed_oscillation"] == {"oscillation_amplitude": amplitude,
                                                 "oscillation_period_s": period}
    # The card's command re-makes the same record.
    command = shlex.split(how_made["command"])
    assert command[:2] == ["drillid", "synth"] and "--top-oscillation" in command
    again = tmp_path / "again.csv"
    rerun = CliRunner().invoke(cli, [str(again) if word == "FILE" else word
                                     for word in command[1:]])
    assert rerun.exit_code == 0, rerun.output
    pd.testing.assert_frame_equal(pd.read_csv(again), record)


@pytest.mark.parametrize(("options", "words"), [
    (["--law-values", "b2"], ["--law-values", "'b2'", "NAME=VALUE"]),
    (["--law-values", "b2=x"], ["--law-values", "b2", "'x'", "not a number"]),
    (["--law-values", "nope=1"], ["--law-values", "nope", "b2"]),
    (["--law-values", "b4=9"], ["--law-values", "'b4'", "bounds"]),
    (["--top-oscillation", "0.1"], ["--top-oscillation", "AMPLITUDE:PERIOD_S"]),
    (["--top-oscillation", "0.1:slow"], ["--top-oscillation", "numbers"]),
    (["--top-oscillation", "0.9:5", "--hidden", "top_drive"],
     ["--top-oscillation", "'oscillation_amplitude'", "bounds"]),
    # generate's own check: only a hidden effect that varies the top speed can oscillate it.
    (["--top-oscillation", "0.1:5"], ["top_speed_oscillation", "top_drive"]),
])
def test_bad_option_values_are_refused_by_name(tmp_path: Path, options: list[str],
                                               words: list[str]) -> None:
    out = tmp_path / "refused.csv"
    result = CliRunner().invoke(cli, ["synth", "--out", str(out), "--duration", "10",
                                      *options])
    assert_clean_error(result, *words)
    assert not out.exists()


def test_parse_assignments_reads_name_value_lists() -> None:
    assert parse_assignments(None, "--law-values") is None
    assert parse_assignments(" b2 = 1.5, b3=1e-1,", "--law-values") == {"b2": 1.5, "b3": 0.1}
    assert parse_assignments("", "--law-values") == {}
    with pytest.raises(ConfigError, match="--fix item '=3'"):
        parse_assignments("=3", "--fix")
