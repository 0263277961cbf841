"""Speed smoothing and the acceleration estimate, chosen from the record by the law fit itself.

Why it matters
--------------
The hysteresis term switches with the sign of the bit acceleration, sharply (the paper's
``beta2 = 10.6`` s^2/rad). On unsmoothed 50 Hz speed a short derivative window (0.1 s) makes
the estimated acceleration flip sign near every turning point, the fitted switch follows the
noise, and the law comes out biased (measured: 1.8 % off the true torque curve at 0.03 rad/s of
speed noise, 4 % at 0.1 rad/s; a 0.4-1.5 s window brings it to 0.2-0.5 %). Too long a window
flattens the cycle's peaks and biases the curve the other way. The right window depends on the
noise, the sample rate and the stick-slip period, which a user cannot be expected to know.

How it is chosen (:func:`select_smoothing`)
-------------------------------------------
One Savitzky-Golay filter (cubic) smooths the speed and gives its derivative. For each
candidate window the law is fitted (one Gauss-Newton Ipopt solve on an evenly decimated subset
of the slip samples) and scored by its RMS torque residual against the *unsmoothed* measured
torque, on one common set of samples (the slip mask of the longest window, so that every
candidate is judged on the same samples). The window with the smallest residual wins. Every
candidate fits the same law with the same number of parameters, so the in-sample residual
compares like with like (the optimism of an in-sample error, ``2 p sigma^2 / n``, is the same for
all). Candidates are :data:`CANDIDATE_WINDOWS_S` plus the shortest usable window, up to the
longest whose cutoff keeps :data:`HARMONICS_KEPT` harmonics of the record's dominant speed
period (:func:`longest_window`: a lab rig cycles in about a second, a field string in about
nine). The choice, every candidate's score and the estimated
speed noise are reported (``LawFit.smoothing_``, the calibration summary and report); a
window given by the user (``smoothing=0.4``) or ``smoothing=None`` (the speed as given, the
acceleration over ``acceleration_window_s``) overrides it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.load import Measurements
from drillid.data.prepared import PreparedData, prepare_data, with_smoothing
from drillid.data.preprocess import savgol_window, white_noise_std
from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.problem import LawProblem, LawSamples
from drillid.identify.start import starting_values
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = [
    "CANDIDATE_WINDOWS_S",
    "HARMONICS_KEPT",
    "Smoothing",
    "dominant_period",
    "longest_window",
    "prepare_smoothed",
    "select_smoothing",
    "speed_noise",
]

#: Candidate Savitzky-Golay windows [s].
CANDIDATE_WINDOWS_S = (0.1, 0.2, 0.3, 0.45, 0.65, 1.0, 1.5)
#: Harmonics of the dominant speed period a candidate window must pass: the cycle's sharp
#: features (the stick onset, the fast start of slip) live in its harmonics, and a longer
#: window flattens them (measured on field twins: 0.5 % off the true curve at 1.5 s against
#: 0.3 % at 0.3-1 s).
HARMONICS_KEPT = 10
#: Slip samples each candidate is fitted on (an evenly decimated subset).
SELECTION_SAMPLES = 3000


@dataclass
class Smoothing:
    """The preprocessing of a fit: how the speed was smoothed and differentiated.

    Attributes
    ----------
    mode
        ``"auto"`` (chosen by :func:`select_smoothing`), ``"given"`` (a window from the user)
        or ``"none"`` (speed as given, acceleration over ``acceleration_window_s``).
    window_s, window_samples
        The Savitzky-Golay window (None for ``"none"``).
    candidates
        ``[{"window_s", "window_samples", "rmse_Nm"}]`` for ``"auto"``.
    speed_noise_rad_s
        Estimated white noise of the measured speed (:func:`speed_noise`).
    period_s
        Dominant speed period (:func:`dominant_period`).
    """

    mode: str
    window_s: float | None
    window_samples: int | None
    candidates: list[dict[str, float]] = field(default_factory=list)
    speed_noise_rad_s: float = math.nan
    period_s: float = math.nan

    def describe(self) -> str:
        """One line for summaries and reports."""
        noise = (f", speed noise about {self.speed_noise_rad_s:.3g} rad/s"
                 if math.isfinite(self.speed_noise_rad_s) else "")
        if self.mode == "none":
            return f"speed as given, acceleration by a short Savitzky-Golay derivative{noise}"
        how = ("chosen by the fit from " + ", ".join(f"{c['window_s']:g}" for c in
                                                      self.candidates) + " s"
               if self.mode == "auto" else "given")
        return (f"Savitzky-Golay (cubic) window {self.window_s:.3g} s ({self.window_samples} "
                f"samples) on speed and acceleration, {how}{noise}")

    def to_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "window_s": self.window_s,
                "window_samples": self.window_samples, "candidates": list(self.candidates),
                "speed_noise_rad_s": self.speed_noise_rad_s, "period_s": self.period_s,
                "description": self.describe()}


def speed_noise(speed: np.ndarray, used: np.ndarray) -> float:
    """White-noise level of the measured speed [rad/s] over the usable samples
    (:func:`drillid.data.preprocess.white_noise_std`, each usable run on its own)."""
    used = np.asarray(used, dtype=bool)
    runs = np.cumsum(np.concatenate([[0], np.diff(used.astype(np.int8)) != 0]))
    return white_noise_std(np.asarray(speed, dtype=float)[used], runs[used])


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


def longest_window(period: float, sample_rate_hz: float, polyorder: int = 3) -> float:
    """Longest Savitzky-Golay window [s] whose cutoff keeps :data:`HARMONICS_KEPT` harmonics.

    The -3 dB frequency of a Savitzky-Golay smoother of degree ``p`` over ``N`` samples is
    about ``(p + 1) / (3.2 N - 4.6)`` cycles per sample (Schafer, "What is a Savitzky-Golay
    filter?", IEEE Signal Processing Magazine 28, 2011); asking it to stay above
    ``HARMONICS_KEPT / period`` bounds ``N``.
    """
    if not (math.isfinite(period) and period > 0):
        return math.inf
    samples = ((polyorder + 1) * sample_rate_hz * period / HARMONICS_KEPT + 4.6) / 3.2
    return samples / sample_rate_hz


def _candidate_windows(rate: float, period: float,
                       candidates: Sequence[float] | None) -> list[float]:
    shortest = 5.0 / rate
    limit = min(longest_window(period, rate), max(candidates or CANDIDATE_WINDOWS_S))
    if candidates is None and limit < CANDIDATE_WINDOWS_S[2]:
        # A fast rig (a lab record cycles in well under a second): the field windows are too
        # long, so the candidates are spread evenly in log between the shortest and longest.
        candidates = np.geomspace(shortest, max(limit, shortest), 6).tolist()
    windows = sorted({shortest, *[float(c) for c in (candidates or CANDIDATE_WINDOWS_S)]})
    kept, lengths = [], set()
    for window in windows:
        length = savgol_window(window, rate)
        # Windows that round to the same length are the same filter.
        if window >= shortest * (1 - 1e-9) and window <= limit and length not in lengths:
            kept.append(window)
            lengths.add(length)
    return kept or [shortest]


def select_smoothing(data: Measurements | pd.DataFrame, law: BitRockLaw,
                     fixed: Mapping[str, float], **options: Any) -> Smoothing:
    """Choose the speed smoothing window by the fit of ``law`` (module docstring).

    ``options`` are the keyword options of :func:`_select` (``lowpass_hz``, ``margin_s``,
    ``stick_threshold_rad_s``, ``mask``, ``candidates``, ``samples``, ``raw``).
    """
    return _select(data, law, fixed, **options)[0]


def _select(
    data: Measurements | pd.DataFrame,
    law: BitRockLaw,
    fixed: Mapping[str, float],
    *,
    lowpass_hz: float | None = None,
    margin_s: float | None = None,
    stick_threshold_rad_s: float | None = None,
    mask: np.ndarray | None = None,
    candidates: Sequence[float] | None = None,
    samples: int = SELECTION_SAMPLES,
    raw: PreparedData | None = None,
) -> tuple[Smoothing, PreparedData]:
    """The choice of :func:`select_smoothing` and the record prepared with it.

    Parameters
    ----------
    data
        The record.
    law
        The law to be fitted (its channels are prepared too).
    fixed
        Parameters held fixed (:func:`drillid.identify.policy.held_fixed`).
    lowpass_hz, margin_s, stick_threshold_rad_s, mask
        As in :func:`drillid.data.prepared.prepare_data`.
    candidates
        Candidate windows [s]; None for :data:`CANDIDATE_WINDOWS_S`.
    samples
        Size of the decimated subset each candidate is fitted on.
    """
    common_kwargs = {"lowpass_hz": lowpass_hz, "stick_threshold_rad_s": stick_threshold_rad_s,
                     "mask": mask}
    if raw is None:
        raw = prepare_data(data, law.channels, margin_s=margin_s, **common_kwargs)
    rate = raw.sample_rate_hz
    noise = speed_noise(raw.speed, raw.used)
    period = dominant_period(raw.speed, rate)
    windows = _candidate_windows(rate, period, candidates)
    # Each candidate is the raw preparation with the speed and acceleration re-smoothed (the
    # stick phases, the margin and the masks do not depend on the window), so the record is
    # prepared once.
    smoothed = {window_s: with_smoothing(raw, window_s) for window_s in windows}
    common = np.logical_and.reduce([candidate.used for candidate in smoothed.values()])
    n_common = int(common.sum())
    if n_common < 50:
        raise DataError(
            f"only {n_common} slip samples remain away from stick for choosing the speed "
            "smoothing; use a longer record, or give the smoothing (--smoothing SECONDS)"
        )
    stride = max(1, int(math.ceil(n_common / samples)))
    positions = np.flatnonzero(common)[::stride]
    torque = raw.torque[positions]
    scale = float(np.sqrt(np.mean(torque**2)))
    table = []
    for window_s in windows:
        rmse = _candidate_rmse(law, fixed, smoothed[window_s], positions, torque, scale)
        table.append({"window_s": float(window_s),
                      "window_samples": savgol_window(window_s, rate), "rmse_Nm": rmse})
    scored = [row for row in table if math.isfinite(row["rmse_Nm"])]
    if not scored:
        raise FitError("no candidate speed smoothing gave a converged fit; give one with "
                       "--smoothing SECONDS or check the record's units")
    best = min(scored, key=lambda row: row["rmse_Nm"])
    logger.info("speed smoothing: window %.3g s (%d samples) chosen from %s", best["window_s"],
                best["window_samples"],
                ", ".join(f"{r['window_s']:g} s: {r['rmse_Nm']:.4g} N m" for r in table))
    choice = Smoothing("auto", best["window_s"], int(best["window_samples"]), table, noise,
                       period)
    return choice, smoothed[best["window_s"]]


def _candidate_rmse(law: BitRockLaw, fixed: Mapping[str, float], prepared: PreparedData,
                    positions: np.ndarray, torque: np.ndarray, scale: float) -> float:
    """RMS residual [N m] of one quick fit of ``law`` on ``prepared`` at ``positions``."""
    channels = {c: prepared.channels[c][positions] for c in law.channels}
    samples = LawSamples(prepared.speed[positions], prepared.acceleration[positions],
                         prepared.time[positions], torque, channels)
    start = starting_values(law, prepared, fixed)
    try:
        problem = LawProblem(law, samples, fixed, scale_values=start, scaling="guarded",
                             torque_scale=scale, hessian="gauss_newton", name="smoothing_fit",
                             ipopt_options={"max_iter": 200, "tol": 1e-8, "mu_init": 1e-6})
        solution = problem.solve(problem.z_of(start))
    except (DataError, FitError, ConfigError, RuntimeError) as error:
        logger.info("smoothing candidate could not be fitted: %s", error)
        return math.nan
    if not math.isfinite(solution.objective):
        return math.nan
    residual = problem.residual(solution.z) * scale
    return float(np.sqrt(np.mean(residual**2)))


def prepare_smoothed(
    data: Measurements | pd.DataFrame,
    law: BitRockLaw,
    fixed: Mapping[str, float],
    smoothing: str | float | None = "auto",
    *,
    lowpass_hz: float | None = None,
    acceleration_window_s: float = 0.1,
    margin_s: float | None = None,
    stick_threshold_rad_s: float | None = None,
    mask: np.ndarray | None = None,
    raw: PreparedData | None = None,
) -> tuple[PreparedData, Smoothing]:
    """The record prepared for a fit of ``law`` with ``smoothing`` resolved.

    ``smoothing``: ``"auto"`` (:func:`select_smoothing`), a window in seconds, or None (the
    speed as given, acceleration over ``acceleration_window_s``). ``raw``: the record already
    prepared without smoothing with the same options and ``law.channels`` (saves preparing it
    again for the choice).
    """
    kwargs = {"lowpass_hz": lowpass_hz, "margin_s": margin_s,
              "stick_threshold_rad_s": stick_threshold_rad_s, "mask": mask}
    if smoothing == "auto":
        choice, prepared = _select(data, law, fixed, raw=raw, **kwargs)
        return prepared, choice
    if raw is None:
        raw = prepare_data(data, law.channels, acceleration_window_s=acceleration_window_s,
                           **kwargs)
    noise = speed_noise(raw.speed, raw.used)
    period = dominant_period(raw.speed, raw.sample_rate_hz)
    if smoothing is None or smoothing == "none":
        return raw, Smoothing("none", None, None, speed_noise_rad_s=noise, period_s=period)
    try:
        window_s = float(smoothing)
    except (TypeError, ValueError):
        raise ConfigError(f"smoothing must be 'auto', 'none' or a window in seconds, got "
                          f"{smoothing!r}") from None
    prepared = with_smoothing(raw, window_s)
    return prepared, Smoothing("given", window_s, savgol_window(window_s, raw.sample_rate_hz),
                               speed_noise_rad_s=noise, period_s=period)
