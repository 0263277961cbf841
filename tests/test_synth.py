"""Tests of the synthetic measurement generator (drillid.synth)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.data.load import load_measurements
from drillid.errors import ConfigError
from drillid.model.effects import Effect, register_effect
from drillid.model.effects.base import parameter
from drillid.model.law import BitRockLaw
from drillid.model.psd import PaperPSD
from drillid.parameters import ParameterSet
from drillid.synth import HIDDEN_TRUTH, generate, make_measurements, write_record

PAPER_LAW = BitRockLaw.named("paper")
QUIET = {"bit_speed_rad_s": 0.0, "torque_on_bit_Nm": 0.0, "top_speed_rad_s": 0.0, "wob_N": 0.0}
SPEED_BINS = [(0.3, 1.0), (1.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 30.0)]


def clean(hidden=None, **options):
    """A noise-free, unsmoothed record (the simulation as sampled)."""
    return generate(hidden, sensor_noise=QUIET, smoothing_s=0.0, seed=7, **options)


def binned_relative_residual(frame) -> dict[tuple[float, float], float]:
    """Median of (measured - paper law) / paper law per speed bin, from the record alone.

    The acceleration the law needs is the gradient of the measured speed, as an analysis would
    compute it.
    """
    speed = frame["bit_speed_rad_s"].to_numpy()
    torque = frame["torque_on_bit_Nm"].to_numpy()
    acceleration = np.gradient(speed, frame["time_s"].to_numpy())
    model = PAPER_LAW.evaluate(speed, acceleration)
    out = {}
    for low, high in SPEED_BINS:
        inside = (speed > low) & (speed < high)
        if inside.sum() > 200:
            out[(low, high)] = float(np.median((torque[inside] - model[inside]) / model[inside]))
    return out


@pytest.fixture(scope="module")
def plain_record():
    return generate(None, seed=3)


@pytest.fixture(scope="module")
def stiction_record():
    return generate("stiction", seed=3)


def test_deterministic_for_a_seed() -> None:
    first = make_measurements("stiction", seed=11, duration=120.0)
    second = make_measurements("stiction", seed=11, duration=120.0)
    other = make_measurements("stiction", seed=12, duration=120.0)
    assert first.equals(second)
    assert not np.allclose(first["torque_on_bit_Nm"], other["torque_on_bit_Nm"])
    assert list(first.columns) == ["time_s", "bit_speed_rad_s", "torque_on_bit_Nm",
                                   "top_speed_rad_s", "wob_N", "depth_m"]
    assert first["time_s"].iloc[1] == pytest.approx(0.02)
    assert first.attrs["how_made"]["hidden_effect"] == "stiction"


def test_no_hidden_effect_is_consistent_with_the_plain_law(plain_record) -> None:
    residuals = binned_relative_residual(plain_record.frame)
    assert len(residuals) >= 5
    # eta (std 1.4 %) and sensor noise average out in the median: within 2 % in every bin.
    assert max(abs(r) for r in residuals.values()) < 0.02, residuals


def test_hidden_stiction_raises_the_low_speed_torque(stiction_record, plain_record) -> None:
    residuals = binned_relative_residual(stiction_record.frame)
    # Expected excess at 0.3-1 rad/s: 6 kN m exp(-(w/1)^2), 40-90 % of the paper law there.
    assert residuals[(0.3, 1.0)] > 0.25, residuals
    # ... and nothing at high speed, where the Stribeck peak has decayed.
    assert max(abs(residuals[b]) for b in SPEED_BINS[3:]) < 0.02, residuals
    # The record is field-like: full stick phases in every cycle, unlike the plain law's.
    stiction_metrics = stiction_record.truth.metrics(steady_from=0.0)
    plain_metrics = plain_record.truth.metrics(steady_from=0.0)
    assert stiction_metrics.n_cycles > 50 and len(stiction_metrics.stick_durations_s) > 50
    assert plain_metrics.stick_durations_s == []


@pytest.mark.parametrize("hidden", ["stiction", "viscous", "rock_drift", "rock_drift_depth",
                                    "wob_coupling"])
def test_hidden_law_effect_has_its_documented_truth(hidden: str) -> None:
    """Measured torque / (1 + eta) against the paper law times the effect's hand formula."""
    record = clean(hidden, duration=200.0)
    truth = record.truth
    truth_values = HIDDEN_TRUTH[hidden]
    w, a, t = truth.bit_speed, truth.bit_acceleration, record.frame["time_s"].to_numpy()
    base = PAPER_LAW.evaluate(w, a)
    measured = record.frame["torque_on_bit_Nm"].to_numpy() / (1.0 + record.eta)
    if hidden == "stiction":
        expected = base + truth_values["gain"] * np.exp(-((w / truth_values["speed"]) ** 2)) \
            * np.tanh(938.0 * w)
    elif hidden == "viscous":
        expected = base + truth_values["coefficient"] * w
    elif hidden == "rock_drift":
        # Documented: t_ref, t_scale are the middle and half-span of the record's time.
        expected = base * (1.0 + truth_values["k"] * (t - 100.0) / 100.0)
    elif hidden == "rock_drift_depth":
        depth = record.channels["depth_m"]
        middle, half = 0.5 * (depth.max() + depth.min()), 0.5 * (depth.max() - depth.min())
        expected = base * (1.0 + truth_values["k"] * (depth - middle) / half)
    else:
        wob = record.channels["wob_N"]
        expected = base * wob / np.median(wob)
    np.testing.assert_allclose(measured, expected, rtol=1e-6)
    # The effect matters: at least 5 % of the torque somewhere in the record.
    assert np.max(np.abs(measured / base - 1.0)) > 0.05


