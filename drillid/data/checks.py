"""Checks on measurement channels: time axis, finiteness, units, sensor glitches.

Each check either raises :class:`~drillid.errors.DataError` with a message that names the
problem and the fix, or returns boolean masks of the samples it found suspicious. Suspicious
samples are masked and reported, never silently repaired: a calibration must not fit a sensor
glitch, and must not quietly drop data either.

Start-up: scipy.signal, scipy.stats and scipy.ndimage are imported inside the checks that use
them; every command imports :mod:`drillid.data`, and at module level they cost about 1.3 s of
``drillid simulate``'s 2.7 s (``python -X importtime``).
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from drillid.errors import DataError

logger = logging.getLogger(__name__)

#: Relative deviation of a time step from the median step that still counts as regular sampling.
#: Loggers write times rounded to a few digits, so exact equality is too strict; 1 % is far below
#: any real dropout or rate change.
SAMPLING_TOLERANCE = 0.01

#: 95th percentile of |speed| above which a channel declared in rad/s is taken to be in rpm.
#: 60 rad/s is about 570 rpm, beyond any drill string or lab rig, while typical rpm readings
#: (60-200 rpm) exceed it.
RPM_SUSPICION_RAD_S = 60.0

#: Largest plausible 95th percentile of |torque| in N m: about ten times the torque rating of
#: the largest top drives (100-150 kN m). A record above it was written in N m and declared (or
#: defaulted) as kN m.
TORQUE_MAX_N_M = 2.0e6

#: Weight on bit [N] from which a record is taken to come from a well, not a lab rig (the UFRJ
#: rig loads its bit with about 540 N; a field bit carries 10-300 kN).
FIELD_WOB_N = 5.0e3

#: Bit depth [m] from which a record is taken to come from a well.
FIELD_DEPTH_M = 100.0

#: Smallest plausible ratio of the median |torque on bit| to the median weight on bit [m] in a
#: well: torque = mu WOB D / 3 with a friction coefficient mu >= 0.05 and a bit diameter
#: D >= 0.1 m gives 1.7e-3 m; the paper's field string runs at about 0.1 m. A torque in kN m
#: read as N m gives 1000 times less (1e-4 m for the paper's).
TORQUE_PER_WOB_MIN_M = 3.0e-4

#: Smallest plausible 95th percentile of |torque on bit| [N m] in a well (any bit at a depth of
#: 100 m or more, carrying a field weight, turns against hundreds of N m at least).
FIELD_TORQUE_MIN_N_M = 100.0

#: How a message says to keep the units as declared, on the command line and in Python.
KEEP_UNITS = "give --no-unit-check (in Python: load_measurements(..., check_units=False))"

#: Record-wise false-alarm probability of the spike check: the chance that a record of clean
#: channels (a smooth signal plus Gaussian noise, white or coloured) has any sample flagged.
#: :func:`detect_glitches` shares it among the channels.
SPIKE_FALSE_ALARM = 0.01

#: Two-sided Gaussian tail probability per sample for growing a detected spike into its flanks.
#: Only samples next to a detected spike are tested at this level, so it sets how much of a
#: glitch's edge is masked (1 %: about one clean neighbour in a hundred joins), not how often a
#: clean record is flagged.
SPIKE_FLANK_LEVEL = 0.01


def check_time(time: np.ndarray) -> None:
    """Check the time axis is finite and strictly increasing.

    Raises
    ------
    DataError
        Naming the first non-finite sample, the first duplicated time or the first step backwards
        (its index and time).
    """
    bad = ~np.isfinite(time)
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise DataError(
            f"time column has {int(bad.sum())} non-finite value(s), first at index {index}; "
            "time cannot be masked, fix or drop those rows"
        )
    if time.size < 2:
        raise DataError(f"the record has {time.size} sample(s); at least 2 are needed")
    step = np.diff(time)
    duplicates = np.flatnonzero(step == 0)
    if duplicates.size:
        index = int(duplicates[0]) + 1
        raise DataError(
            f"duplicate times: {duplicates.size} sample(s) repeat the previous time, first at "
            f"index {index} (t = {time[index]:.6g} s); remove duplicated rows"
        )
    backwards = np.flatnonzero(step < 0)
    if backwards.size:
        index = int(backwards[0]) + 1
        raise DataError(
            f"time is not strictly increasing: it goes backwards at index {index} "
            f"(t = {time[index]:.6g} s after {time[index - 1]:.6g} s), {backwards.size} time(s) "
            "in all; sort the rows or split the record where the logger restarted"
        )


def sampling_rate(time: np.ndarray, tolerance: float = SAMPLING_TOLERANCE) -> tuple[float, bool]:
    """Return ``(rate_hz, regular)`` from the median time step.

    ``regular`` is False when any step deviates from the median step by more than
    ``tolerance`` times the median step (a dropout, a rate change, jitter).
    """
    step = np.diff(time)
    median_step = float(np.median(step))
    regular = bool(np.all(np.abs(step - median_step) <= tolerance * median_step))
    return 1.0 / median_step, regular


def describe_irregularity(time: np.ndarray) -> str:
    """One sentence on the worst irregular step, for error messages."""
    step = np.diff(time)
    median_step = float(np.median(step))
    worst = int(np.argmax(np.abs(step - median_step)))
    count = int(np.sum(np.abs(step - median_step) > SAMPLING_TOLERANCE * median_step))
    return (
        f"{count} step(s) deviate from the median step {median_step:.6g} s by more than "
        f"{SAMPLING_TOLERANCE:.0%}; the worst is {step[worst]:.6g} s at index {worst + 1} "
        f"(t = {time[worst + 1]:.6g} s)"
    )


def resample_uniform(
    frame: pd.DataFrame, masks: dict[str, np.ndarray], rate_hz: float
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """Linearly interpolate every channel onto a uniform grid at ``rate_hz``.

    Linear interpolation adds no overshoot, which matters for a speed that sits at zero during
    stick. It is not an anti-alias filter: resample to a rate no lower than the data's own, and
    low-pass afterwards if needed. Non-finite samples are skipped when interpolating, and a new
    sample inherits a mask when either of its two bracketing original samples is masked.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise DataError(f"resample_hz must be a positive number, got {rate_hz}")
    time = frame["time_s"].to_numpy()
    count = int(np.floor((time[-1] - time[0]) * rate_hz + 1e-9)) + 1
    grid = time[0] + np.arange(count) / rate_hz
    out = {"time_s": grid}
    for name in frame.columns:
        if name == "time_s":
            continue
        values = frame[name].to_numpy()
        finite = np.isfinite(values)
        if finite.sum() < 2:
            out[name] = np.full(count, np.nan)
            continue
        out[name] = np.interp(grid, time[finite], values[finite])
    right = np.clip(np.searchsorted(time, grid, side="left"), 0, time.size - 1)
    left = np.clip(right - 1, 0, time.size - 1)
    exact = time[right] == grid
    new_masks = {}
    for reason, mask in masks.items():
        hit = mask[right] | (mask[left] & ~exact)
        new_masks[reason] = hit
    return pd.DataFrame(out), new_masks


