"""Loading and checking measurement records, on synthetic files and the real UFRJ record."""

from __future__ import annotations

import hashlib
import logging

import numpy as np
import pandas as pd
import pytest
import scipy.io
from numpy.testing import assert_allclose

from drillid.data import load_measurements, slip_mask
from drillid.errors import DataError

RATE_HZ = 200.0


def stick_slip_record(
    duration_s: float = 12.0,
    period_s: float = 2.0,
    stick_s: float = 0.6,
    peak_rad_s: float = 10.0,
    noise: float = 0.01,
    seed: int = 0,
) -> pd.DataFrame:
    """A stick-slip-like record in canonical columns.

    Bit speed sits at zero plus noise during stick and rises and falls as a smooth sin^2 bump
    during slip; torque on bit decreases with speed in slip (a velocity-weakening law) and ramps up
    while the string winds during stick.
    """
    rng = np.random.default_rng(seed)
    time = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    phase = np.mod(time, period_s)
    slip_s = period_s - stick_s
    in_slip = phase < slip_s
    speed = np.where(in_slip, peak_rad_s * np.sin(np.pi * phase / slip_s) ** 2, 0.0)
    slip_torque = 1.0 + 1.5 * np.exp(-speed / 3.0)
    stick_torque = 2.5 + 0.5 * (phase - slip_s) / stick_s
    torque = np.where(in_slip, slip_torque, stick_torque)
    return pd.DataFrame(
        {
            "time_s": time,
            "bit_speed_rad_s": speed + noise * rng.standard_normal(time.size),
            "torque_on_bit_Nm": torque + 0.01 * rng.standard_normal(time.size),
            "top_speed_rad_s": 5.0
            + 0.5 * np.sin(2 * np.pi * time / period_s)
            + 0.02 * rng.standard_normal(time.size),
            "wob_N": 500.0 + 2.0 * rng.standard_normal(time.size),
        }
    )


def write_csv(frame: pd.DataFrame, path) -> str:
    frame.to_csv(path, index=False)
    return str(path)


@pytest.fixture
def record() -> pd.DataFrame:
    return stick_slip_record()


def test_clean_csv_loads_unchanged(tmp_path, record):
    path = write_csv(record, tmp_path / "clean.csv")
    measurements = load_measurements(path)
    assert list(measurements.frame.columns) == list(record.columns)
    assert_allclose(measurements.frame.to_numpy(), record.to_numpy(), rtol=1e-12, atol=1e-12)
    assert (measurements.frame.dtypes == np.float64).all()
    assert measurements.sample_rate_hz == pytest.approx(RATE_HZ)
    assert measurements.n_masked == 0
    assert measurements.valid.all()
    with open(path, "rb") as handle:
        assert measurements.sha256 == hashlib.sha256(handle.read()).hexdigest()
    assert measurements.metadata["n_cycles"] == 5
    summary = measurements.summary()
    assert summary["n_samples"] == len(record)
    assert summary["flags"] == {}