def test_sensor_lag_shifts_the_torque_channel() -> None:
    lagged = clean("sensor_lag", duration=100.0)
    plain = clean(None, duration=100.0)
    # The simulated physics is the plain law: speed identical, torque 3 samples (60 ms) late.
    np.testing.assert_array_equal(lagged.frame["bit_speed_rad_s"], plain.frame["bit_speed_rad_s"])
    np.testing.assert_allclose(lagged.frame["torque_on_bit_Nm"].to_numpy()[3:],
                               plain.frame["torque_on_bit_Nm"].to_numpy()[:-3], rtol=1e-12)
    assert lagged.values["lag_tau"] == pytest.approx(0.06)


def test_top_drive_varies_the_top_speed() -> None:
    driven = clean("top_drive", duration=200.0)
    plain = clean(None, duration=200.0)
    top = driven.frame["top_speed_rad_s"].to_numpy()
    assert np.std(top) / np.mean(top) > 0.02
    assert np.mean(top) == pytest.approx(12.6, rel=0.03)
    assert np.ptp(plain.frame["top_speed_rad_s"]) == 0.0
    # The string is driven by it, so the bit speed differs from the constant-drive record.
    assert np.max(np.abs(driven.frame["bit_speed_rad_s"] - plain.frame["bit_speed_rad_s"])) > 1


def test_a_warmup_between_two_samples_keeps_the_channels_in_step() -> None:
    # 10.01 s at 30 Hz is not a whole number of samples: the record starts at the first sample
    # after the warm-up, and the channels and the data-derived constants come from that window.
    record = clean("rock_drift", duration=20.0, warmup_s=10.01, sample_rate_hz=30.0)
    time = record.frame["time_s"].to_numpy()
    assert time[0] == pytest.approx(1.0 / 30.0 - 0.01)
    assert record.values["rock_drift_t_ref"] == pytest.approx(0.5 * (time[0] + time[-1]))
    assert record.values["rock_drift_t_scale"] == pytest.approx(0.5 * (time[-1] - time[0]))
    np.testing.assert_array_equal(record.frame["wob_N"], record.channels["wob_N"])
    # The record's depth follows the WOB in record time (rate proportional to WOB).
    rate = np.diff(record.channels["depth_m"]) / np.diff(time)
    wob = 0.5 * (record.channels["wob_N"][1:] + record.channels["wob_N"][:-1])
    np.testing.assert_allclose(rate, 15.0 / 3600.0 * wob / 1.0e5, rtol=1e-6)