def check_speed_units(frame: pd.DataFrame, sources: dict[str, str]) -> None:
    """Refuse angular speeds whose size says they were recorded in rpm, not rad/s.

    Parameters
    ----------
    frame
        Canonical frame in SI units.
    sources
        Canonical column name -> source column name, used to spell the fix.

    Raises
    ------
    DataError
        If the 95th percentile of |speed| exceeds :data:`RPM_SUSPICION_RAD_S`; the message shows
        the ``NAME:rpm`` mapping that fixes it. Torques: :func:`check_torque_units`.
    """
    for name, key in (("bit_speed_rad_s", "bit_speed"), ("top_speed_rad_s", "top_speed")):
        if name not in frame:
            continue
        values = np.abs(frame[name].to_numpy())
        values = values[np.isfinite(values)]
        if values.size == 0:
            continue
        level = float(np.percentile(values, 95))
        if level > RPM_SUSPICION_RAD_S:
            source = sources.get(name, name)
            raise DataError(
                f"{name}: 95th percentile of |speed| is {level:.4g} rad/s "
                f"({level * 60 / (2 * np.pi):.4g} rpm if it were rad/s), implausible for a drill "
                f"string; the channel looks like it is in rpm. Declare the unit with "
                f"--columns '{key}={source}:rpm', or, if it really is rad/s, {KEEP_UNITS}"
            )


