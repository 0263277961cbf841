"""Preprocessing of measured signals: filtering, bit acceleration, stick/slip segmentation.

The bit-rock law relates torque on bit to bit speed (and, for hysteretic laws, acceleration)
*while the bit slips*. During stick the torque is whatever the twisted string applies, and the
measured speed is noise around zero, so those samples say nothing about the law. The functions
here find the slip phases, estimate the acceleration the law needs, and build the phase-averaged
"mean field data cycle" used to compare a model with measurements. Which samples a fit may use
(:func:`drillid.data.prepared.slip_mask`) and the record as a fit sees it are
:mod:`drillid.data.prepared`.
"""

from __future__ import annotations

import logging
import math
from typing import Literal, NamedTuple

import numpy as np
import pandas as pd

from drillid.data.checks import fill_gaps, sampling_rate
from drillid.errors import DataError

logger = logging.getLogger(__name__)

#: Lowest stick threshold; about 0.5 rpm, below the resolution of common downhole rpm sensors.
MIN_STICK_THRESHOLD_RAD_S = 0.05


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise DataError(f"{name} must be one-dimensional, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise DataError(
            f"{name} has {int((~np.isfinite(values)).sum())} non-finite sample(s); fill masked "
            "samples first with drillid.data.fill_gaps(values, valid)"
        )
    return values


