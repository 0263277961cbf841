"""Data adequacy checks of a law fit: good records pass, hopeless ones get a clear message."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks

from drillid.data.prepared import prepare_data
from drillid.errors import DataError
from drillid.identify.adequacy import (
    FEW_CYCLES,
    MIN_EXPLAINED,
    WEAK_EXPLAINED,
    assess_fit_data,
    check_fit_data,
)
from drillid.model.gaussian import GaussianProcess
from drillid.model.law import BitRockLaw
from drillid.model.psd import PaperPSD
from drillid.synth import law_record

LAW = BitRockLaw.named("paper")
VALUES = LAW.parameters.defaults()
DT = 0.02  # law_record's default 50 Hz


def slip_samples(frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, speed, torque) of the usable slip samples: not in stick, speed above 0.1 rad/s."""
    keep = ~frame.attrs["stick"] & (frame["bit_speed_rad_s"].to_numpy() > 0.1)
    return (frame["time_s"].to_numpy()[keep], frame["bit_speed_rad_s"].to_numpy()[keep],
            frame["torque_on_bit_Nm"].to_numpy()[keep])


@pytest.fixture(scope="module")
def twin_speed() -> tuple[np.ndarray, np.ndarray]:
    """(time, speed) of the usable samples of a realistic stick-slip twin (300 s)."""
    time, speed, _ = slip_samples(law_record(LAW, VALUES, duration=300.0, seed=4))
    return time, speed


# --------------------------------------------------------------------------- (a) good twins
@pytest.mark.parametrize("stick", [True, False])
@pytest.mark.parametrize(("seed", "duration"), [(0, 120.0), (1, 300.0), (2, 600.0)])
def test_good_twins_pass_without_warnings(stick: bool, seed: int, duration: float) -> None:
    frame = law_record(LAW, VALUES, duration=duration, seed=seed, stick=stick)
    time, speed, torque = slip_samples(frame)
    assert check_fit_data(speed, torque, time) == []
    found = assess_fit_data(speed, torque, time)
    # Measured 0.59-0.82 on these twins: far above the 5 % refusal and the 20 % warning.
    assert found.explained_fraction > 0.5
    assert found.t_statistic > 5
    # Slip pulses of 3-7 s (plus 1-3 s of stick): one phase per 4-10 s.
    assert duration / 10 <= found.n_slip_phases <= duration / 4 + 1


def test_slip_phases_are_counted_exactly() -> None:
    frame = law_record(LAW, VALUES, duration=300.0, seed=1, stick=False)
    truth = find_peaks(frame.attrs["true_speed"])[0].size
    time, speed, torque = slip_samples(frame)
    assert assess_fit_data(speed, torque, time).n_slip_phases == truth


def test_what_the_fit_sees_passes_too() -> None:
    # The samples LawFit fits (stick margins removed, its Savitzky-Golay acceleration).
    frame = law_record(LAW, VALUES, duration=120.0, seed=7)
    prepared = prepare_data(frame)
    used = prepared.used
    assert check_fit_data(prepared.speed[used], prepared.torque[used], prepared.time[used],
                          acceleration=prepared.acceleration[used]) == []


# --------------------------------------------------------------------------- (b) speed
@pytest.mark.parametrize("noise", [0.02, 0.3])
def test_constant_speed_is_refused(noise: float) -> None:
    rng = np.random.default_rng(11)
    n = 6000
    time = np.arange(n) * DT
    speed = 12.0 + rng.normal(0.0, noise, n)
    torque = LAW.evaluate(speed, np.zeros(n), VALUES) + rng.normal(0.0, 30.0, n)
    # 0.3 rad/s white noise spans about 1 rad/s (5-95 %): more than 0.5 rad/s, but only
    # 3.3 noise deviations, so the noise multiple refuses it as well.
    with pytest.raises(DataError, match=r"bit speed spans only 1\d\.\d\d-1\d\.\d\d rad/s") as info:
        check_fit_data(speed, torque, time)
    message = str(info.value)
    assert "speed dependence cannot be fitted" in message
    assert "stick-slip cycles" in message and "range of speeds" in message


# --------------------------------------------------------------------------- (c) torque
def test_constant_torque_is_refused(twin_speed) -> None:
    time, speed = twin_speed
    torque = 7000.0 + np.random.default_rng(5).normal(0.0, 50.0, speed.size)
    with pytest.raises(DataError, match="does not depend on the bit speed") as info:
        check_fit_data(speed, torque, time)
    assert "explains 0.0 %" in str(info.value)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_correlated_noise_unrelated_to_speed_is_refused(twin_speed, seed: int) -> None:
    # Noise correlated in time like the paper's eta (and a slower AR(1)): a plain regression
    # on speed bins would pick up chance correlation with the speed's own slow variation; the
    # block cross-validation does not (measured on 30 seeds: at most 0.9 % explained).
    time, speed = twin_speed
    grid = np.round(time / DT).astype(int)
    eta = GaussianProcess(PaperPSD(), dt=DT, duration=time[-1] + 1.0).sample(
        np.random.SeedSequence([seed, 7]))
    rng = np.random.default_rng(seed)
    ar1 = np.zeros(speed.size)
    shocks = rng.normal(0.0, 1.0, speed.size)
    for i in range(1, speed.size):
        ar1[i] = 0.995 * ar1[i - 1] + shocks[i]
    for torque in (7000.0 * (1.0 + eta[grid]), 7000.0 + 100.0 * ar1):
        found = assess_fit_data(speed, torque, time)
        assert found.explained_fraction < 0.02
        with pytest.raises(DataError, match="does not depend on the bit speed"):
            check_fit_data(speed, torque, time)