def check_torque_units(frame: pd.DataFrame, sources: dict[str, str]) -> None:
    """Refuse torques whose size says they were recorded in another unit than declared.

    Torque alone cannot tell a lab rig (0.5 N m on the UFRJ rig) from a field record in kN m
    read as N m (10 N m for the paper's string), so a torque is called too small only when the
    record shows it comes from a well: a weight on bit of :data:`FIELD_WOB_N` or more, against
    which the torque is implausibly small (median ratio below :data:`TORQUE_PER_WOB_MIN_M`), or
    a bit depth of :data:`FIELD_DEPTH_M` or more with a torque below
    :data:`FIELD_TORQUE_MIN_N_M`. A torque above :data:`TORQUE_MAX_N_M` is too large for any
    string.

    Parameters
    ----------
    frame
        Canonical frame in SI units.
    sources
        Canonical column name -> source column name, used to spell the fix.

    Raises
    ------
    DataError
        Naming the channel, its level and the ``--columns 'KEY=SOURCE:kN m'`` (or ``:N m``)
        mapping that fixes it.
    """
    for name, key in (("torque_on_bit_Nm", "torque_on_bit"), ("top_torque_Nm", "top_torque")):
        torque = _finite_magnitude(frame, name)
        if torque is None:
            continue
        source = sources.get(name, name)
        level = float(np.percentile(torque, 95))
        if level > TORQUE_MAX_N_M:
            raise DataError(
                f"{name}: 95th percentile of |torque| is {level:.4g} N m, beyond any drill "
                f"string (top drives deliver up to about 150 kN m); the channel looks like it "
                f"is in N m declared as kN m. Declare the unit with --columns "
                f"'{key}={source}:N m', or, if it really is kN m, {KEEP_UNITS}")
        if name != "torque_on_bit_Nm":
            continue  # the top torque also turns the string against the wellbore
        reason = _small_for_a_well(frame, torque, level)
        if reason is not None:
            raise DataError(
                f"{name}: {reason}; the channel looks like it is in kN m read as N m. Declare "
                f"the unit with --columns '{key}={source}:kN m', or, if it really is N m, "
                f"{KEEP_UNITS}")


def _finite_magnitude(frame: pd.DataFrame, name: str) -> np.ndarray | None:
    """|values| of the finite samples of column ``name``; None when there are none."""
    if name not in frame:
        return None
    values = np.abs(frame[name].to_numpy(dtype=float))
    values = values[np.isfinite(values)]
    return values if values.size else None


def _small_for_a_well(frame: pd.DataFrame, torque: np.ndarray, level: float) -> str | None:
    """Why the torque on bit ``torque`` (95th percentile ``level``) is too small for the well
    the record comes from; None when it is plausible, or the record may come from a lab rig."""
    wob = _finite_magnitude(frame, "wob_N")
    if wob is not None and float(np.median(wob)) >= FIELD_WOB_N:
        weight = float(np.median(wob))
        ratio = float(np.median(torque)) / weight
        if ratio < TORQUE_PER_WOB_MIN_M:
            return (f"median |torque on bit| {float(np.median(torque)):.4g} N m against a median "
                    f"weight on bit of {weight:.4g} N is {ratio:.2g} m of torque per newton, "
                    f"below the {TORQUE_PER_WOB_MIN_M:.1g} m of any bit in a well")
    depth = _finite_magnitude(frame, "depth_m")
    if depth is not None and float(np.median(depth)) >= FIELD_DEPTH_M \
            and level < FIELD_TORQUE_MIN_N_M:
        return (f"95th percentile of |torque on bit| is {level:.4g} N m at a bit depth of "
                f"{float(np.median(depth)):.4g} m, below the {FIELD_TORQUE_MIN_N_M:g} N m of any "
                "bit in a well")
    return None


def _odd_window(window_s: float, sample_rate_hz: float, minimum: int) -> int:
    samples = max(minimum, int(round(window_s * sample_rate_hz)))
    return samples + 1 - samples % 2


def spike_threshold(count: int, false_alarm: float = SPIKE_FALSE_ALARM) -> float:
    """Number of standard deviations that ``count`` Gaussian samples all stay within.

    The union (Bonferroni) bound gives ``P(any |z_i| > c) <= count * 2 Q(c)`` whatever the
    correlation between the samples, so ``c = Q^-1(false_alarm / (2 count))`` keeps the chance
    that any of ``count`` clean samples crosses it at most ``false_alarm``: about 5.1 for 30 000
    samples and 1 %, 5.7 for a million, growing only like ``sqrt(2 ln count)``.

    Parameters
    ----------
    count
        Number of samples tested.
    false_alarm
        Allowed probability that any of them is flagged, in (0, 1).

    Returns
    -------
    float
        The threshold ``c`` in standard deviations.
    """
    if not 0.0 < false_alarm < 1.0:
        raise DataError(f"false_alarm must lie in (0, 1), got {false_alarm}")
    from scipy.stats import norm  # imported when used (module docstring: start-up)

    return float(norm.isf(false_alarm / (2.0 * max(int(count), 1))))