def test_eta_scale_five_gives_five_times_the_torque_fluctuation() -> None:
    stds = {}
    for scale in (1.0, 5.0):
        record = clean(None, eta_scale=scale, duration=600.0)
        truth = record.truth
        deterministic = PAPER_LAW.evaluate(truth.bit_speed, truth.bit_acceleration)
        eta_from_data = record.frame["torque_on_bit_Nm"].to_numpy() / deterministic - 1.0
        np.testing.assert_allclose(eta_from_data, record.eta, atol=1e-9)
        stds[scale] = float(np.std(eta_from_data))
    # Same seed, same realization up to the factor: the ratio is 5 to round-off.
    assert stds[5.0] / stds[1.0] == pytest.approx(5.0, rel=1e-6)
    # And the level is the printed PSD's: std 1.4 % (about 160 correlation times in 600 s).
    assert stds[1.0] == pytest.approx(math.sqrt(PaperPSD().variance()), rel=0.25)


def test_noise_and_smoothing_are_applied() -> None:
    noise = {"bit_speed_rad_s": 0.05, "torque_on_bit_Nm": 100.0, "top_speed_rad_s": 0.0,
             "wob_N": 0.0}
    options = {"seed": 5, "duration": 300.0}
    noisy = generate(None, sensor_noise=noise, smoothing_s=0.0, **options).frame
    quiet = generate(None, sensor_noise=QUIET, smoothing_s=0.0, **options).frame
    for name, level in (("bit_speed_rad_s", 0.05), ("torque_on_bit_Nm", 100.0)):
        difference = (noisy[name] - quiet[name]).to_numpy()
        assert np.std(difference) == pytest.approx(level, rel=0.03)
        assert abs(np.corrcoef(difference[1:], difference[:-1])[0, 1]) < 0.03  # white

    # Smoothing: a centred 5-sample moving average (0.1 s at 50 Hz), checked by convolution.
    smooth_quiet = generate(None, sensor_noise=QUIET, smoothing_s=0.1, **options).frame
    smooth_noisy = generate(None, sensor_noise=noise, smoothing_s=0.1, **options).frame
    kernel = np.ones(5) / 5.0
    for name in ("bit_speed_rad_s", "torque_on_bit_Nm"):
        expected = np.convolve(quiet[name].to_numpy(), kernel, mode="valid")
        np.testing.assert_allclose(smooth_quiet[name].to_numpy()[2:-2], expected, rtol=1e-12)
    # Smoothed white noise: std / sqrt(5), lag-1 correlation 4/5.
    difference = (smooth_noisy["torque_on_bit_Nm"] - smooth_quiet["torque_on_bit_Nm"]).to_numpy()
    assert np.std(difference) == pytest.approx(100.0 / math.sqrt(5.0), rel=0.04)
    assert np.corrcoef(difference[1:], difference[:-1])[0, 1] == pytest.approx(0.8, abs=0.03)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_card_loads_through_the_loader(tmp_path, stiction_record, suffix: str) -> None:
    data_path, card_path = write_record(tmp_path / f"record{suffix}", record=stiction_record)
    assert card_path == tmp_path / "record.toml"
    measurements = load_measurements(card_path)
    card = measurements.metadata["card"]
    assert card["synthetic"] is True
    assert card["sample_rate_hz"] == 50.0
    assert measurements.sample_rate_hz == pytest.approx(50.0)
    assert measurements.metadata["n_cycles"] > 50
    np.testing.assert_allclose(
        measurements.frame["torque_on_bit_Nm"], stiction_record.frame["torque_on_bit_Nm"],
        rtol=1e-7,
    )
    content = tomllib.loads(card_path.read_text())
    # People can read how it was made; the parts an analysis reads do not name the effect.
    assert content["data"]["how_made"]["hidden_effect"] == "stiction"
    assert content["data"]["how_made"]["true_values"]["stiction_gain"] == 6000.0
    assert "stiction" not in str(content["columns"]) + content["data"]["description"]
    assert "stiction" not in data_path.name


