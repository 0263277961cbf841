"""The record as a bit-rock-law fit sees it: masked, filtered and differentiated.

The law gives the torque on bit while the bit *slips*. During stick the bit does not turn, the
torque is whatever the twisted string applies and the measured speed is sensor noise around
zero, so stick samples carry no information about the law and would bias it towards the
string's static torque. :func:`slip_mask` leaves them out, together with a margin on each side
of every stick phase (the acceleration estimate smears across the corner) and any sample the
loader flagged on a channel the law uses. :func:`prepare_data` adds the rest of what a fit
needs: the gap-free signals, the acceleration estimate, the sign of the speed (the law is
defined for w > 0), the user's mask and the count of every reason a sample was left out;
:func:`with_smoothing` re-smooths a prepared record without preparing it again.

Nothing here knows the law: the law's channels are passed by name, and choosing the smoothing
by fitting the law is :mod:`drillid.identify.preprocessing`. The law fit
(:class:`drillid.identify.lawfit.LawFit`) and the diagnosis (:mod:`drillid.diagnose`) both
prepare their records here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.ndimage import maximum_filter1d

from drillid.channels import derivable, derive
from drillid.data.checks import fill_gaps, sampling_rate
from drillid.data.load import Measurements
from drillid.data.preprocess import (
    bit_acceleration,
    lowpass,
    sample_whiteness,
    savgol_window,
    segment_phases,
    smooth_within_slip,
)
from drillid.errors import DataError

__all__ = ["PreparedData", "default_margin", "prepare_data", "slip_mask", "with_smoothing",
           "written_unsmoothed"]

TIME, SPEED, TORQUE = "time_s", "bit_speed_rad_s", "torque_on_bit_Nm"
ACCELERATION = "bit_acceleration_rad_s2"
REQUIRED = (TIME, SPEED, TORQUE)
#: Longest time left out on each side of every stick phase [s]. Field records are often
#: smoothed by a window of 0.1-0.2 s, which leaks the stick torque and the stick's zero speed
#: into the slip samples next to it (on a twin with a 5-sample moving average at 50 Hz the
#: fitted curve is 1.10 % off the truth with 0.05 s, 0.64 % with 0.15 s: the command is in
#: docs/calibration.md, "What is left out, and why").
STICK_MARGIN_S = 0.15
#: The default margin is also at most this fraction of the median slip duration (a lab rig
#: slips for about 0.3 s: 0.15 s on each side would leave almost nothing), and at least
#: MIN_STICK_MARGIN_S.
MARGIN_SLIP_FRACTION = 0.15
MIN_STICK_MARGIN_S = 0.05
#: A record whose torque noise is white from sample to sample (the ratio of
#: :func:`~drillid.data.preprocess.sample_whiteness` at least this; 0.93-1.02 measured on
#: unsmoothed twins, 0.6-0.7 after a 0.1-s moving average, 0.25 after a 2-Hz low-pass) was not
#: smoothed before it was written; its stick margin is then this many samples (the speed
#: threshold crossing is uncertain by about a sample). Measured on unsmoothed twins of an
#: independent generator (tests/twins) with full stick: the low-speed end of the fitted curve
#: is 1.7 % off the truth with the 0.15-s margin, 0.5 % with two samples.
WHITE_SAMPLES = 0.85
UNSMOOTHED_MARGIN_SAMPLES = 2


def written_unsmoothed(torque: np.ndarray) -> bool:
    """Whether a record was not smoothed before it was written: its torque noise is white from
    sample to sample (:func:`~drillid.data.preprocess.sample_whiteness` at least
    :data:`WHITE_SAMPLES`). The stick margin (:func:`default_margin`) and the PSD band
    (:func:`drillid.identify.psdfit.nyquist_fraction_for`) both follow it."""
    return bool(sample_whiteness(torque) >= WHITE_SAMPLES)


def slip_mask(
    measurements: Measurements,
    *,
    margin_s: float = 0.05,
    threshold_rad_s: float | None = None,
    min_duration_s: float = 0.1,
    columns: tuple[str, ...] | None = ("bit_speed_rad_s", "torque_on_bit_Nm"),
) -> np.ndarray:
    """Samples a bit-rock law may be fitted to: valid, in slip, away from stick.

    During stick the torque on bit is set by the string's twist, not by the bit-rock law, and the
    measured speed is noise around zero; fitting the law there would bias it. Near a stick/slip
    transition the speed is small and its sign uncertain, and the acceleration estimate smears
    across the corner; so ``margin_s`` on each side of every stick phase is left out too. It
    should be at least half the derivative window (0.05 s for the default 0.1 s
    Savitzky-Golay window).

    Parameters
    ----------
    measurements
        Loaded record.
    margin_s
        Time excluded on each side of every stick phase.
    threshold_rad_s, min_duration_s
        Passed to :func:`drillid.data.preprocess.segment_phases`.
    columns
        Channels the fit uses; samples flagged on any of them are excluded. The default (bit
        speed and torque) lets a glitch on the top-speed channel, which the law never sees, keep
        its sample. None means every channel (:attr:`Measurements.valid`).

    Returns
    -------
    numpy.ndarray
        Boolean mask, True where the sample may be used.
    """
    frame = measurements.frame
    usable = measurements.valid if columns is None else measurements.valid_for(*columns)
    speed = fill_gaps(
        frame["bit_speed_rad_s"].to_numpy(), measurements.valid_for("bit_speed_rad_s")
    )
    phases = segment_phases(
        speed,
        threshold_rad_s,
        sample_rate_hz=measurements.sample_rate_hz,
        min_duration_s=min_duration_s,
    )
    margin = int(round(margin_s * measurements.sample_rate_hz))
    near_stick = phases.stick
    if margin > 0 and near_stick.any():
        near_stick = maximum_filter1d(near_stick.astype(np.uint8), 2 * margin + 1) > 0
    return usable & ~near_stick


def default_margin(speed: np.ndarray, sample_rate_hz: float,
                   stick_threshold_rad_s: float | None = None,
                   torque: np.ndarray | None = None) -> float:
    """The default stick margin of a record [s] (see :data:`STICK_MARGIN_S`).

    A record that was not smoothed before it was written (its torque noise is white from sample
    to sample, :func:`~drillid.data.preprocess.sample_whiteness` at least
    :data:`WHITE_SAMPLES`) has no stick to leak into its neighbours, and drillid's own
    smoothing filters each slip phase on its own: its margin is :data:`UNSMOOTHED_MARGIN_SAMPLES`
    samples. The rule below is for records smoothed before they were written (or without a
    torque to tell).
    """
    if torque is not None and written_unsmoothed(torque):
        return UNSMOOTHED_MARGIN_SAMPLES / sample_rate_hz
    phases = segment_phases(speed, stick_threshold_rad_s, sample_rate_hz=sample_rate_hz)
    table = phases.table
    slips = table[(table["kind"] == "slip") & table["complete"]] if len(table) else table
    if not len(slips):
        return STICK_MARGIN_S
    median = float(np.median(slips["duration_s"]))
    return float(min(STICK_MARGIN_S, max(MIN_STICK_MARGIN_S, MARGIN_SLIP_FRACTION * median)))


@dataclass
class PreparedData:
    """The record as the fit sees it (after filtering and derivative estimation).

    Attributes
    ----------
    time, speed, acceleration, torque
        Full-record arrays (masked samples filled by interpolation, for plotting only).
    channels
        Extra channels the law needs, by canonical name.
    used
        Mask of the samples the law may be fitted to.
    reasons
        Counts of excluded samples by reason (a sample may have several).
    sample_rate_hz
        Uniform sample rate.
    stick
        Mask of the stick phases.
    threshold_rad_s
        Stick threshold.
    valid
        Samples not flagged by the loader on the channels the law uses.
    margin_s
        Time left out on each side of every stick phase.
    acceleration_given
        The acceleration is the record's own ``bit_acceleration_rad_s2`` column (no
        smoothing of ours replaces it).
    """

    time: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    channels: dict[str, np.ndarray]
    used: np.ndarray
    reasons: dict[str, int]
    sample_rate_hz: float
    stick: np.ndarray
    threshold_rad_s: float
    valid: np.ndarray | None = None
    margin_s: float = math.nan
    acceleration_given: bool = False

    @property
    def frame(self) -> pd.DataFrame:
        return pd.DataFrame({TIME: self.time, SPEED: self.speed, ACCELERATION: self.acceleration,
                             TORQUE: self.torque, **self.channels})


def _columns_of(data: Measurements | pd.DataFrame) -> list[str]:
    frame = data.frame if isinstance(data, Measurements) else data
    return list(getattr(frame, "columns", []))


def _as_measurements(data: Measurements | pd.DataFrame, needed: Sequence[str]) -> Measurements:
    if isinstance(data, Measurements):
        frame = data.frame
    elif isinstance(data, pd.DataFrame):
        frame = data
    else:
        raise DataError(
            f"expected drillid.data.Measurements or a pandas DataFrame, got {type(data).__name__};"
            " load files with drillid.data.load_measurements"
        )
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise DataError(
            f"the data lacks column(s) {', '.join(missing)} that the fit needs (it has: "
            f"{', '.join(map(str, frame.columns))}); map them when loading, e.g. "
            "--columns 'time=T,bit_speed=W:rpm,torque_on_bit=TOB:N m,wob=WOB:N'"
        )
    if isinstance(data, Measurements):
        return data
    frame = frame.reset_index(drop=True)
    time = frame[TIME].to_numpy(dtype=float)
    if time.size < 10 or not np.all(np.isfinite(time)):
        raise DataError("time_s must be finite with at least 10 samples")
    rate, regular = sampling_rate(time)
    if not regular:
        raise DataError(
            "the frame is not uniformly sampled; load it with "
            "load_measurements(..., resample_hz=...) first"
        )
    flags = pd.DataFrame(
        {f"nan:{c}": ~np.isfinite(frame[c].to_numpy(dtype=float)) for c in frame.columns
         if c != TIME},
        index=frame.index,
    )
    valid = ~flags.any(axis=1).to_numpy()
    return Measurements(frame=frame.astype(float), valid=valid, flags=flags,
                        source=Path("<DataFrame>"), sha256="", sample_rate_hz=float(rate))


def prepare_data(
    data: Measurements | pd.DataFrame,
    channels: Sequence[str] = (),
    *,
    lowpass_hz: float | None = None,
    acceleration_window_s: float = 0.1,
    margin_s: float | None = None,
    stick_threshold_rad_s: float | None = None,
    mask: np.ndarray | None = None,
    speed_window_s: float | None = None,
) -> PreparedData:
    """Filter, differentiate and mask a record for a law fit.

    Parameters
    ----------
    data
        Loaded measurements or a frame with canonical columns.
    channels
        Canonical columns the law's effects need (``law.channels``).
    lowpass_hz
        Zero-phase low-pass of speed, torque and channels before anything else (the UFRJ
        authors use 10 Hz); None to use the data as given.
    acceleration_window_s
        Savitzky-Golay window of the acceleration estimate (used when the data has no
        ``bit_acceleration_rad_s2`` column).
    margin_s, stick_threshold_rad_s
        Passed to :func:`slip_mask`; ``margin_s=None`` (default) is :func:`default_margin`:
        0.15 s, or 15 % of the median slip phase when that is shorter (at least 0.05 s).
    mask
        Extra user mask (True = may be used), same length as the record.
    speed_window_s
        Savitzky-Golay window (cubic) that smooths the bit speed *and* gives its derivative, the
        acceleration (one filter for both, so they stay consistent), applied to each slip phase
        on its own (:func:`drillid.data.preprocess.smooth_within_slip`). None: speed as given,
        acceleration over ``acceleration_window_s``. The torque is never smoothed here: it is
        the fit's target, and white noise on it does not bias a least-squares fit.
        :func:`drillid.identify.preprocessing.select_smoothing` chooses it from the data.
    """
    columns_given = _columns_of(data)
    # Channels the record implies (the bit's angle) are computed, not looked up.
    derived = [c for c in channels if c not in columns_given and derivable(c, columns_given)]
    measured = [c for c in channels if c not in derived]
    measurements = _as_measurements(data, [*REQUIRED, *measured])
    frame = measurements.frame
    n = len(frame)
    rate = measurements.sample_rate_hz
    columns = (SPEED, TORQUE, *measured)
    valid_fit = measurements.valid_for(*columns)
    time = frame[TIME].to_numpy(dtype=float)
    signals = {c: fill_gaps(frame[c].to_numpy(dtype=float), measurements.valid_for(c))
               for c in columns}
    for name in derived:
        # From the measured channels as recorded (gaps bridged), before any filter of ours.
        signals[name] = derive(name, time, signals)
    if lowpass_hz is not None:
        # A derived channel is computed from the record as given (the angle of the
        # unfiltered speed), so it is not filtered again.
        signals = {c: v if c in derived else lowpass(v, rate, lowpass_hz)
                   for c, v in signals.items()}
    if margin_s is None:
        # From the speed before any smoothing of ours, so that every candidate smoothing of
        # one record leaves out the same samples.
        margin_s = default_margin(signals[SPEED], rate, stick_threshold_rad_s,
                                  torque=signals[TORQUE])
    # Phases and the sign of the speed come from the speed before any smoothing of ours: the
    # stick phases are what the smoothing must not cross, and every smoothing of one record
    # then sees the same phases.
    phases = segment_phases(signals[SPEED], stick_threshold_rad_s, sample_rate_hz=rate)
    positive = signals[SPEED] > 0.0
    smoothed_acceleration = None
    if speed_window_s is not None:
        window = savgol_window(speed_window_s, rate)
        if window > n:
            raise DataError(f"the speed smoothing window ({window} samples) is longer than the "
                            f"record ({n} samples); give a shorter smoothing")
        signals[SPEED], smoothed_acceleration = smooth_within_slip(signals[SPEED], phases.stick,
                                                                   window, rate)
        positive &= signals[SPEED] > 0.0
    if ACCELERATION in frame.columns:
        acceleration = fill_gaps(frame[ACCELERATION].to_numpy(dtype=float),
                                 np.isfinite(frame[ACCELERATION].to_numpy(dtype=float)))
    elif smoothed_acceleration is not None:
        acceleration = smoothed_acceleration
    else:
        acceleration = bit_acceleration(time, signals[SPEED], window_s=acceleration_window_s)
    slip = slip_mask(measurements, margin_s=margin_s, threshold_rad_s=stick_threshold_rad_s,
                     columns=columns)
    used = slip & positive
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (n,):
            raise DataError(f"mask has shape {mask.shape}; the record has {n} samples")
        used &= mask
    reasons = {
        "flagged": int((~valid_fit).sum()),
        "stick_or_near_stick": int((valid_fit & ~slip).sum()),
        "non_positive_speed": int((~positive).sum()),
        "user_mask": 0 if mask is None else int((~mask).sum()),
    }
    return PreparedData(
        time=time, speed=signals[SPEED], acceleration=np.asarray(acceleration, dtype=float),
        torque=signals[TORQUE], channels={c: signals[c] for c in channels}, used=used,
        reasons=reasons, sample_rate_hz=rate, stick=phases.stick,
        threshold_rad_s=phases.threshold_rad_s, valid=valid_fit, margin_s=float(margin_s),
        acceleration_given=ACCELERATION in frame.columns,
    )


def with_smoothing(raw: PreparedData, window_s: float) -> PreparedData:
    """``raw`` (prepared without smoothing) with the speed and acceleration smoothed over
    ``window_s``: what :func:`prepare_data` gives with ``speed_window_s=window_s``, without
    preparing the record again (the stick phases, the margin and the masks do not depend on the
    window). A measured acceleration column stays.
    """
    rate = raw.sample_rate_hz
    speed, acceleration = smooth_within_slip(raw.speed, raw.stick,
                                             savgol_window(window_s, rate), rate)
    if raw.acceleration_given:
        acceleration = raw.acceleration
    positive = (raw.speed > 0.0) & (speed > 0.0)
    reasons = {**raw.reasons, "non_positive_speed": int((~positive).sum())}
    return replace(raw, speed=speed, acceleration=acceleration, used=raw.used & positive,
                   reasons=reasons)