def find_spikes(
    values: np.ndarray,
    sample_rate_hz: float,
    window_s: float = 0.075,
    false_alarm: float = SPIKE_FALSE_ALARM,
    chunk: int = 50_000,
) -> np.ndarray:
    """Flag samples (single or in short bursts) that jump away from their neighbours and back.

    Each sample ``x_i`` is compared with a centred window of ``w`` samples around it in two ways:

    * ``r_lin = x_i - mean(the other w - 1 samples)``, a linear filter of the record: on
      Gaussian noise, white or coloured, it is exactly Gaussian, so its robust standard
      deviation over the record, ``sigma = 1.4826 * MAD(r_lin)``, and the Gaussian tail give an
      honest false-alarm rate;
    * ``r_med = x_i - median(window)`` (the Hampel residual), which a nearby spike does not drag
      and which is zero on any monotone stretch, steps included, so a sharp but clean corner of
      a stick-slip signal is not a spike.

    A sample is a spike when both residuals have the same sign and both exceed
    ``c * max(sigma, s_i, q / sqrt(12))``: ``c`` = :func:`spike_threshold` of the number of
    samples and ``false_alarm``; ``s_i = 1.4826 * MAD`` of the window, the local spread, which
    keeps a fast but clean swing of the signal from counting; ``q / sqrt(12)`` the rounding
    noise of a channel recorded with resolution ``q``. Because every sample flagged has
    ``|r_lin| > c * sigma``, the chance that a channel of a slowly varying signal plus
    stationary Gaussian noise has any spike flagged is at most ``false_alarm`` (up to the error
    of ``sigma``'s estimate, well under 1 % for thousands of samples), for any record length
    and noise spectrum. Samples next to a spike whose residuals have its sign and exceed the
    per-sample :data:`SPIKE_FLANK_LEVEL` threshold (2.6 sigma) join it, so a glitch's edges are
    masked with its peak.

    In a 10-minute 50 Hz record of white noise (``c`` about 5.1; 5.4 when
    :func:`detect_glitches` shares 1 % among five channels) a single-sample spike of 12 sigma is
    found every time and one of 8 sigma nine times in ten; bursts need more at 50 Hz, where a
    few samples of the burst already widen the 11-sample window's spread. A glitch on top of a
    swing of the signal as large as itself (a dip as the speed steps up) stands out against the
    window's spread only if it is several times larger.

    Parameters
    ----------
    values
        One channel; non-finite samples are never flagged here (they are flagged as ``nan``).
    sample_rate_hz
        Sample rate, to turn ``window_s`` into samples.
    window_s
        Window length, at least 11 samples. It must be more than twice a burst's length so the
        median is not dragged by the burst (the UFRJ rig's dips last 5-9 ms), yet short against
        a stick-slip cycle so the signal's own swing stays out of the residuals. 75 ms finds
        the isolated top-speed dips of the UFRJ record and nothing on its other channels.
    false_alarm
        Allowed probability that a clean channel has any sample flagged.
    chunk
        Samples processed at a time, bounding memory for long records.

    Returns
    -------
    numpy.ndarray
        Boolean mask, True at spikes.
    """
    window = _odd_window(window_s, sample_rate_hz, 11)
    half = window // 2
    finite = np.isfinite(values)
    count = int(finite.sum())
    if count < window:
        return np.zeros(values.size, dtype=bool)
    filled = fill_gaps(values)
    # Reflecting (not repeating) the ends keeps the first and last windows' spread honest.
    padded = np.pad(filled, half, mode="reflect")
    # Running sums of the channel less its median: an offset large against the noise (a depth in
    # metres, a WOB in newtons) would otherwise cost the differences their last digits.
    offset = float(np.median(filled))
    sums = np.concatenate([[0.0], np.cumsum(padded - offset)])
    linear = filled - offset - (sums[window:] - sums[:-window] - (filled - offset)) / (window - 1)
    hampel = np.empty(values.size)
    spread = np.empty(values.size)
    for start in range(0, values.size, chunk):
        stop = min(values.size, start + chunk)
        windows = sliding_window_view(padded[start : stop + 2 * half], window)
        median = np.median(windows, axis=1)
        hampel[start:stop] = filled[start:stop] - median
        spread[start:stop] = 1.4826 * np.median(np.abs(windows - median[:, None]), axis=1)
    noise = 1.4826 * float(np.median(np.abs(linear[finite] - np.median(linear[finite]))))
    levels = np.unique(filled[finite])
    resolution = float(np.min(np.diff(levels))) if levels.size > 1 else 0.0
    # A quantised channel's rounding noise, and float round-off on a constant one, are floors
    # that keep a MAD of exactly zero from turning every last-digit change into a spike.
    floor = max(
        resolution / np.sqrt(12.0),
        1e-12 * float(np.max(np.abs(filled[finite]))),
        np.finfo(float).tiny,
    )
    scale = np.maximum(np.maximum(spread, noise), floor)
    # Both residuals must agree in sign; the smaller of the two is the evidence.
    same_sign = np.sign(linear) == np.sign(hampel)
    score = np.where(same_sign, np.minimum(np.abs(linear), np.abs(hampel)), 0.0) / scale
    score = np.where(finite, score, 0.0)
    strong = score > spike_threshold(count, false_alarm)
    from scipy.stats import norm  # imported when used (module docstring: start-up)

    weak = score > float(norm.isf(SPIKE_FLANK_LEVEL / 2.0))
    return _grow(strong, weak, np.sign(linear))


