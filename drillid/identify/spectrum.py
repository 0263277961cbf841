"""The experimental fluctuation ``eta`` and its Welch PSD estimate (Eq. 14, Fig. 6).

``eta = T_measured / T_law - 1`` (:func:`eta_from_torque`) is the relative departure of the
measured bit torque from the deterministic law. :func:`welch_psd` estimates its one-sided PSD
and returns, with it, what a fit needs to judge the estimate's statistics
(:class:`WelchEstimate`): the equivalent degrees of freedom of each bin for the actual window
and overlap (Welch 1967), and the correlation of the power in neighbouring bins, cross-segment
terms included (Hann, 50 %: 0.458 and 0.039 for bins one and two apart). The fit of Eq. (15)
to the estimate is :class:`drillid.identify.psdfit.PSDFit`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from drillid.errors import DataError

__all__ = ["WelchEstimate", "eta_from_torque", "finite_series", "welch_psd"]

#: Fewest samples, and fewest Welch segments, for a usable PSD estimate.
_MIN_SAMPLES = 256
_MIN_SEGMENTS = 4


def finite_series(values: ArrayLike, label: str) -> NDArray[np.float64]:
    """``values`` as a 1-D float array, or :class:`~drillid.errors.DataError` naming ``label``.

    Raises
    ------
    DataError
        Values that are not numeric, not one-dimensional, or not finite (with the count and the
        first index).
    """
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DataError(f"{label} must be numeric") from error
    if array.ndim != 1:
        raise DataError(f"{label} must be one-dimensional, got shape {array.shape}")
    bad = ~np.isfinite(array)
    if np.any(bad):
        raise DataError(
            f"{label} has {int(bad.sum())} NaN/infinite value(s) (first at index "
            f"{int(np.argmax(bad))}); remove or interpolate them first"
        )
    return array


def eta_from_torque(
    torque_measured: ArrayLike,
    torque_law: ArrayLike,
    *,
    relative_threshold: float = 1e-3,
) -> NDArray[np.float64]:
    """Experimental fluctuation ``eta = T_measured / T_law - 1`` (Eq. 14).

    Parameters
    ----------
    torque_measured
        Measured bit torque, 1-D.
    torque_law
        Deterministic bit-rock law evaluated on the measured bit speed and acceleration, same
        shape and unit.
    relative_threshold
        ``|T_law|`` below ``relative_threshold * max|T_law|`` is treated as zero: the ratio
        would amplify measurement noise without bound there.

    Raises
    ------
    DataError
        Shapes differ, values are not finite, or ``T_law`` is (near) zero somewhere. The law
        vanishes in stick phases (bit speed 0); cut such phases out before calling.
    """
    measured = finite_series(torque_measured, "torque_measured")
    law = finite_series(torque_law, "torque_law")
    if measured.shape != law.shape:
        raise DataError(
            f"torque_measured has shape {measured.shape} but torque_law has {law.shape}; "
            "evaluate the law on the same samples"
        )
    if measured.size == 0:
        raise DataError("torque series are empty")
    scale = float(np.max(np.abs(law)))
    small = np.abs(law) <= relative_threshold * scale
    if scale == 0.0 or np.any(small):
        raise DataError(
            f"torque_law is near zero at {int(small.sum())} of {law.size} samples (first at "
            f"index {int(np.argmax(small))}, |T_law| <= {relative_threshold:g} * max|T_law|): "
            "eta = T/T_law - 1 is undefined there; remove stick phases (bit speed ~ 0) "
            "before computing eta"
        )
    return measured / law - 1.0


@dataclass(frozen=True)
class WelchEstimate:
    """A Welch PSD estimate with what is needed to judge its statistics.

    Unpacks as ``frequencies, psd = welch_psd(...)``.

    Attributes
    ----------
    frequencies
        Frequencies [Hz] from 0 to Nyquist.
    psd
        One-sided PSD [1/Hz] (``sum(psd) * df`` is the variance of the detrended series).
    segment_length
        Samples per segment.
    n_segments
        Number of (overlapping) segments averaged.
    dof
        Equivalent degrees of freedom ``nu`` of each bin (``nu psd / S ~ chi2(nu)``), from
        Welch's formula with the window overlap correlation.
    bin_correlation
        Correlation of the power in bins ``0, 1, 2, 3`` apart for a white input (window
        leakage); the fit uses it as an approximation of the correlation of
        log-PSD errors for its standard errors (twin experiments: within ~15 %).
    """

    frequencies: NDArray[np.float64]
    psd: NDArray[np.float64]
    segment_length: int
    n_segments: int
    dof: float
    bin_correlation: tuple[float, ...] = field(default=(1.0,))

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        yield self.frequencies
        yield self.psd


def _window_statistics(
    window: NDArray[np.float64], step: int, n_segments: int
) -> tuple[float, tuple[float, ...]]:
    """Equivalent dof of a Welch average and the power correlation of neighbouring bins."""
    length = window.size
    energy = float(np.sum(window**2))
    # Welch (1967): nu = 2K / (1 + 2 sum_j (1 - j/K) rho_j^2), rho_j the window overlap at
    # shift j*step.
    correction = 0.0
    for shift_index in range(1, n_segments):
        shift = shift_index * step
        if shift >= length:
            break
        rho = float(np.sum(window[: length - shift] * window[shift:])) / energy
        correction += (1.0 - shift_index / n_segments) * rho**2
    dof = 2.0 * n_segments / (1.0 + 2.0 * correction)
    # Power correlation of the averaged estimate at bins m apart, white Gaussian input:
    # cov(P_k, P_k+m) sums |sum_n w_n w_n+s e^{2 pi i m n / L}|^2 over all pairs of segments
    # (shift s between them, weight 1 - |j|/K), not only over each segment with itself: with
    # overlap, neighbouring segments correlate neighbouring bins too (Hann, 50 %: 0.458 for
    # m = 1 instead of the single-segment 4/9).
    n = np.arange(length)

    def power_covariance(m: int) -> float:
        phase = np.exp(2j * np.pi * m * n / length)
        total = float(abs(np.sum(window**2 * phase)) ** 2)
        for shift_index in range(1, n_segments):
            shift = shift_index * step
            if shift >= length:
                break
            head = slice(0, length - shift)
            overlap_sum = np.sum(window[head] * window[shift:] * phase[head])
            total += 2.0 * (1.0 - shift_index / n_segments) * float(abs(overlap_sum) ** 2)
        return total

    variance = power_covariance(0)
    correlation = tuple(power_covariance(m) / variance for m in range(4))
    return dof, correlation


def welch_psd(
    eta: ArrayLike,
    sample_rate_hz: float,
    *,
    segment_seconds: float | None = None,
    overlap: float = 0.5,
    window: str = "hann",
    detrend: str = "constant",
) -> WelchEstimate:
    """One-sided Welch PSD [1/Hz] of ``eta`` (scipy.signal.welch, ``scaling="density"``).

    Parameters
    ----------
    eta
        Uniformly sampled series, 1-D.
    sample_rate_hz
        Sampling rate [Hz].
    segment_seconds
        Segment length [s]. Default: the largest power-of-two number of samples not exceeding
        ``N / 8``. That leaves about 15 half-overlapping segments (log-PSD scatter ~0.25 per
        bin), while the frequency step ``fs / nperseg`` stays fine enough to put tens of bins
        below a break frequency of a few tenths of a Hz in a record of an hour or so.
    overlap
        Fraction of segment overlap, in ``[0, 1)``.
    window, detrend
        Passed to :func:`scipy.signal.welch`.
    """
    series = finite_series(eta, "eta")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise DataError(f"sample_rate_hz must be finite and positive, got {sample_rate_hz}")
    if not 0.0 <= overlap < 1.0:
        raise DataError(f"overlap must lie in [0, 1), got {overlap}")
    if series.size < _MIN_SAMPLES:
        raise DataError(
            f"eta has {series.size} samples; a PSD estimate needs at least {_MIN_SAMPLES} "
            "(record a longer series)"
        )
    if segment_seconds is None:
        segment_length = 2 ** int(math.floor(math.log2(series.size / 8)))
    else:
        segment_length = int(round(segment_seconds * sample_rate_hz))
    step = segment_length - int(round(overlap * segment_length))
    if segment_length < 16 or step < 1:
        raise DataError(f"segment of {segment_length} samples is too short; lengthen it")
    n_segments = 1 + (series.size - segment_length) // step if series.size >= segment_length else 0
    if n_segments < _MIN_SEGMENTS:
        raise DataError(
            f"eta has {series.size} samples: only {n_segments} segment(s) of {segment_length}; "
            f"need >= {_MIN_SEGMENTS} for a usable Welch average (shorten segment_seconds or "
            "use a longer record)"
        )
    frequencies, psd = scipy.signal.welch(
        series,
        fs=sample_rate_hz,
        window=window,
        nperseg=segment_length,
        noverlap=segment_length - step,
        detrend=detrend,
        scaling="density",
        return_onesided=True,
    )
    window_values = scipy.signal.get_window(window, segment_length)
    dof, correlation = _window_statistics(window_values, step, n_segments)
    return WelchEstimate(frequencies, psd, segment_length, n_segments, dof, correlation)
