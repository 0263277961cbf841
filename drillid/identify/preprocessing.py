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

Turning points (:func:`turning_point_mask`)
-------------------------------------------
Where the bit speed turns (its peak and its trough), the hysteresis switch ``tanh(beta2 a)``
flips, and the torque-acceleration loop has a gain of about 60 there (``T0 beta1 beta2 / J``):
the bit *dwells* at an acceleration within the switch width (``1 / beta2``, 0.1 rad/s^2 at the
paper's 10.6) for a few tenths of a second while the string's torque carries the bit torque
across the band between the branches. During the dwell the torque is set by the string, as in
stick, and the acceleration is below what a 50-Hz record with speed noise can tell from zero;
a smoothed derivative also smears the dwell's sharp edges into its neighbours. Fitted there, the
law's switch follows the estimate's errors, comes out softer than the truth, and the misfit
(hundreds of N m, more than eta) is read as eta by the PSD fit
(``tests/identify/test_independent_twins.py`` on records of an independent generator).

So the turning points are left out, as stick phases are: every sample whose estimated
acceleration is within the switch width (from a quick fit) plus :data:`SIGMAS` times the
estimate's noise (the speed noise through the derivative kernel), widened on each side by the
half-width holding :data:`KERNEL_SHARE` of the derivative kernel's weight (the samples whose
estimate the dwell's edges reach). Whether a record needs it is measured, not assumed
(:func:`switch_resolved`): the quick fit is repeated without the turning points, and when it
leaves at the turning points at least :data:`MISFIT_RATIO` times the mean squared residual it
leaves on its own samples, the record does not resolve the switch (eta and the sensor noise
do not care where the speed turns) and the turning points stay out; otherwise nothing is left
out (the lab rig's soft switch, ``beta2``
of 0.02-0.09 against accelerations of about 100 rad/s^2, is resolved). The smoothing window is
then chosen on the samples that no candidate window leaves out, so no window wins by softening
the switch where the others do not look.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy.ndimage import maximum_filter1d

from drillid.data.load import Measurements
from drillid.data.prepared import PreparedData, prepare_data, with_smoothing
from drillid.data.preprocess import dominant_period, savgol_window, white_noise_std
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
#: Turning points: the switch counts as resolved by the record (nothing is left out) unless the
#: law fitted without them leaves this many times the mean squared residual there as on the
#: samples it was fitted to.
MISFIT_RATIO = 2.0
#: A candidate window whose turning points would leave out more than this fraction of the usable
#: samples is too short for the record's noise and is not a candidate.
MIN_KEPT_FRACTION = 0.5
#: Samples with |a| below the switch width plus this many noise levels are turning points,
SIGMAS = 3.0
#: ... widened by the half-width holding this share of the derivative kernel's weight.
KERNEL_SHARE = 0.5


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
    turning_points
        The samples left out where the hysteresis switch flips (:func:`turning_point_mask`).
    """

    mode: str
    window_s: float | None
    window_samples: int | None
    candidates: list[dict[str, float]] = field(default_factory=list)
    speed_noise_rad_s: float = math.nan
    period_s: float = math.nan
    turning_points: TurningPoints | None = None

    def describe(self) -> str:
        """One line for summaries and reports."""
        noise = (f", speed noise about {self.speed_noise_rad_s:.3g} rad/s"
                 if math.isfinite(self.speed_noise_rad_s) else "")
        if self.mode == "none":
            text = f"speed as given, acceleration by a short Savitzky-Golay derivative{noise}"
            if self.turning_points is not None and self.turning_points.n_masked:
                text += f"; {self.turning_points.describe()}"
            return text
        how = ("chosen by the fit from " + ", ".join(f"{c['window_s']:g}" for c in
                                                      self.candidates) + " s"
               if self.mode == "auto" else "given")
        text = (f"Savitzky-Golay (cubic) window {self.window_s:.3g} s ({self.window_samples} "
                f"samples) on speed and acceleration, {how}{noise}")
        if self.turning_points is not None and self.turning_points.n_masked:
            text += f"; {self.turning_points.describe()}"
        return text

    def to_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "window_s": self.window_s,
                "window_samples": self.window_samples, "candidates": list(self.candidates),
                "speed_noise_rad_s": self.speed_noise_rad_s, "period_s": self.period_s,
                "turning_points": (None if self.turning_points is None
                                   else self.turning_points.to_dict()),
                "description": self.describe()}


@dataclass
class TurningPoints:
    """The samples left out around the turning points of the bit speed (the module's notes).

    Attributes
    ----------
    width
        The law's narrowest acceleration switch [rad/s^2] (``1 / beta2`` of the hysteresis,
        from a quick fit; inf without one).
    noise
        Standard deviation of the acceleration estimate from the speed noise [rad/s^2].
    threshold
        ``|a| < threshold`` marks a sample whose side of the switch is uncertain:
        ``width + SIGMAS noise``.
    reach_samples
        The marked samples are widened by this many samples on each side: the half-width
        holding :data:`KERNEL_SHARE` of the derivative kernel's weight.
    resolved
        The record resolves the switch (:func:`switch_resolved`): nothing is left out.
    n_masked
        Usable samples left out.
    """

    width: float
    noise: float
    threshold: float
    reach_samples: int
    resolved: bool
    n_masked: int = 0

    def describe(self) -> str:
        return (f"{self.n_masked} samples left out at the turning points of the speed, where "
                f"the hysteresis switch flips and the torque follows the string (|a| < "
                f"{self.threshold:.3g} rad/s^2 and {self.reach_samples} samples either side)")

    def to_dict(self) -> dict[str, Any]:
        return {"width_rad_s2": self.width, "noise_rad_s2": self.noise,
                "threshold_rad_s2": self.threshold, "reach_samples": self.reach_samples,
                "resolved": self.resolved, "n_masked": self.n_masked}


def derivative_kernel(window_samples: int, sample_rate_hz: float) -> np.ndarray:
    """The cubic Savitzky-Golay first-derivative kernel of ``window_samples`` samples."""
    from scipy.signal import savgol_coeffs

    return savgol_coeffs(window_samples, 3, deriv=1, delta=1.0 / sample_rate_hz, use="dot")


def kernel_reach(kernel: np.ndarray, share: float | None = None) -> int:
    """Smallest half-width [samples] about the kernel's centre that holds ``share`` of its
    absolute weight (:data:`KERNEL_SHARE` by default)."""
    share = KERNEL_SHARE if share is None else share
    weight = np.abs(np.asarray(kernel, dtype=float))
    centre = weight.size // 2
    total = float(weight.sum())
    for half in range(centre + 1):
        if weight[centre - half:centre + half + 1].sum() >= share * total:
            return half
    return centre


def acceleration_switch_width(law: BitRockLaw, values: Mapping[str, float]) -> float:
    """The law's narrowest switch in the acceleration at ``values`` [rad/s^2] (inf for none),
    from the effects' own declarations (:meth:`drillid.model.effects.Effect.switch_widths`)."""
    from drillid.model.effects import LawInputs

    resolved = law.parameters.resolve(values)
    inputs = LawInputs(1.0, 0.0, 0.0, {c: 1.0 for c in law.channels})
    width = math.inf
    for effect in law.law_effects:
        declared = effect.switch_widths(inputs, effect.local(resolved)).get("acceleration")
        if declared is not None:
            width = min(width, abs(float(declared)))
    return width


def turning_point_mask(prepared: PreparedData, law: BitRockLaw, values: Mapping[str, float],
                       window_samples: int, speed_noise_rad_s: float
                       ) -> tuple[np.ndarray, TurningPoints]:
    """Samples a law with an acceleration switch may be fitted to, away from the turning points.

    ``window_samples`` is the derivative window that estimated ``prepared.acceleration``;
    ``values`` a fit of ``law`` (its switch width). Returns the mask (True = keep) and what
    was left out; everything is kept when the law has no acceleration switch or the record's
    own acceleration is used. Whether the switch needs it at all is the caller's test
    (:func:`switch_resolved`).
    """
    keep = np.ones(prepared.used.size, dtype=bool)
    width = acceleration_switch_width(law, values)
    kernel = derivative_kernel(window_samples, prepared.sample_rate_hz)
    noise = (float(speed_noise_rad_s) * float(np.sqrt(np.sum(kernel**2)))
             if math.isfinite(speed_noise_rad_s) else 0.0)
    reach = kernel_reach(kernel)
    if not math.isfinite(width) or prepared.acceleration_given:
        return keep, TurningPoints(width, noise, math.nan, reach, True)
    threshold = width + SIGMAS * noise
    near = np.abs(prepared.acceleration) < threshold
    # A turning point is where the speed turns while the bit slips. Where it sticks the
    # acceleration is zero because the bit stands still, and the stick margin already takes
    # care of it; counting it here would strip the fast start of every slip, where a static
    # friction peak shows.
    stick = np.asarray(prepared.stick, dtype=bool)
    if stick.any():
        around = reach + int(round(prepared.margin_s * prepared.sample_rate_hz)
                             if math.isfinite(prepared.margin_s) else 0)
        near &= ~(maximum_filter1d(stick.astype(np.uint8), 2 * around + 1) > 0)
    if reach > 0:
        near = maximum_filter1d(near.astype(np.uint8), 2 * reach + 1) > 0
    keep = ~near
    masked = int(np.sum(prepared.used & near))
    return keep, TurningPoints(width, noise, threshold, reach, False, masked)


def turning_point_misfit(prepared: PreparedData, law: BitRockLaw, values: Mapping[str, float],
                         keep: np.ndarray) -> float:
    """How much worse the law fits the turning points than the other usable samples: the mean
    squared residual of ``values`` on the usable samples ``keep`` leaves out, over that on the
    ones it keeps (NaN when either set is empty)."""
    used = prepared.used
    channels = dict(prepared.channels)
    model = law.evaluate(prepared.speed[used], prepared.acceleration[used], values,
                         prepared.time[used], {c: v[used] for c, v in channels.items()})
    residual = prepared.torque[used] - model
    kept = np.asarray(keep, dtype=bool)[used]
    if kept.all() or not kept.any():
        return math.nan
    return float(np.mean(residual[~kept] ** 2) / np.mean(residual[kept] ** 2))


def switch_resolved(misfit: float) -> bool:
    """Whether the record resolves the law's acceleration switch (module docstring): the law
    fitted *without* the turning points predicts them about as well as the samples it was
    fitted to (``misfit``, their mean squared residual over the others', is below
    :data:`MISFIT_RATIO`). Eta and the sensor noise do not care where the speed turns; a switch
    the record does not resolve does. (A fit that includes the turning points is no judge: it
    softens its switch until it fits them.)"""
    return not (math.isfinite(misfit) and misfit >= MISFIT_RATIO)


def with_turning_points(prepared: PreparedData, law: BitRockLaw, values: Mapping[str, float],
                        window_samples: int, speed_noise_rad_s: float
                        ) -> tuple[PreparedData, TurningPoints]:
    """``prepared`` with the turning points left out (:func:`turning_point_mask`)."""
    keep, points = turning_point_mask(prepared, law, values, window_samples, speed_noise_rad_s)
    if points.n_masked == 0:
        return prepared, points
    reasons = {**prepared.reasons, "turning_point": points.n_masked}
    return replace(prepared, used=prepared.used & keep, reasons=reasons), points


def speed_noise(speed: np.ndarray, used: np.ndarray) -> float:
    """White-noise level of the measured speed [rad/s] over the usable samples
    (:func:`drillid.data.preprocess.white_noise_std`, each usable run on its own)."""
    used = np.asarray(used, dtype=bool)
    runs = np.cumsum(np.concatenate([[0], np.diff(used.astype(np.int8)) != 0]))
    return white_noise_std(np.asarray(speed, dtype=float)[used], runs[used])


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
    mask_turning_points: bool = True,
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
    mask_turning_points
        Leave out the turning points a window cannot resolve (:func:`turning_point_mask`).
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
    positions = _decimated(common, samples)
    torque = raw.torque[positions]
    scale = float(np.sqrt(np.mean(torque**2)))
    # A first quick fit per window gives the law's switch width, which sets the turning
    # points that window cannot resolve; every window is then judged on the samples none of
    # them leaves out, so a window is not preferred for softening the switch (the samples
    # where it would gain are out of everyone's score).
    first: dict[float, tuple[float, dict[str, float] | None]] = {}
    masked: dict[float, tuple[PreparedData, TurningPoints | None]] = {}
    switch = math.isfinite(acceleration_switch_width(law, law.parameters.defaults()
                                                     | dict(fixed)))
    for window_s in windows:
        first[window_s] = _quick_fit(law, fixed, smoothed[window_s], positions, torque, scale)
        values = first[window_s][1]
        window = savgol_window(window_s, rate)
        masked[window_s] = (with_turning_points(smoothed[window_s], law, values, window, noise)
                            if mask_turning_points and switch and values is not None
                            else (smoothed[window_s], None))
    # A window so short that its noise puts most samples within the switch leaves too little
    # to judge (and to fit): it cannot be the choice, and it must not empty the common set.
    dropped = [w for w in windows if masked[w][1] is not None and not masked[w][1].resolved
               and masked[w][0].used.sum() < MIN_KEPT_FRACTION * smoothed[w].used.sum()]
    if len(dropped) == len(windows):
        dropped = dropped[:-1]  # the longest window, the least noisy, stays
    every_window = list(windows)
    windows = [w for w in windows if w not in dropped]
    judged = np.logical_and.reduce([masked[w][0].used for w in windows])
    resolved = True
    second: dict[float, tuple[float, dict[str, float] | None]] = {}
    if mask_turning_points and switch and int(judged.sum()) >= 50:
        judged_positions = _decimated(judged, samples)
        judged_torque = raw.torque[judged_positions]
        judged_scale = float(np.sqrt(np.mean(judged_torque**2)))
        for window_s in windows:
            second[window_s] = _quick_fit(law, fixed, masked[window_s][0], judged_positions,
                                          judged_torque, judged_scale)
        # Resolved when the law fitted without the turning points predicts them about as well
        # as the samples it was fitted to, in most windows.
        verdicts = [switch_resolved(turning_point_misfit(
                        smoothed[w], law, second[w][1], masked[w][0].used | ~smoothed[w].used))
                    for w in windows if second[w][1] is not None]
        resolved = bool(verdicts) and sum(verdicts) > len(verdicts) / 2
    if resolved:
        # The record resolves the switch: nothing is left out, every window is judged on the
        # samples all keep (their first fits).
        windows = every_window
        masked = {w: (smoothed[w], None if masked[w][1] is None
                      else replace(masked[w][1], resolved=True, n_masked=0)) for w in windows}
        scores = {w: first[w][0] for w in windows}
    else:
        scores = {w: second[w][0] for w in windows}
    table = []
    for window_s in windows:
        points = masked[window_s][1]
        table.append({"window_s": float(window_s),
                      "window_samples": savgol_window(window_s, rate),
                      "rmse_Nm": scores[window_s],
                      "turning_points_masked": 0 if points is None else points.n_masked})
    if dropped and not resolved:
        logger.info("speed smoothing: window(s) %s s left out: their noise puts more than half "
                    "of the samples within the switch", ", ".join(f"{w:g}" for w in dropped))
    scored = [row for row in table if math.isfinite(row["rmse_Nm"])]
    if not scored:
        raise FitError("no candidate speed smoothing gave a converged fit; give one with "
                       "--smoothing SECONDS or check the record's units")
    best = min(scored, key=lambda row: row["rmse_Nm"])
    logger.info("speed smoothing: window %.3g s (%d samples) chosen from %s", best["window_s"],
                best["window_samples"],
                ", ".join(f"{r['window_s']:g} s: {r['rmse_Nm']:.4g} N m" for r in table))
    prepared, points = masked[best["window_s"]]
    choice = Smoothing("auto", best["window_s"], int(best["window_samples"]), table, noise,
                       period, points)
    return choice, prepared


def _decimated(mask: np.ndarray, samples: int) -> np.ndarray:
    """An evenly decimated subset of about ``samples`` of the True positions of ``mask``."""
    count = int(np.sum(mask))
    stride = max(1, int(math.ceil(count / samples)))
    return np.flatnonzero(mask)[::stride]


def _quick_fit(law: BitRockLaw, fixed: Mapping[str, float], prepared: PreparedData,
               positions: np.ndarray, torque: np.ndarray, scale: float
               ) -> tuple[float, dict[str, float] | None]:
    """RMS residual [N m] and values of one quick fit of ``law`` at ``positions`` (NaN and None
    when it fails)."""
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
        return math.nan, None
    if not math.isfinite(solution.objective):
        return math.nan, None
    residual = problem.residual(solution.z) * scale
    return float(np.sqrt(np.mean(residual**2))), problem.values_of(solution.z)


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
    mask_turning_points: bool = True,
) -> tuple[PreparedData, Smoothing]:
    """The record prepared for a fit of ``law`` with ``smoothing`` resolved.

    ``smoothing``: ``"auto"`` (:func:`select_smoothing`), a window in seconds, or None (the
    speed as given, acceleration over ``acceleration_window_s``). ``raw``: the record already
    prepared without smoothing with the same options and ``law.channels`` (saves preparing it
    again for the choice). ``mask_turning_points`` leaves out the turning points of the speed
    that the acceleration estimate does not resolve (:func:`turning_point_mask`; the law's
    switch width from one quick fit).
    """
    kwargs = {"lowpass_hz": lowpass_hz, "margin_s": margin_s,
              "stick_threshold_rad_s": stick_threshold_rad_s, "mask": mask}
    if smoothing == "auto":
        choice, prepared = _select(data, law, fixed, raw=raw,
                                   mask_turning_points=mask_turning_points, **kwargs)
        return prepared, choice
    if raw is None:
        raw = prepare_data(data, law.channels, acceleration_window_s=acceleration_window_s,
                           **kwargs)
    noise = speed_noise(raw.speed, raw.used)
    period = dominant_period(raw.speed, raw.sample_rate_hz)
    if smoothing is None or smoothing == "none":
        prepared, points = _masked(raw, law, fixed, acceleration_window_s, noise,
                                   mask_turning_points)
        return prepared, Smoothing("none", None, None, speed_noise_rad_s=noise,
                                   period_s=period, turning_points=points)
    try:
        window_s = float(smoothing)
    except (TypeError, ValueError):
        raise ConfigError(f"smoothing must be 'auto', 'none' or a window in seconds, got "
                          f"{smoothing!r}") from None
    prepared, points = _masked(with_smoothing(raw, window_s), law, fixed, window_s, noise,
                               mask_turning_points)
    return prepared, Smoothing("given", window_s, savgol_window(window_s, raw.sample_rate_hz),
                               speed_noise_rad_s=noise, period_s=period, turning_points=points)