def _grow(strong: np.ndarray, weak: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Runs of ``weak | strong`` samples of one sign that hold at least one ``strong`` sample."""
    out = np.zeros(strong.size, dtype=bool)
    for direction in (-1.0, 1.0):
        candidate = (weak | strong) & (sign == direction)
        # Number the runs (1, 2, ...; 0 outside them) and keep those a strong sample is in.
        run = np.cumsum(candidate & ~np.concatenate([[False], candidate[:-1]])) * candidate
        hit = np.zeros(int(run.max()) + 1, dtype=bool)
        hit[run[strong & candidate]] = True
        hit[0] = False
        out |= hit[run]
    return out


def find_stuck(
    values: np.ndarray, sample_rate_hz: float, min_duration_s: float = 0.5
) -> np.ndarray:
    """Flag runs where a channel repeats exactly the same value for ``min_duration_s`` or longer.

    A live sensor always carries some noise, so a derivative that is exactly zero for half a
    second means a frozen logger, a saturated or disconnected channel, or a hold-last-value gap
    fill. (A bit in stick shows a *measured* speed near, but not exactly, zero.)
    """
    if values.size == 0:
        return np.zeros(0, dtype=bool)
    # Label runs of identical consecutive values (NaN never equals itself, so it never runs);
    # every sample of a run at least min_duration_s long is stuck. Runs are counted one by
    # one: a slow staircase (a quantised depth) repeats each value briefly and is not stuck.
    change = np.concatenate([[True], values[1:] != values[:-1]])
    run = np.cumsum(change) - 1
    lengths = np.bincount(run)
    return lengths[run] >= int(np.ceil(min_duration_s * sample_rate_hz))


#: Smallest roughness, as a share of the channel's standard deviation, that can make a stretch
#: erratic (:func:`find_erratic`).
MIN_ROUGHNESS_SHARE = 0.01


def find_erratic(
    values: np.ndarray,
    sample_rate_hz: float,
    factor: float = 7.0,
    smooth_s: float = 0.05,
    window_s: float = 0.2,
    min_duration_s: float = 0.5,
) -> np.ndarray:
    """Flag long stretches where a channel is far rougher than it usually is.

    The roughness is the RMS, over ``window_s``, of the residual left after a local quadratic fit
    (Savitzky-Golay, ``smooth_s`` long); it is divided by its median over the record. Removing the
    local quadratic first means steep but smooth slip ramps do not count as rough; what remains is
    noise and features narrower than ``smooth_s``. A channel whose roughness stays above
    ``factor`` times its typical value for at least ``min_duration_s`` is reading nonsense, such
    as the UFRJ top-speed channel oscillating between +5 and -20 rad/s at about 40 Hz while the
    bit is stuck. Isolated spikes make only short rough stretches and are left to
    :func:`find_spikes`.

    A stretch also has to be rough on the channel's own scale (its roughness at least
    :data:`MIN_ROUGHNESS_SHARE` of the channel's standard deviation): a record low-passed before
    it was written has almost no roughness left, and against that median the curvature of every
    smoothed stick-slip transition looks "rough" (28 % of a 2-Hz low-passed full-stick twin's
    torque was masked, every stick's neighbourhood, with roughness below 0.05 N m on a
    1.5 kN m channel).
    """
    finite = np.isfinite(values)
    smooth_window = _odd_window(smooth_s, sample_rate_hz, 5)
    if finite.sum() < max(smooth_window, 10):
        return np.zeros(values.size, dtype=bool)
    # Imported when used (module docstring: start-up).
    from scipy.ndimage import uniform_filter1d
    from scipy.signal import savgol_filter

    filled = fill_gaps(values)
    residual = filled - savgol_filter(filled, smooth_window, 2)
    window = _odd_window(window_s, sample_rate_hz, 5)
    roughness = np.sqrt(np.clip(uniform_filter1d(residual**2, window, mode="nearest"), 0, None))
    typical = float(np.median(roughness))
    # A noiseless signal has zero typical roughness; compare against float round-off instead.
    typical = max(typical, 1e-12 * float(np.max(np.abs(filled))) + np.finfo(float).tiny)
    scale = MIN_ROUGHNESS_SHARE * float(np.std(filled))
    rough = roughness > max(factor * typical, scale)
    return _long_runs(rough, int(np.ceil(min_duration_s * sample_rate_hz))) & finite


def _long_runs(mask: np.ndarray, min_length: int) -> np.ndarray:
    """Keep only runs of True that are at least ``min_length`` samples long."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    out = np.zeros(mask.size, dtype=bool)
    for start, stop in zip(starts, stops, strict=True):
        if stop - start >= min_length:
            out[start:stop] = True
    return out


def fill_gaps(values: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Return a copy with non-finite (and not ``valid``) samples linearly interpolated.

    Filters and derivatives need a gap-free signal; interpolating across a masked sample keeps
    it from disturbing its neighbours. The filled values are only a device for filtering: the
    mask stays, so they are never fitted.
    """
    values = np.asarray(values, dtype=np.float64)
    good = np.isfinite(values)
    if valid is not None:
        good &= np.asarray(valid, dtype=bool)
    if good.all():
        return values.copy()
    if not good.any():
        raise DataError("cannot fill gaps: the channel has no valid sample")
    index = np.arange(values.size)
    return np.interp(index, index[good], values[good])


def detect_glitches(
    frame: pd.DataFrame,
    sample_rate_hz: float,
    *,
    spike_window_s: float = 0.075,
    spike_false_alarm: float = SPIKE_FALSE_ALARM,
    stuck_duration_s: float = 0.5,
    erratic_factor: float = 7.0,
    erratic_duration_s: float = 0.5,
) -> dict[str, np.ndarray]:
    """Run the spike, stuck and erratic detectors on every channel except time.

    ``spike_false_alarm`` is the chance that a record of clean channels has any spike flagged;
    it is shared equally among the channels (the union bound again), so adding channels does
    not make a clean record more likely to be flagged.

    Returns
    -------
    dict
        ``{"spike:<column>": mask, "stuck:<column>": mask, "erratic:<column>": mask}``, one entry
        per detector and channel, including empty masks so reports can say "none found".
    """
    channels = [name for name in frame.columns if name != "time_s"]
    masks: dict[str, np.ndarray] = {}
    for name in channels:
        values = frame[name].to_numpy()
        masks[f"spike:{name}"] = find_spikes(
            values,
            sample_rate_hz,
            window_s=spike_window_s,
            false_alarm=spike_false_alarm / len(channels),
        )
        masks[f"stuck:{name}"] = find_stuck(values, sample_rate_hz, stuck_duration_s)
        masks[f"erratic:{name}"] = find_erratic(
            values, sample_rate_hz, factor=erratic_factor, min_duration_s=erratic_duration_s
        )
    return masks


def describe_mask(mask: np.ndarray, time: np.ndarray) -> str:
    """Count and time ranges of a mask, for reports (``"120 samples in 3 stretches: ..."``)."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    ranges = ", ".join(
        f"{time[a]:.3f}-{time[b - 1]:.3f} s" for a, b in zip(starts[:5], stops[:5], strict=True)
    )
    more = f" and {starts.size - 5} more" if starts.size > 5 else ""
    return f"{int(mask.sum())} sample(s) in {starts.size} stretch(es): {ranges}{more}"