def lowpass(x: np.ndarray, sample_rate_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass filter.

    Filtering forward and backward (:func:`scipy.signal.sosfiltfilt`) cancels the phase lag, so
    torque and speed stay aligned in time: a lag between them would open or close the
    torque-speed hysteresis loop that the law is fitted to. The filter is applied as
    second-order sections for numerical robustness at low ``cutoff_hz / sample_rate_hz``.

    Parameters
    ----------
    x
        Uniformly sampled, finite signal.
    sample_rate_hz
        Sample rate.
    cutoff_hz
        -3 dB frequency of each pass (the forward-backward response is -6 dB there).
    order
        Butterworth order of each pass.

    Returns
    -------
    numpy.ndarray
        Filtered signal, same length.
    """
    x = _finite("signal", x)
    nyquist = 0.5 * sample_rate_hz
    if not 0 < cutoff_hz < nyquist:
        raise DataError(
            f"cutoff {cutoff_hz} Hz must lie between 0 and the Nyquist frequency {nyquist} Hz"
        )
    from scipy.signal import butter, sosfiltfilt  # imported when used (start-up)

    sos = butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")
    try:
        return sosfiltfilt(sos, x)
    except ValueError as error:
        raise DataError(f"cannot low-pass a signal of {x.size} samples: {error}") from error


def bit_acceleration(
    time: np.ndarray,
    speed: np.ndarray,
    method: Literal["savgol", "spline", "gradient"] = "savgol",
    window_s: float = 0.1,
    polyorder: int = 3,
    smoothing: float | None = None,
) -> np.ndarray:
    """Estimate bit angular acceleration from sampled bit speed.

    Differentiation amplifies noise in proportion to frequency, so a raw finite difference of a
    measured speed is mostly noise. The methods:

    ``"savgol"`` (default)
        Savitzky-Golay: a local polynomial of degree ``polyorder`` fitted over ``window_s`` and
        differentiated analytically. It keeps the shape of smooth peaks (a moving average flattens
        them) and has a known, local support. ``window_s = 0.1`` with ``polyorder = 3`` passes
        roughly 0-10 Hz, matching the 10 Hz filter the UFRJ authors used; shorten it for faster
        stick-slip.
    ``"spline"``
        Derivative of a cubic smoothing spline (:func:`scipy.interpolate.make_smoothing_spline`),
        with ``smoothing`` as its penalty ``lam`` (None: chosen by generalised cross-validation).
        Works on irregular time; global, so slower on long records.
    ``"gradient"``
        Central differences (:func:`numpy.gradient`): no smoothing at all. Only for clean signals
        or for comparison.

    Parameters
    ----------
    time, speed
        Sample times [s] and bit speed [rad/s], finite. ``"savgol"`` needs uniform sampling.
    method
        See above.
    window_s
        Savitzky-Golay window length.
    polyorder
        Savitzky-Golay polynomial degree.
    smoothing
        Smoothing-spline penalty.

    Returns
    -------
    numpy.ndarray
        Acceleration [rad/s^2].
    """
    time = _finite("time", time)
    speed = _finite("bit speed", speed)
    if time.size != speed.size:
        raise DataError(f"time has {time.size} samples but speed has {speed.size}")
    if method == "gradient":
        return np.gradient(speed, time)
    if method == "spline":
        from scipy.interpolate import make_smoothing_spline  # imported when used (start-up)

        try:
            spline = make_smoothing_spline(time, speed, lam=smoothing)
        except ValueError as error:
            raise DataError(f"smoothing spline failed: {error}") from error
        return spline.derivative()(time)
    if method != "savgol":
        raise DataError(f"unknown method {method!r}; use 'savgol', 'spline' or 'gradient'")
    rate, regular = sampling_rate(time)
    if not regular:
        raise DataError(
            "the Savitzky-Golay derivative needs uniform sampling; resample first "
            "(load_measurements(..., resample_hz=...)) or use method='spline'"
        )
    window = savgol_window(window_s, rate, polyorder)
    if window > speed.size:
        raise DataError(
            f"Savitzky-Golay window of {window} samples is longer than the signal "
            f"({speed.size} samples); shorten window_s"
        )
    from scipy.signal import savgol_filter  # imported when used (start-up)

    return savgol_filter(speed, window, polyorder, deriv=1, delta=1.0 / rate)


def stick_threshold(speed: np.ndarray) -> float:
    """Default speed below which the bit counts as stuck.

    ``max(0.05 rad/s, 5 sigma, 2 % of the median slip speed)``, where samples slower than a
    tenth of the 95th percentile of |speed| are stick candidates, the others slip candidates,
    and sigma is the noise level estimated on the candidates as ``1.4826 MAD(diff) / sqrt(2)``
    (differencing removes the slowly varying signal, the MAD ignores outliers).

    Why: at 5 sigma, Gaussian noise during stick crosses the threshold about once in three
    million samples, so stick is not cut into pieces by noise. The 2 % term covers noise that
    the difference estimate underrates (low-pass filtered or drifting sensors) and keeps the
    threshold proportional to the signal. The 0.05 rad/s floor avoids a zero threshold on
    noiseless (simulated) data, where the bit speed in stick is exactly zero.
    """
    speed = _finite("bit speed", speed)
    magnitude = np.abs(speed)
    level = float(np.percentile(magnitude, 95))
    candidate = magnitude < 0.1 * level
    both = candidate[1:] & candidate[:-1]
    noise = 0.0
    if both.sum() >= 10:
        step = np.diff(speed)[both]
        noise = 1.4826 * float(np.median(np.abs(step - np.median(step)))) / np.sqrt(2.0)
    slip_speeds = magnitude[~candidate]
    median_slip = float(np.median(slip_speeds)) if slip_speeds.size else 0.0
    return max(MIN_STICK_THRESHOLD_RAD_S, 5.0 * noise, 0.02 * median_slip)


class Phases(NamedTuple):
    """Result of :func:`segment_phases`."""

    stick: np.ndarray
    """Boolean mask, True where the bit sticks."""
    table: pd.DataFrame
    """One row per phase: kind, start_index, stop_index (exclusive), start_s, end_s,
    duration_s, complete (False for the first and last phase, cut by the record's ends)."""
    threshold_rad_s: float
    """Speed threshold used."""


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    change = np.flatnonzero(mask[1:] != mask[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [mask.size]])
    return starts, stops


def _absorb_short(mask: np.ndarray, value: bool, min_samples: int) -> np.ndarray:
    """Flip runs equal to ``value`` shorter than ``min_samples`` (never the whole record)."""
    mask = mask.copy()
    starts, stops = _runs(mask)
    if starts.size == 1:
        return mask
    for start, stop in zip(starts, stops, strict=True):
        if mask[start] == value and stop - start < min_samples:
            mask[start:stop] = not value
    return mask


def segment_phases(
    speed: np.ndarray,
    threshold_rad_s: float | None = None,
    *,
    time: np.ndarray | None = None,
    sample_rate_hz: float | None = None,
    min_duration_s: float = 0.1,
    min_stick_s: float = 0.0,
) -> Phases:
    """Split a bit-speed record into stick and slip phases.

    A sample is stick when ``|speed| < threshold_rad_s`` (default: :func:`stick_threshold`).
    Backward rotation beyond the threshold counts as slip. Noise around zero during stick makes
    the raw classification flicker into slip for a few samples, which would count each flicker
    as a cycle; so slip runs shorter than ``min_duration_s`` are absorbed into the surrounding
    stick. Stick runs are kept however short by default (``min_stick_s = 0``): once the speed has
    dropped below a threshold set at five noise levels, the bit has really (nearly) stopped, and
    stick phases can be brief, 10-80 ms on the UFRJ rig whose slips last about 0.3 s. Stick runs
    shorter than ``min_stick_s`` are then absorbed into the surrounding slip.

    Parameters
    ----------
    speed
        Bit speed [rad/s], finite (fill masked samples with :func:`fill_gaps` first).
    threshold_rad_s
        Stick threshold; None for the default rule.
    time, sample_rate_hz
        Give one: sample times [s] (used for the table's times) or the sample rate (times then
        start at 0).
    min_duration_s
        Shortest slip phase kept; shorter ones are noise flickers during stick.
    min_stick_s
        Shortest stick phase kept.

    Returns
    -------
    Phases
        ``(stick, table, threshold_rad_s)``.
    """
    speed = _finite("bit speed", speed)
    if time is None:
        if sample_rate_hz is None:
            raise DataError("segment_phases needs time or sample_rate_hz")
        time = np.arange(speed.size) / sample_rate_hz
    else:
        time = _finite("time", time)
        if time.size != speed.size:
            raise DataError(f"time has {time.size} samples but speed has {speed.size}")
        sample_rate_hz = sampling_rate(time)[0] if sample_rate_hz is None else sample_rate_hz
    if threshold_rad_s is None:
        threshold_rad_s = stick_threshold(speed)
    elif not threshold_rad_s > 0:
        raise DataError(f"threshold_rad_s must be positive, got {threshold_rad_s}")
    min_samples = max(1, int(np.ceil(min_duration_s * sample_rate_hz)))
    stick = np.abs(speed) < threshold_rad_s
    stick = _absorb_short(stick, False, min_samples)
    if min_stick_s > 0:
        stick = _absorb_short(stick, True, max(1, int(np.ceil(min_stick_s * sample_rate_hz))))
    starts, stops = _runs(stick)
    end_times = np.append(time[starts[1:]], time[-1])
    table = pd.DataFrame(
        {
            "kind": np.where(stick[starts], "stick", "slip"),
            "start_index": starts,
            "stop_index": stops,
            "start_s": time[starts],
            "end_s": end_times,
            "duration_s": end_times - time[starts],
            "complete": (starts > 0) & (stops < speed.size),
        }
    )
    return Phases(stick, table, float(threshold_rad_s))


_CYCLE_COLUMNS = [
    "start_index",
    "stick_index",
    "stop_index",
    "start_s",
    "end_s",
    "period_s",
    "slip_s",
    "stick_s",
    "peak_speed_rad_s",
]


def segment_cycles(
    time: np.ndarray,
    speed: np.ndarray,
    phases: Phases | None = None,
    *,
    threshold_rad_s: float | None = None,
    min_duration_s: float = 0.1,
) -> pd.DataFrame:
    """Complete stick-slip cycles, each from a slip onset to the next slip onset.

    Only cycles whose slip onset, stick onset and next slip onset all lie inside the record are
    returned, so the first and last partial cycles never bias periods or the mean cycle.

    Parameters
    ----------
    time, speed
        Sample times [s] and bit speed [rad/s], finite.
    phases
        Result of :func:`segment_phases`; computed with ``threshold_rad_s`` and
        ``min_duration_s`` when None.

    Returns
    -------
    pandas.DataFrame
        One row per cycle: start_index (slip onset), stick_index (stick onset), stop_index (next
        slip onset, exclusive), start_s, end_s, period_s, slip_s, stick_s, peak_speed_rad_s.
    """
    time = _finite("time", time)
    speed = _finite("bit speed", speed)
    if phases is None:
        phases = segment_phases(speed, threshold_rad_s, time=time, min_duration_s=min_duration_s)
    table = phases.table
    kinds = table["kind"].to_numpy()
    starts = table["start_index"].to_numpy()
    rows = []
    # Phases alternate, so a slip phase with a stick before it and a stick and a slip after it
    # is the start of a complete cycle.
    for i in range(1, len(table) - 2):
        if kinds[i] != "slip":
            continue
        start, stick_index, stop = starts[i], starts[i + 1], starts[i + 2]
        rows.append(
            {
                "start_index": int(start),
                "stick_index": int(stick_index),
                "stop_index": int(stop),
                "start_s": time[start],
                "end_s": time[stop],
                "period_s": time[stop] - time[start],
                "slip_s": time[stick_index] - time[start],
                "stick_s": time[stop] - time[stick_index],
                "peak_speed_rad_s": float(np.max(speed[start:stick_index])),
            }
        )
    return pd.DataFrame(rows, columns=_CYCLE_COLUMNS)


def mean_cycle(
    frame: pd.DataFrame,
    cycles: pd.DataFrame,
    n_phase: int = 200,
    *,
    valid: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
) -> pd.DataFrame:
    """Phase-averaged stick-slip cycle (the paper's "mean field data cycle").

    Cycles differ in period, so averaging them in time would smear slip into stick. Instead each
    cycle's slip part and stick part are mapped separately onto normalised phase (0 to 1 within
    the part) and interpolated at bin centres; the slip part gets a share of the ``n_phase`` bins
    equal to the mean slip fraction of the period. Mean and standard deviation over cycles are
    then taken bin by bin.

    Parameters
    ----------
    frame
        Canonical frame with ``time_s``, ``bit_speed_rad_s`` and ``torque_on_bit_Nm``.
    cycles
        Result of :func:`segment_cycles` on that frame.
    n_phase
        Number of phase bins over a whole cycle.
    valid
        Optional mask of usable samples; cycles containing masked samples are left out
        (their count is in ``result.attrs["n_skipped"]``).
    acceleration
        Bit acceleration [rad/s^2]; estimated with :func:`bit_acceleration` when None.

    Returns
    -------
    pandas.DataFrame
        One row per bin: phase (0 to 1 over the cycle), part ("slip" or "stick"), time_s (phase
        times the mean period), and ``<channel>_mean`` / ``<channel>_std`` for bit_speed_rad_s,
        torque_on_bit_Nm and bit_acceleration_rad_s2. ``attrs`` holds n_cycles, n_skipped,
        mean_period_s and slip_fraction.
    """
    if n_phase < 2:
        raise DataError(f"n_phase must be at least 2, got {n_phase}")
    if cycles.empty:
        raise DataError("no complete stick-slip cycle to average; check segment_cycles")
    time = frame["time_s"].to_numpy(dtype=np.float64)
    speed = fill_gaps(frame["bit_speed_rad_s"].to_numpy(), valid)
    torque = fill_gaps(frame["torque_on_bit_Nm"].to_numpy(), valid)
    if acceleration is None:
        acceleration = bit_acceleration(time, speed)
    channels = {
        "bit_speed_rad_s": speed,
        "torque_on_bit_Nm": torque,
        "bit_acceleration_rad_s2": np.asarray(acceleration, dtype=np.float64),
    }
    use = np.ones(len(cycles), dtype=bool)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        for row, cycle in enumerate(cycles.itertuples()):
            use[row] = bool(valid[cycle.start_index : cycle.stop_index].all())
    if not use.any():
        raise DataError("every cycle contains masked samples; nothing to average")
    kept = cycles[use]
    slip_fraction = float(np.mean(kept["slip_s"] / kept["period_s"]))
    n_slip = int(np.clip(round(n_phase * slip_fraction), 1, n_phase - 1))
    n_stick = n_phase - n_slip
    centres_slip = (np.arange(n_slip) + 0.5) / n_slip
    centres_stick = (np.arange(n_stick) + 0.5) / n_stick
    stacks: dict[str, list[np.ndarray]] = {name: [] for name in channels}
    for cycle in kept.itertuples():
        parts = (
            (cycle.start_index, cycle.stick_index, centres_slip),
            (cycle.stick_index, cycle.stop_index, centres_stick),
        )
        pieces: dict[str, list[np.ndarray]] = {name: [] for name in channels}
        for start, stop, centres in parts:
            # Include the first sample of the next part so the part spans its full duration.
            end = min(stop + 1, time.size)
            local = time[start:end]
            phase = (local - local[0]) / (local[-1] - local[0])
            for name, values in channels.items():
                pieces[name].append(np.interp(centres, phase, values[start:end]))
        for name in channels:
            stacks[name].append(np.concatenate(pieces[name]))
    mean_period = float(kept["period_s"].mean())
    phase = np.concatenate(
        [centres_slip * slip_fraction, slip_fraction + centres_stick * (1.0 - slip_fraction)]
    )
    result = pd.DataFrame(
        {
            "phase": phase,
            "part": ["slip"] * n_slip + ["stick"] * n_stick,
            "time_s": phase * mean_period,
        }
    )
    for name, stack in stacks.items():
        array = np.vstack(stack)
        result[f"{name}_mean"] = array.mean(axis=0)
        result[f"{name}_std"] = array.std(axis=0, ddof=1) if len(array) > 1 else 0.0
    result.attrs.update(
        n_cycles=int(use.sum()),
        n_skipped=int((~use).sum()),
        mean_period_s=mean_period,
        slip_fraction=slip_fraction,
    )
    return result


def dominant_period(speed: np.ndarray, sample_rate_hz: float) -> float:
    """Period [s] of the strongest oscillation of the speed (peak of its periodogram).

    NaN when the record has no oscillation (a constant speed).
    """
    speed = np.asarray(speed, dtype=float)
    centred = speed - float(np.mean(speed))
    if centred.size < 16 or not np.any(centred):
        return math.nan
    spectrum = np.abs(np.fft.rfft(centred * np.hanning(centred.size))) ** 2
    frequencies = np.fft.rfftfreq(centred.size, 1.0 / sample_rate_hz)
    # Below two cycles per record a "period" is a trend, not an oscillation.
    valid = frequencies > 2.0 / (centred.size / sample_rate_hz)
    if not np.any(valid):
        return math.nan
    peak = float(frequencies[valid][np.argmax(spectrum[valid])])
    return 1.0 / peak if peak > 0 else math.nan


def sample_whiteness(signal: np.ndarray) -> float:
    """How white a record's sample-to-sample noise is: the noise level seen by second
    differences one sample apart over the level seen two samples apart.

    Each level is the MAD of ``x[i+k] - 2 x[i] + x[i-k]`` over ``sqrt(6)``
    (:func:`white_noise_std` for ``k = 1``). White noise gives the same level at both spacings
    (a ratio of 1); noise smoothed before the record was written is correlated from sample to
    sample and shows less at one sample than at two (measured: 0.6-0.7 after a 0.1-s moving
    average at 50 Hz, 0.25 after a 2-Hz low-pass); a smooth signal without noise also gives a
    small ratio. The torque channel is the telling one: its noise dominates its second
    differences, while a stuck-and-released bit speed has sharp corners of its own. NaN for
    fewer than 20 samples.
    """
    values = np.asarray(signal, dtype=float)
    values = values[np.isfinite(values)]
    if values.size < 20:
        return math.nan

    def level(k: int) -> float:
        second = values[2 * k:] - 2.0 * values[k:-k] + values[:-2 * k]
        return float(np.median(np.abs(second - np.median(second))))

    spread = level(2)
    return level(1) / spread if spread > 0 else math.nan


def savgol_window(window_s: float, sample_rate_hz: float, polyorder: int = 3) -> int:
    """Odd Savitzky-Golay window length [samples] of ``window_s``, at least ``polyorder + 2``."""
    if not (math.isfinite(window_s) and window_s > 0):
        raise DataError(f"the smoothing window must be a positive time [s], got {window_s!r}")
    window = max(polyorder + 2, int(round(window_s * sample_rate_hz)))
    return window + 1 - window % 2


def smooth_within_slip(speed: np.ndarray, stick: np.ndarray, window: int,
                       sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Savitzky-Golay (cubic) speed and acceleration, each slip phase filtered on its own.

    A window that straddled a stick corner would smear the stick (speed zero, the law not in
    force) into the slip samples next to it, exactly where a static peak or the fast start of
    slip shows; filtering each slip run separately, with polynomial fits at its ends
    (``mode="interp"``), keeps the corner sharp, so the stick margin need not grow with the
    window. Runs shorter than the window get the longest odd window they hold (at least 5
    samples), or central differences. Stick samples keep their values (the fit never uses
    them) and a zero acceleration.
    """
    from scipy.signal import savgol_filter  # imported when used (start-up)

    speed = np.asarray(speed, dtype=float)
    smoothed = speed.copy()
    acceleration = np.zeros_like(speed)
    slip = ~np.asarray(stick, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], slip.astype(np.int8), [0]])))
    delta = 1.0 / sample_rate_hz
    for first, last in zip(edges[::2], edges[1::2], strict=True):
        part = speed[first:last]
        length = min(window, part.size - (1 - part.size % 2))
        if length >= 5:
            smoothed[first:last] = savgol_filter(part, length, 3, mode="interp")
            acceleration[first:last] = savgol_filter(part, length, 3, deriv=1, delta=delta,
                                                     mode="interp")
        elif part.size >= 2:
            acceleration[first:last] = np.gradient(part, delta)
    return smoothed, acceleration


def white_noise_std(signal: np.ndarray, groups: np.ndarray | None = None) -> float:
    """Standard deviation of the white noise on a sampled signal, from its second differences.

    The second difference of a smooth signal sampled fast is nearly zero, while white noise of
    standard deviation ``s`` gives second differences of standard deviation ``s sqrt(6)``; the
    median absolute deviation keeps turning points and glitches from inflating it. ``groups``
    labels contiguous runs (a second difference across two runs, e.g. over a stick phase that
    was left out, is not noise); None: one run. NaN with fewer than 10 differences.
    """
    signal = np.asarray(signal, dtype=float)
    second = signal[2:] - 2.0 * signal[1:-1] + signal[:-2]
    if groups is not None:
        groups = np.asarray(groups)
        same = (groups[2:] == groups[1:-1]) & (groups[1:-1] == groups[:-2])
        second = second[same]
    if second.size < 10:
        return math.nan
    mad = float(np.median(np.abs(second - np.median(second))))
    return 1.4826 * mad / math.sqrt(6.0)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` (odd) samples, shrinking at the ends."""
    if window <= 1:
        return values.copy()
    return (
        pd.Series(values).rolling(window, center=True, min_periods=1).mean().to_numpy()
    )


def smoothing_window(smoothing_s: float, sample_rate_hz: float) -> int:
    """Number of samples of the moving average: ``round(smoothing_s * rate)`` made odd."""
    window = int(round(smoothing_s * sample_rate_hz))
    if window <= 1:
        return 1
    return window if window % 2 == 1 else window + 1