def _masked(prepared: PreparedData, law: BitRockLaw, fixed: Mapping[str, float],
            window_s: float, noise: float, enabled: bool
            ) -> tuple[PreparedData, TurningPoints | None]:
    """``prepared`` with its turning points left out when the record does not resolve the
    switch (two quick fits, :func:`switch_resolved`); unchanged when disabled, without a switch
    or when a fit fails."""
    if not enabled or not math.isfinite(acceleration_switch_width(law, law.parameters.defaults()
                                                                  | dict(fixed))):
        return prepared, None
    positions = _decimated(prepared.used, SELECTION_SAMPLES)
    if positions.size < 50:
        return prepared, None
    torque = prepared.torque[positions]
    scale = float(np.sqrt(np.mean(torque**2)))
    _, values = _quick_fit(law, fixed, prepared, positions, torque, scale)
    if values is None:
        return prepared, None
    window = savgol_window(window_s, prepared.sample_rate_hz)
    candidate, points = with_turning_points(prepared, law, values, window, noise)
    positions = _decimated(candidate.used, SELECTION_SAMPLES)
    if positions.size < 50:
        return prepared, replace(points, resolved=True, n_masked=0)
    torque = candidate.torque[positions]
    scale = float(np.sqrt(np.mean(torque**2)))
    _, without = _quick_fit(law, fixed, candidate, positions, torque, scale)
    if without is None or switch_resolved(turning_point_misfit(
            prepared, law, without, candidate.used | ~prepared.used)):
        return prepared, replace(points, resolved=True, n_masked=0)
    return candidate, points