def test_a_new_effect_tells_the_generator_what_it_needs(effect_registry) -> None:
    # An effect the generator has never heard of, which acts on the measurement (a torque
    # gauge reading `gain` times the torque) and asks for a varying top speed: the generator
    # follows its hooks, so the string is simulated without it (the effect is not physics, and
    # a law-level effect does not drive the string), the top speed varies and the torque channel
    # is scaled.
    @register_effect
    class GaugeGain(Effect):
        name = "gauge_gain"
        summary = "the torque gauge reads gain times the torque"
        parameters = ParameterSet.of([parameter("gain", "1", 1.0, 0.5, 2.0, "test", "gain")])
        varied_channels = ("top_speed_rad_s",)
        acts_on = "measurement"
        measurement_summary = "torque channel times gain"

        def measure(self, time, channels, p):
            return {**channels, "torque_on_bit_Nm": p["gain"] * channels["torque_on_bit_Nm"]}

    record = clean("gauge_gain", duration=60.0, hidden_values={"gain": 2.0})
    plain = clean(None, duration=60.0)
    np.testing.assert_array_equal(record.frame["bit_speed_rad_s"],
                                  plain.frame["bit_speed_rad_s"])
    np.testing.assert_allclose(record.frame["torque_on_bit_Nm"],
                               2.0 * plain.frame["torque_on_bit_Nm"], rtol=1e-12)
    assert np.std(record.frame["top_speed_rad_s"]) > 0.1
    assert record.law.effect_names[-1] == "gauge_gain"
    assert record.values["gauge_gain_gain"] == 2.0
    assert record.how_made["measurement"].startswith("torque channel times gain; ")
    assert record.how_made["channels"].endswith("0.25 Hz)")  # varied, not driving the string


def test_an_effect_needing_a_channel_the_generator_does_not_make_is_refused(
        effect_registry) -> None:
    @register_effect
    class HookLoad(Effect):
        name = "hook_load_effect"
        summary = "torque follows the hook load"
        requires = ("hook_load_N",)

    with pytest.raises(ConfigError, match="hook_load_N, which the generator does not make"):
        generate("hook_load_effect", duration=10.0)


def test_bad_input_gives_clear_errors(tmp_path) -> None:
    with pytest.raises(ConfigError, match="unknown effect"):
        generate("stikshun")
    with pytest.raises(ConfigError, match="already"):
        generate("hysteresis")
    with pytest.raises(ConfigError, match="sensor_noise: unknown channel"):
        generate(None, sensor_noise={"speed": 0.1})
    with pytest.raises(ConfigError, match="eta_scale"):
        generate(None, eta_scale=-1.0)
    with pytest.raises(ConfigError, match="seed"):
        generate(None, seed=-3)
    with pytest.raises(ConfigError, match=r"\.csv or \.parquet"):
        write_record(tmp_path / "record.txt")


def test_cli_writes_a_record_and_its_card(tmp_path) -> None:
    runner = CliRunner()
    out = tmp_path / "cli_record.csv"
    result = runner.invoke(cli, ["synth", "--hidden", "viscous", "--out", str(out),
                                 "--duration", "60", "--seed", "4"])
    assert result.exit_code == 0, result.output
    assert out.is_file() and out.with_suffix(".toml").is_file()
    bad = runner.invoke(cli, ["synth", "--hidden", "nope", "--out", str(out)])
    assert bad.exit_code == 2
    assert "unknown effect 'nope'" in bad.output


def test_shipped_record_is_what_its_card_says() -> None:
    """field_data/ holds the generator's output for the documented command, and it loads."""
    root = Path(__file__).resolve().parents[1]
    card_path = root / "field_data" / "synthetic_field_record.toml"
    card = tomllib.loads(card_path.read_text())
    how = card["data"]["how_made"]
    assert card["data"]["synthetic"] is True
    regenerated = generate(
        None if how["hidden_effect"] == "none" else how["hidden_effect"], seed=how["seed"],
        eta_scale=how["eta_scale"], duration=how["duration_s"], omega=how["omega_rad_s"],
        sample_rate_hz=how["sample_rate_hz"], smoothing_s=0.1,
    ).frame
    shipped = load_measurements(card_path)
    assert shipped.metadata["n_cycles"] > 50
    for name in ("bit_speed_rad_s", "torque_on_bit_Nm", "wob_N", "depth_m"):
        # 8 significant digits in the CSV; small slack for compiler differences.
        np.testing.assert_allclose(shipped.frame[name], regenerated[name], rtol=1e-6, atol=1e-3)