def test_weak_speed_dependence_is_a_warning(twin_speed) -> None:
    time, speed = twin_speed
    rng = np.random.default_rng(3)
    law_torque = LAW.evaluate(speed, np.zeros(speed.size), VALUES)
    # White noise twice the deviation of the speed-dependent part: speed explains about
    # 0.6 / (1 + 2^2) of the variance (the binned regression recovers about 0.6 of this
    # law's speed dependence within the acceleration branches); measured 0.12.
    signal = 0.1 * (law_torque - law_torque.mean())
    torque = 7000.0 + signal + rng.normal(0.0, 2.0 * signal.std(), speed.size)
    found = assess_fit_data(speed, torque, time)
    assert MIN_EXPLAINED < found.explained_fraction < WEAK_EXPLAINED
    warnings = check_fit_data(speed, torque, time)
    assert len(warnings) == 1 and "explains only" in warnings[0]


def test_stated_torque_noise() -> None:
    frame = law_record(LAW, VALUES, duration=120.0, seed=0)
    time, speed, torque = slip_samples(frame)
    plain = assess_fit_data(speed, torque, time).explained_fraction
    # The fraction beyond a stated noise is of a smaller variance, so it is larger.
    assert assess_fit_data(speed, torque, time, torque_noise_Nm=200.0).explained_fraction > plain
    warnings = check_fit_data(speed, torque, time, torque_noise_Nm=1e5)
    assert len(warnings) == 1 and "exceeds the torque's own scatter" in warnings[0]
    assert "units" in warnings[0]


# --------------------------------------------------------------------------- (d) cycles
def cut_to_phases(stick: bool, count: int):
    """A twin cut from mid-way between two slip peaks to mid-way after ``count`` more."""
    frame = law_record(LAW, VALUES, duration=120.0, seed=2, stick=stick)
    time = frame["time_s"].to_numpy()
    peaks = time[find_peaks(frame.attrs["true_speed"])[0]]
    start = 0.5 * (peaks[3] + peaks[4])
    end = 0.5 * (peaks[3 + count] + peaks[4 + count])
    keep = (time >= start) & (time <= end)
    in_stick = frame.attrs["stick"][keep]
    frame = frame[keep].reset_index(drop=True)
    frame.attrs = {"stick": in_stick}
    return slip_samples(frame)


@pytest.mark.parametrize("stick", [True, False])
def test_one_cycle_is_refused(stick: bool) -> None:
    time, speed, torque = cut_to_phases(stick, 1)
    with pytest.raises(DataError, match="only 1 slip phase ") as info:
        check_fit_data(speed, torque, time)
    message = str(info.value)
    assert "at least 2 (better >= 5) stick-slip cycles" in message
    assert "use a longer record" in message


@pytest.mark.parametrize("count", [2, 3])
def test_few_cycles_are_a_warning(count: int) -> None:
    time, speed, torque = cut_to_phases(True, count)
    assert assess_fit_data(speed, torque, time).n_slip_phases == count
    warnings = check_fit_data(speed, torque, time)
    assert any(f"only {count} slip phases" in w and "standard errors" in w for w in warnings)
    assert count < FEW_CYCLES


def test_few_cycles_do_not_refuse_on_the_torque_test() -> None:
    # On 2 phases the explained fraction is no evidence either way (good cuts measured down
    # to -0.87), so even a torque unrelated to speed gets the few-phases warning, which says
    # the dependence could not be checked, rather than a refusal that might be wrong.
    time, speed, _ = cut_to_phases(True, 2)
    torque = 7000.0 + np.random.default_rng(1).normal(0.0, 50.0, speed.size)
    warnings = check_fit_data(speed, torque, time)
    assert len(warnings) == 1
    assert "only 2 slip phases" in warnings[0] and "cannot be checked" in warnings[0]


# --------------------------------------------------------------------------- inputs
def test_malformed_inputs_are_data_errors() -> None:
    time = np.arange(100) * DT
    speed = 5.0 + np.sin(time)
    with pytest.raises(DataError, match="shape"):
        check_fit_data(speed, speed[:-1], time)
    with pytest.raises(DataError, match="non-finite"):
        check_fit_data(speed, np.where(time > 1.0, np.nan, 1.0), time)
    with pytest.raises(DataError, match="strictly increasing"):
        check_fit_data(speed, speed, time[::-1])
    with pytest.raises(DataError, match="only 20 usable slip samples.*longer record"):
        check_fit_data(speed[:20], speed[:20], time[:20])
    with pytest.raises(DataError, match="torque_noise_Nm"):
        check_fit_data(speed, speed, time, torque_noise_Nm=-1.0)


# --------------------------------------------------------------------------- real record
@pytest.mark.realdata
def test_real_lab_record_passes(lab_data_dir) -> None:
    from drillid.data import load_measurements

    record = load_measurements(lab_data_dir / "lab_rig_175.csv", nan_policy="mask",
                               min_cycles=0)
    # As the lab diagnosis prepares it (the authors' 10 Hz filter), whole record and the
    # authors' 37-41 s calibration window.
    prepared = prepare_data(record, lowpass_hz=10.0)
    for start, end in [(0.0, 60.0), (37.0, 41.0)]:
        used = prepared.used & (prepared.time >= start) & (prepared.time <= end)
        args = (prepared.speed[used], prepared.torque[used], prepared.time[used])
        assert check_fit_data(*args, acceleration=prepared.acceleration[used]) == []
        found = assess_fit_data(*args, acceleration=prepared.acceleration[used])
        # Measured: 0.74 (whole record) and 0.92 (window); 149 and 11 slip phases.
        assert found.explained_fraction > 0.5
        assert found.n_slip_phases >= 10