def test_parquet_and_mat_load_like_csv(tmp_path, record):
    record.to_parquet(tmp_path / "r.parquet")
    scipy.io.savemat(
        tmp_path / "r.mat",
        {
            "T": record["time_s"].to_numpy()[:, None] * 1e3,
            "W": record["bit_speed_rad_s"].to_numpy()[:, None] * 30 / np.pi,
            "Q": record["torque_on_bit_Nm"].to_numpy()[:, None] / 1e3,
        },
    )
    parquet = load_measurements(tmp_path / "r.parquet")
    mat = load_measurements(tmp_path / "r.mat", "time=T:ms,bit_speed=W:rpm,torque_on_bit=Q:kNm")
    assert_allclose(parquet.frame.to_numpy(), record.to_numpy())
    columns = ["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]
    assert_allclose(mat.frame[columns].to_numpy(), record[columns].to_numpy(), rtol=1e-12)


def test_data_card_loads_with_its_mapping(tmp_path, record):
    renamed = record.rename(columns={"time_s": "t", "bit_speed_rad_s": "w"})
    renamed["w"] *= 30 / np.pi
    write_csv(renamed, tmp_path / "rig.csv")
    card = tmp_path / "rig.toml"
    card.write_text(
        '[data]\nfile = "rig.csv"\nsynthetic = true\nsample_rate_hz = 200\n'
        'description = "twin"\n[columns]\ntime = {name = "t"}\n'
        'bit_speed = {name = "w", unit = "rpm"}\n',
        encoding="utf-8",
    )
    measurements = load_measurements(card)
    assert_allclose(measurements.frame["bit_speed_rad_s"], record["bit_speed_rad_s"])
    assert measurements.metadata["card"]["synthetic"] is True
    assert any("synthetic" in line for line in measurements.report)


def test_data_card_sample_rate_mismatch(tmp_path, record):
    write_csv(record, tmp_path / "rig.csv")
    card = tmp_path / "rig.toml"
    card.write_text(
        '[data]\nfile = "rig.csv"\nsynthetic = true\nsample_rate_hz = 1000\n', encoding="utf-8"
    )
    with pytest.raises(DataError, match="sample_rate_hz = 1000.0 but the time column gives 200"):
        load_measurements(card)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_measurements(tmp_path / "nope.csv")


def test_unsupported_format(tmp_path):
    path = tmp_path / "data.xlsx"
    path.write_bytes(b"not a spreadsheet")
    with pytest.raises(DataError, match=r"unsupported file type '.xlsx'; supported: .csv"):
        load_measurements(path)


def test_unreadable_parquet(tmp_path):
    path = tmp_path / "broken.parquet"
    path.write_bytes(b"this is not parquet")
    with pytest.raises(DataError, match="cannot read .*broken.parquet as parquet"):
        load_measurements(path)


def test_unreadable_mat(tmp_path):
    path = tmp_path / "broken.mat"
    path.write_bytes(b"garbage" * 40)
    with pytest.raises(DataError, match="cannot read MATLAB file"):
        load_measurements(path)


def test_mat_v73_needs_h5py(tmp_path):
    pytest.importorskip("scipy")
    try:
        import h5py  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("h5py is installed, so v7.3 files are readable")
    path = tmp_path / "v73.mat"
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" ")
    path.write_bytes(header + b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    with pytest.raises(DataError, match=r"MATLAB v7.3 \(HDF5\).*Install h5py.*-v7"):
        load_measurements(path)


def test_missing_required_column(tmp_path, record):
    path = write_csv(record.drop(columns="torque_on_bit_Nm"), tmp_path / "r.csv")
    with pytest.raises(DataError, match=r"torque_on_bit_Nm.*missing.*Available columns.*--columns"):
        load_measurements(path)


def test_non_numeric_column(tmp_path, record):
    record = record.astype({"wob_N": object})
    record.loc[3, "wob_N"] = "n/a?"
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(DataError, match=r"column 'wob_N' \(for wob_N\) is not numeric"):
        load_measurements(path)


def test_nan_raises_with_column_count_and_first_time(tmp_path, record):
    record.loc[[100, 150, 151], "torque_on_bit_Nm"] = np.nan
    record.loc[160, "torque_on_bit_Nm"] = np.inf
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(
        DataError,
        match=r"torque_on_bit_Nm .* has 4 NaN/inf value\(s\), first at index 100 "
        r"\(t = 0.5 s\).*nan_policy='mask'",
    ):
        load_measurements(path)


def test_nan_mask_counts_and_flags(tmp_path, record):
    record.loc[[100, 150, 151], "torque_on_bit_Nm"] = np.nan
    path = write_csv(record, tmp_path / "r.csv")
    measurements = load_measurements(path, nan_policy="mask")
    flag = measurements.flags["nan:torque_on_bit_Nm"].to_numpy()
    assert np.flatnonzero(flag).tolist() == [100, 150, 151]
    assert not measurements.valid[[100, 150, 151]].any()
    assert measurements.n_masked == 3
    assert measurements.summary()["flags"] == {"nan:torque_on_bit_Nm": 3}
    assert any("masked 3 NaN/inf" in line for line in measurements.report)
    # A NaN torque says nothing about the bit speed's validity.
    assert measurements.valid_for("bit_speed_rad_s")[100]


def test_nan_in_time_is_an_error_even_when_masking(tmp_path, record):
    record.loc[10, "time_s"] = np.nan
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(DataError, match="time column has 1 non-finite value.*index 10"):
        load_measurements(path, nan_policy="mask")


def test_time_going_backwards(tmp_path, record):
    record.loc[300, "time_s"] = record.loc[298, "time_s"] - 0.001
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(
        DataError, match=r"time is not strictly increasing: it goes backwards at index 300"
    ):
        load_measurements(path)


def test_duplicate_times(tmp_path, record):
    record.loc[301, "time_s"] = record.loc[300, "time_s"]
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(DataError, match=r"duplicate times: 1 sample\(s\).*index 301 \(t = 1.5 s\)"):
        load_measurements(path)


def irregular(record: pd.DataFrame) -> pd.DataFrame:
    """Drop a block of samples, as a logger dropout would."""
    return record.drop(index=range(500, 520)).reset_index(drop=True)


def test_irregular_sampling_without_resample(tmp_path, record):
    path = write_csv(irregular(record), tmp_path / "r.csv")
    with pytest.raises(
        DataError, match=r"irregular sampling: 1 step\(s\).*0.105 s at index 500.*resample_hz"
    ):
        load_measurements(path)


def test_irregular_sampling_with_resample(tmp_path, record):
    path = write_csv(irregular(record), tmp_path / "r.csv")
    measurements = load_measurements(path, resample_hz=RATE_HZ)
    time = measurements.frame["time_s"].to_numpy()
    assert len(time) == len(record)
    assert_allclose(np.diff(time), 1 / RATE_HZ, rtol=1e-9)
    assert measurements.sample_rate_hz == RATE_HZ
    # Away from the gap the interpolated values are the original samples.
    assert_allclose(measurements.frame["wob_N"][:500], record["wob_N"][:500], rtol=1e-12)
    assert any("resampled by linear interpolation" in line for line in measurements.report)
    assert any("irregular sampling" in line for line in measurements.report)


def test_rpm_declared_as_rad_s(tmp_path, record):
    record["bit_speed_rad_s"] *= 30 / np.pi  # now in rpm, header still says rad/s
    path = write_csv(record.rename(columns={"bit_speed_rad_s": "Speed"}), tmp_path / "r.csv")
    with pytest.raises(
        DataError,
        match=r"bit_speed_rad_s: 95th percentile.*looks like it is in rpm.*"
        r"--columns 'bit_speed=Speed:rpm'",
    ):
        load_measurements(path, "bit_speed=Speed")
    assert load_measurements(path, "bit_speed=Speed:rpm").metadata["n_cycles"] == 5


def test_torque_in_kilonewton_metres_is_not_guessed(tmp_path, record):
    record["torque_on_bit_Nm"] *= 1e3  # a large rig's torque in N m is indistinguishable
    path = write_csv(record, tmp_path / "r.csv")
    assert load_measurements(path).frame["torque_on_bit_Nm"].max() > 1e3


def test_too_few_cycles(tmp_path):
    path = write_csv(stick_slip_record(duration_s=3.9), tmp_path / "short.csv")
    with pytest.raises(
        DataError, match=r"too few stick-slip cycles: found 1 complete cycle.*min_cycles = 3"
    ):
        load_measurements(path)
    assert load_measurements(path, min_cycles=1).metadata["n_cycles"] == 1


def test_no_stick_slip_at_all(tmp_path, record):
    record["bit_speed_rad_s"] = 8.0 + 0.05 * np.sin(record["time_s"])
    path = write_csv(record, tmp_path / "r.csv")
    with pytest.raises(DataError, match="found 0 complete cycle"):
        load_measurements(path)
    assert load_measurements(path, min_cycles=0).n_masked == 0


def test_injected_spikes_are_found_and_masked(tmp_path, record, caplog):
    injected = np.array([137, 611, 1204, 1900])
    record.loc[injected, "top_speed_rad_s"] -= 20.0
    record.loc[777, "torque_on_bit_Nm"] += 3.0
    path = write_csv(record, tmp_path / "r.csv")
    with caplog.at_level(logging.WARNING, logger="drillid.data"):
        measurements = load_measurements(path)
    top = measurements.flags["spike:top_speed_rad_s"].to_numpy()
    assert np.flatnonzero(top).tolist() == injected.tolist()
    assert np.flatnonzero(measurements.flags["spike:torque_on_bit_Nm"]).tolist() == [777]
    assert not measurements.valid[injected].any()
    assert measurements.n_masked == 5
    assert "spike:top_speed_rad_s: masked 4 sample(s)" in caplog.text
    # A top-speed glitch does not cost the law fit its sample; the torque spike does.
    fit = slip_mask(measurements, margin_s=0.0)
    assert fit[injected[measurements.frame["bit_speed_rad_s"].to_numpy()[injected] > 1]].all()
    assert not fit[777]


def test_stuck_channel_is_found(tmp_path, record):
    record.loc[800:1000, "wob_N"] = record.loc[800, "wob_N"]  # 1 s frozen at 200 Hz
    path = write_csv(record, tmp_path / "r.csv")
    measurements = load_measurements(path)
    stuck = measurements.flags["stuck:wob_N"].to_numpy()
    assert np.flatnonzero(stuck).tolist() == list(range(800, 1001))
    assert measurements.n_masked == 201
    assert any("stuck:wob_N" in line for line in measurements.report)


def test_short_repeat_is_not_stuck(tmp_path, record):
    record.loc[800:850, "wob_N"] = record.loc[800, "wob_N"]  # 0.25 s: shorter than 0.5 s
    measurements = load_measurements(write_csv(record, tmp_path / "r.csv"))
    assert not measurements.flags["stuck:wob_N"].any()


def test_erratic_stretch_is_found(tmp_path, record):
    rng = np.random.default_rng(3)
    stretch = slice(1000, 1300)  # 1.5 s of a channel toggling between good and nonsense
    values = record["top_speed_rad_s"].to_numpy().copy()
    values[stretch] -= 18.0 * (rng.random(300) < 0.3)
    record["top_speed_rad_s"] = values
    measurements = load_measurements(write_csv(record, tmp_path / "r.csv"))
    erratic = measurements.flags["erratic:top_speed_rad_s"].to_numpy()
    assert erratic[1050:1250].all()
    assert erratic.sum() < 400
    assert measurements.valid[:900].all()


def test_glitch_detection_can_be_disabled(tmp_path, record):
    record.loc[137, "top_speed_rad_s"] -= 20.0
    measurements = load_measurements(write_csv(record, tmp_path / "r.csv"), glitches=False)
    assert measurements.n_masked == 0


def test_time_window(tmp_path, record):
    measurements = load_measurements(
        write_csv(record, tmp_path / "r.csv"), time_window=(2.0, 9.0), min_cycles=2
    )
    time = measurements.frame["time_s"]
    assert time.iloc[0] == pytest.approx(2.0)
    assert time.iloc[-1] == pytest.approx(9.0)


# --- The real UFRJ lab-rig record -------------------------------------------------------------

MAT_COLUMNS = (
    "time=Time_Sample_175_complete,bit_speed=Bit_Speed_Sample_175_complete:rpm,"
    "torque_on_bit=Bit_Torque_Sample_175_complete:N m,top_speed=Top_Speed_Sample_175_complete:rpm,"
    "wob=WOB_Sample_175_complete:N"
)


@pytest.fixture(scope="module")
def lab_csv(lab_data_dir):
    return load_measurements(lab_data_dir / "lab_rig_175.csv")


@pytest.mark.realdata
def test_real_mat_and_csv_agree(lab_data_dir, lab_csv):
    mat = load_measurements(lab_data_dir / "175_completo_1.mat", MAT_COLUMNS)
    columns = list(lab_csv.frame.columns)
    assert list(mat.frame.columns) == columns
    # The CSV was written with about 7 significant digits.
    assert_allclose(mat.frame[columns].to_numpy(), lab_csv.frame.to_numpy(), rtol=1e-5, atol=1e-5)
    assert mat.sample_rate_hz == pytest.approx(1000.0)
    assert len(mat.frame) == 59000


@pytest.mark.realdata
def test_real_mat_without_rpm_is_refused(lab_data_dir):
    with pytest.raises(DataError, match="bit_speed=Bit_Speed_Sample_175_complete:rpm"):
        load_measurements(
            lab_data_dir / "175_completo_1.mat",
            "time=Time_Sample_175_complete,bit_speed=Bit_Speed_Sample_175_complete,"
            "torque_on_bit=Bit_Torque_Sample_175_complete",
        )


@pytest.mark.realdata
def test_real_top_speed_glitches_are_flagged(lab_csv):
    time = lab_csv.frame["time_s"].to_numpy()
    top_flags = [name for name in lab_csv.flags.columns if name.endswith(":top_speed_rad_s")]
    top = lab_csv.flags[top_flags].any(axis=1).to_numpy()
    for start, end in ((28.0, 30.0), (49.0, 52.0), (56.0, 58.0)):
        window = (time >= start) & (time <= end)
        # Most of each nonsense stretch is masked, not just a few samples.
        assert top[window].mean() > 0.4, (start, end)
    # Isolated dips to about -20 rad/s elsewhere are masked.
    values = lab_csv.frame["top_speed_rad_s"].to_numpy()
    assert top[values < -15].mean() > 0.9
    assert lab_csv.n_masked / len(time) < 0.15
    # The bit-speed and torque channels are clean; the law fit keeps its samples.
    assert lab_csv.valid_for("bit_speed_rad_s", "torque_on_bit_Nm").mean() > 0.99
    assert lab_csv.metadata["n_cycles"] >= 50


@pytest.mark.realdata
def test_real_dips_are_masked_and_clean_channels_are_not(lab_csv):
    """The deep dips of the top speed are glitches; the other channels have none.

    A dip counts when the top speed sits more than 10 rad/s below its 151-ms running median:
    the signal's own slip oscillations stay within about 4 rad/s of it, so deeper samples are
    glitches by inspection (isolated V-shaped dips of 5-9 ms to about -20 rad/s).
    """
    from scipy.ndimage import median_filter

    values = lab_csv.frame["top_speed_rad_s"].to_numpy()
    dips = values - median_filter(values, size=151, mode="reflect") < -10.0
    spike = lab_csv.flags["spike:top_speed_rad_s"].to_numpy()
    erratic = lab_csv.flags["erratic:top_speed_rad_s"].to_numpy()
    assert dips.sum() > 800
    # The check before issue 11 masked 93 % of them, and 76 % of those outside the erratic
    # stretches with its spike flags; the one dip still missed sits on a 9 rad/s step.
    assert (spike | erratic)[dips].mean() > 0.97
    assert spike[dips & ~erratic].mean() > 0.9
    # Only dips are flagged: no spike of the top speed lies above its running median.
    assert not (spike & (values > median_filter(values, size=151, mode="reflect"))).any()
    for name in ("bit_speed_rad_s", "torque_on_bit_Nm", "wob_N"):
        assert not lab_csv.flags[f"spike:{name}"].any(), name
