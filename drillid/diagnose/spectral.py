"""Spectral test of a varying drive: a periodic line in a record channel (the top speed).

Why a second test
-----------------
The slow-speed score of :mod:`drillid.diagnose.dynamic` compares moving averages over three
stick-slip periods. A top speed that *oscillates* with a period between half and twice the
stick-slip period, without slow wander, is averaged out by that window: the slow speed barely
moves and the score misses an effect that does drive the string. A periodic component is what
a spectral test sees best, whatever its period relative to the averaging window.

The test
--------
Thomson's multitaper harmonic F-test (Thomson 1982, "Spectrum estimation and harmonic analysis",
Proc. IEEE 70(9), section XIII; Percival & Walden 1993, section 10.11). The detrended channel
``x`` is multiplied by ``K = 2 NW - 1`` discrete prolate spheroidal (Slepian) tapers ``v_k`` of
time-bandwidth ``NW`` (:func:`scipy.signal.windows.dpss`, unit energy); ``Y_k(f)`` are their
Fourier transforms and ``U_k = sum_t v_k(t)``. A line ``A cos(2 pi f t + phi)`` makes
``Y_k(f) = mu U_k`` with ``mu = A exp(i phi) / 2``; its least-squares estimate and the F
statistic are

    mu(f) = sum_k U_k Y_k(f) / sum_k U_k^2,
    F(f) = (K - 1) |mu(f)|^2 sum_k U_k^2 / sum_k |Y_k(f) - mu(f) U_k|^2,

``F ~ F(2, 2K - 2)`` where the spectrum is smooth within ``+-W = NW / T`` of ``f`` (no line):
the test compares the power a line explains with the continuous background *at that
frequency*, so it needs no model of the background (coloured noise, the smoothing's roll-off).

Frequencies tested
------------------
The issue's oscillations have periods between half and twice the stick-slip period
``T0 = 1 / f0``; the band tested is periods :data:`BAND_PERIODS` times ``T0`` (a margin on both
sides). Excluded: lines within ``W + HARMONIC_TOLERANCE k f0`` of a harmonic ``k f0`` (a top
drive fed back by the string's torque ripples at the stick-slip frequency and its harmonics;
that is the string driving the drive, not a drive oscillating by itself, and a leak of the
cycles into the channel), and frequencies below ``2 W`` (the mean and trend). The grid is the
FFT padded to at least :data:`PAD` times the record length, finer than the Rayleigh resolution
``1 / T`` so a line between Fourier frequencies is not missed.

Significance
------------
A fixed false-alarm rate per record, :data:`FALSE_ALARM` (1 %): the largest F in the band is
compared with the ``1 - FALSE_ALARM / n`` quantile of ``F(2, 2K - 2)``, ``n`` the number of
grid frequencies tested (Bonferroni). Neighbouring grid frequencies are correlated (the grid is
padded, and F is smooth over ``2 W``), so the correction is conservative: the false-alarm rate
of a record without a line is at most 1 %. A significant line is *found* only if its amplitude
is also at least :data:`MIN_RELATIVE_AMPLITUDE` of the channel's mean (1 % of Omega for the top
speed, a drillid choice): a long record detects a ripple far too small to change the string's
motion, and a diagnosis must not name an effect that does nothing.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from drillid.errors import ConfigError, DataError

logger = logging.getLogger(__name__)

__all__ = ["BAND_PERIODS", "FALSE_ALARM", "HARMONIC_TOLERANCE", "MIN_RELATIVE_AMPLITUDE",
           "TIME_BANDWIDTH", "HarmonicSpectrum", "LineDetection", "detect_line",
           "harmonic_f_test", "refine_peak"]

#: Time-bandwidth product NW of the tapers (K = 2 NW - 1 = 7 tapers, F(2, 12) under the null).
TIME_BANDWIDTH = 4.0
#: False-alarm rate of the line test per record and channel.
FALSE_ALARM = 0.01
#: Periods tested, in stick-slip periods (the issue's half to twice, with a margin).
BAND_PERIODS = (0.4, 2.5)
#: Half-width of the exclusion around the k-th harmonic, beyond W, as a fraction of k f0: the
#: stick-slip frequency wanders with eta from cycle to cycle and is estimated from the record.
HARMONIC_TOLERANCE = 0.05
#: A line smaller than this fraction of the channel's mean is never *found* (module docstring).
MIN_RELATIVE_AMPLITUDE = 0.01
#: The FFT grid has at least this many points per sample of the record.
PAD = 4


@dataclass
class HarmonicSpectrum:
    """Thomson's harmonic F-test of one channel on a padded FFT grid.

    Attributes
    ----------
    frequency_hz
        The grid (0 to Nyquist).
    f_statistic
        F(f), distributed F(2, ``dof``) where there is no line.
    amplitude
        Amplitude ``2 |mu(f)|`` of the line at f, in the channel's unit.
    power
        Multitaper power spectrum (mean of the eigenspectra), for locating peaks.
    half_bandwidth_hz
        W = NW / T.
    n_tapers
        K.
    """

    frequency_hz: np.ndarray
    f_statistic: np.ndarray
    amplitude: np.ndarray
    power: np.ndarray
    half_bandwidth_hz: float
    n_tapers: int

    @property
    def dof(self) -> tuple[int, int]:
        """Degrees of freedom of F under the null: (2, 2K - 2)."""
        return 2, 2 * self.n_tapers - 2

    def p_value(self, f_statistic: float) -> float:
        """Probability of an F at least this large at one frequency without a line."""
        from scipy.stats import f as f_distribution

        return float(f_distribution.sf(f_statistic, *self.dof))


@dataclass
class LineDetection:
    """The outcome of :func:`detect_line` (plain values, JSON-ready through :meth:`to_dict`).

    Attributes
    ----------
    found
        A line is significant and at least :data:`MIN_RELATIVE_AMPLITUDE` of the mean.
    channel
        The channel tested.
    frequency_hz, period_s
        The strongest line tested (largest F), NaN when nothing could be tested.
    amplitude, relative_amplitude
        Its amplitude in the channel's unit and as a fraction of the channel's mean.
    f_statistic, f_threshold
        Its F and the threshold F at the corrected false-alarm rate.
    p_value, p_value_corrected
        The single-frequency p-value and ``min(1, n p)`` (Bonferroni over ``n_tests``).
    n_tests
        Grid frequencies tested.
    false_alarm
        The false-alarm rate per record.
    stick_slip_hz
        The stick-slip frequency f0 whose harmonics were excluded.
    band_hz
        The band tested.
    excluded_hz
        The excluded intervals (harmonics) that overlap the band.
    time_bandwidth, n_tapers, half_bandwidth_hz
        NW, K and W.
    min_relative_amplitude
        The amplitude floor.
    reason
        One sentence: what was found, or why not.
    """

    found: bool
    channel: str
    frequency_hz: float
    period_s: float
    amplitude: float
    relative_amplitude: float
    f_statistic: float
    f_threshold: float
    p_value: float
    p_value_corrected: float
    n_tests: int
    false_alarm: float
    stick_slip_hz: float
    band_hz: tuple[float, float]
    excluded_hz: list[tuple[float, float]] = field(default_factory=list)
    time_bandwidth: float = TIME_BANDWIDTH
    n_tapers: int = 0
    half_bandwidth_hz: float = math.nan
    min_relative_amplitude: float = MIN_RELATIVE_AMPLITUDE
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["test"] = "Thomson multitaper harmonic F-test"
        out["band_hz"] = list(self.band_hz)
        out["excluded_hz"] = [list(interval) for interval in self.excluded_hz]
        return out


def _check_signal(signal: np.ndarray, rate_hz: float) -> np.ndarray:
    values = np.asarray(signal, dtype=float)
    if values.ndim != 1 or values.size < 16:
        raise DataError(f"the spectral test needs a 1-D signal of at least 16 samples, got "
                        f"shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise DataError("the spectral test needs a gap-free signal (fill or mask gaps first)")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"rate_hz must be positive, got {rate_hz!r}")
    return values


@functools.lru_cache(maxsize=8)
def _tapers(n: int, time_bandwidth: float, n_tapers: int) -> np.ndarray:
    """Unit-energy Slepian tapers, cached: computing them costs about a second for a 300-s
    record at 50 Hz, and a diagnosis tests several channels of the same length."""
    from scipy.signal.windows import dpss

    tapers = dpss(n, time_bandwidth, n_tapers, norm=2)
    tapers.setflags(write=False)
    return tapers


def harmonic_f_test(signal: np.ndarray, rate_hz: float, *,
                    time_bandwidth: float = TIME_BANDWIDTH, pad: int = PAD) -> HarmonicSpectrum:
    """Thomson's harmonic F-test of ``signal`` at every frequency of a padded grid.

    Parameters
    ----------
    signal
        Gap-free samples at ``rate_hz``; the mean and linear trend are removed first.
    rate_hz
        Sample rate [Hz].
    time_bandwidth
        NW; ``K = round(2 NW) - 1`` tapers.
    pad
        The grid has at least ``pad`` times as many points as the signal (a power of two).

    Returns
    -------
    HarmonicSpectrum

    Raises
    ------
    DataError
        For a short or non-finite signal.
    ConfigError
        For a time-bandwidth that gives fewer than 2 tapers or more than the record allows.
    """
    from scipy.signal import detrend

    values = _check_signal(signal, rate_hz)
    n = values.size
    n_tapers = int(round(2.0 * time_bandwidth)) - 1
    if n_tapers < 2 or time_bandwidth >= n / 2:
        raise ConfigError(f"time_bandwidth {time_bandwidth!r} gives {n_tapers} tapers for "
                          f"{n} samples; use 1.5 <= NW < {n / 2:g}")
    tapers = _tapers(n, float(time_bandwidth), n_tapers)
    # U_k: the tapers' sums, the transfer of a line at its own frequency (odd tapers ~ 0).
    sums = tapers.sum(axis=1)
    size = 1 << int(math.ceil(math.log2(max(pad, 1) * n)))
    eigen = np.fft.rfft(tapers * detrend(values)[None, :], n=size, axis=1)
    weight = float(sums @ sums)
    mu = (sums @ eigen) / weight
    misfit = np.sum(np.abs(eigen - mu[None, :] * sums[:, None]) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f_statistic = (n_tapers - 1) * np.abs(mu) ** 2 * weight / misfit
    f_statistic = np.where(np.isfinite(f_statistic), f_statistic, 0.0)
    frequency = np.fft.rfftfreq(size, d=1.0 / rate_hz)
    return HarmonicSpectrum(
        frequency_hz=frequency, f_statistic=f_statistic, amplitude=2.0 * np.abs(mu),
        power=np.mean(np.abs(eigen) ** 2, axis=0) / rate_hz,
        half_bandwidth_hz=time_bandwidth * rate_hz / n, n_tapers=n_tapers,
    )


def refine_peak(signal: np.ndarray, rate_hz: float, around_hz: float, within_hz: float, *,
                time_bandwidth: float = TIME_BANDWIDTH) -> float:
    """The frequency of the multitaper spectrum's peak within ``around_hz +- within_hz``.

    Refines a coarse estimate (a Welch peak, whose bins are 1/64 Hz) to the record's resolution,
    so that the harmonics excluded by :func:`detect_line` sit where the cycles' lines are.
    """
    spectrum = harmonic_f_test(signal, rate_hz, time_bandwidth=time_bandwidth)
    near = np.abs(spectrum.frequency_hz - around_hz) <= within_hz
    if not near.any():
        return float(around_hz)
    return float(spectrum.frequency_hz[near][np.argmax(spectrum.power[near])])


def _excluded(stick_slip_hz: float, band: tuple[float, float], width_hz: float
              ) -> list[tuple[float, float]]:
    """Intervals around the harmonics of ``stick_slip_hz`` that overlap ``band``."""
    intervals = []
    for k in range(1, int(band[1] / stick_slip_hz) + 2):
        half = width_hz + HARMONIC_TOLERANCE * k * stick_slip_hz
        low, high = k * stick_slip_hz - half, k * stick_slip_hz + half
        if high >= band[0] and low <= band[1]:
            intervals.append((low, high))
    return intervals


def detect_line(signal: np.ndarray, rate_hz: float, stick_slip_hz: float, *,
                channel: str = "top_speed_rad_s", false_alarm: float = FALSE_ALARM,
                time_bandwidth: float = TIME_BANDWIDTH,
                band_periods: Sequence[float] = BAND_PERIODS,
                min_relative_amplitude: float = MIN_RELATIVE_AMPLITUDE) -> LineDetection:
    """Is there a periodic line in ``signal`` that is not a harmonic of the stick-slip?

    Parameters
    ----------
    signal
        The channel (e.g. the measured top speed), gap-free, at ``rate_hz``.
    rate_hz
        Sample rate [Hz].
    stick_slip_hz
        The stick-slip frequency f0 of the record (of its measured bit speed).
    channel
        The channel's name, for the report.
    false_alarm
        False-alarm rate per record (Bonferroni over the frequencies tested).
    time_bandwidth
        NW of the tapers.
    band_periods
        ``(shortest, longest)`` period tested, in stick-slip periods.
    min_relative_amplitude
        Amplitude floor, as a fraction of the signal's mean.

    Returns
    -------
    LineDetection
        The strongest line tested and whether it is found (module docstring).
    """
    from scipy.stats import f as f_distribution

    if not (0 < false_alarm < 1):
        raise ConfigError(f"false_alarm must be in (0, 1), got {false_alarm!r}")
    if not (math.isfinite(stick_slip_hz) and stick_slip_hz > 0):
        raise DataError(f"the stick-slip frequency must be positive, got {stick_slip_hz!r}")
    shortest, longest = (float(p) for p in band_periods)
    if not (0 < shortest < longest):
        raise ConfigError(f"band_periods must be (shortest, longest) > 0, got {band_periods!r}")
    values = _check_signal(signal, rate_hz)
    spectrum = harmonic_f_test(values, rate_hz, time_bandwidth=time_bandwidth)
    frequency = spectrum.frequency_hz
    width = spectrum.half_bandwidth_hz
    band = (stick_slip_hz / longest, stick_slip_hz / shortest)
    excluded = _excluded(stick_slip_hz, band, width)
    tested = (frequency >= max(band[0], 2.0 * width)) & (frequency <= band[1])
    for low, high in excluded:
        tested &= ~((frequency >= low) & (frequency <= high))
    n_tests = int(tested.sum())
    mean = float(np.mean(values))
    common = dict(channel=channel, n_tests=n_tests, false_alarm=false_alarm,
                  stick_slip_hz=float(stick_slip_hz), band_hz=band, excluded_hz=excluded,
                  time_bandwidth=time_bandwidth, n_tapers=spectrum.n_tapers,
                  half_bandwidth_hz=width, min_relative_amplitude=min_relative_amplitude)
    if n_tests == 0:
        return LineDetection(
            found=False, frequency_hz=math.nan, period_s=math.nan, amplitude=math.nan,
            relative_amplitude=math.nan, f_statistic=math.nan, f_threshold=math.nan,
            p_value=math.nan, p_value_corrected=math.nan,
            reason=(f"no frequency could be tested: the record ({values.size / rate_hz:.3g} s) "
                    f"resolves {width:.3g} Hz, too coarse next to the stick-slip frequency "
                    f"{stick_slip_hz:.3g} Hz; use a longer record"), **common)
    index = np.flatnonzero(tested)[np.argmax(spectrum.f_statistic[tested])]
    line_hz = float(frequency[index])
    statistic = float(spectrum.f_statistic[index])
    amplitude = float(spectrum.amplitude[index])
    relative = amplitude / abs(mean) if mean != 0 else math.inf
    p_value = spectrum.p_value(statistic)
    threshold = float(f_distribution.isf(false_alarm / n_tests, *spectrum.dof))
    significant = statistic >= threshold
    found = bool(significant and relative >= min_relative_amplitude)
    corrected = min(1.0, p_value * n_tests)
    if found:
        reason = (f"a line at {line_hz:.4g} Hz (period {1 / line_hz:.3g} s, "
                  f"{line_hz / stick_slip_hz:.3g} times the stick-slip frequency) of amplitude "
                  f"{relative:.1%} of the mean, F = {statistic:.4g} > {threshold:.3g} "
                  f"(corrected p = {corrected:.2g} over {n_tests} frequencies)")
    elif significant:
        reason = (f"the strongest line, at {line_hz:.4g} Hz, is significant (F = "
                  f"{statistic:.4g} > {threshold:.3g}) but only {relative:.2%} of the mean, "
                  f"below the {min_relative_amplitude:.0%} that could change the string's motion")
    else:
        reason = (f"no significant line: the largest F, {statistic:.3g} at {line_hz:.4g} Hz, is "
                  f"below {threshold:.3g} (false-alarm rate {false_alarm:.0%} over {n_tests} "
                  "frequencies)")
    logger.debug("line test of %s: %s", channel, reason)
    return LineDetection(
        found=found, frequency_hz=line_hz, period_s=1.0 / line_hz, amplitude=amplitude,
        relative_amplitude=relative, f_statistic=statistic, f_threshold=threshold,
        p_value=p_value, p_value_corrected=corrected, reason=reason, **common)
