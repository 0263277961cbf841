"""Is a record adequate for a law fit? Checks that turn a hopeless fit into a clear message.

The law fitted is ``T = b0 (tanh(b1 w) + b2 w^b4 / (1 + b3 w^b5) (1 + beta1 tanh(beta2 a)))``
on slip samples. Ipopt returns *something* on any record, and on a record that cannot determine
the law's shape that something sits on the bounds and looks like a result. Three things make a
fit hopeless, and each is tested on the usable slip samples the fit would see:

1. **Constant speed.** The speed dependence ``w^b4 / (1 + b3 w^b5)`` needs a range of speeds;
   a record at one speed determines one torque value, not a curve.
2. **Torque that does not depend on speed.** A cross-validated binned regression measures how
   much of the torque variance the bit speed explains within each branch of the acceleration
   sign (the law's hysteresis switch ``tanh(beta2 a)``). Contiguous blocks of the record are
   held out in turn, so a fluctuation correlated in time (the paper's eta, a drift) cannot
   pass for a speed dependence: the block means carry it, and it does not predict another
   block. When speed explains essentially nothing the usual cause is a wrong column or unit.
3. **One cycle.** Slip phases are counted as speed excursions; one is not enough to separate
   the law from what happened to that one phase, and a handful makes the standard errors
   themselves uncertain (the HAC estimate needs many cycles). On 2-4 phases the torque test
   of point 2 decides nothing either way (see :data:`MIN_EXPLAINED`), so such records get a
   warning, not a refusal.

:func:`check_fit_data` raises :class:`~drillid.errors.DataError` for the hopeless cases and
returns the milder findings as warning strings; :func:`assess_fit_data` gives the measured
values behind them. Thresholds were calibrated on twins from
:func:`drillid.synth.law_record` (paper law, with and without stick, 60-600 s,
seeds 0-2) and on the real UFRJ lab-rig record; the measured values are quoted where each
threshold is defined.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from drillid.data.preprocess import white_noise_std
from drillid.errors import DataError

logger = logging.getLogger(__name__)

__all__ = ["FitDataAssessment", "assess_fit_data", "check_fit_data"]

#: Fewest samples the checks (and a fit of up to 8 parameters) can work with.
MIN_SAMPLES = 50
#: The 5-95 % speed span must exceed max(this, SPEED_SPAN_NOISE_MULTIPLE x speed noise).
#: Measured spans: twins 20-25 rad/s, lab rig 16.6 rad/s (4.3-19.4 rad/s on the authors'
#: 37-41 s window); a constant speed with 0.02 rad/s noise spans about 0.06 rad/s.
MIN_SPEED_SPAN_RAD_S = 0.5
SPEED_SPAN_NOISE_MULTIPLE = 10.0
#: Warn when the 95th speed percentile is less than this many times the 5th: the shape
#: parameters (b3, b4, b5) then rest on a narrow band. Measured ratios: twins 7-14, lab rig 8.8
#: (4.5 on the 37-41 s window).
NARROW_SPEED_RATIO = 3.0
#: Cross-validated fraction of the torque variance (within acceleration-sign branches) that
#: the bit speed must explain, tested from FEW_CYCLES slip phases on. Measured: good twins
#: 0.59-0.82 (60-600 s) and at least 0.45 on twins cut to 5-10 phases (160 cuts); lab rig
#: 0.70-0.92; torque = constant + white noise, paper-PSD noise or AR(1) noise over a 300 s
#: twin's speed (30 seeds): at most 0.009, and over 5-10 phase cuts 95 % below 0.08.
MIN_EXPLAINED = 0.05
#: Below this explained fraction the fit is attempted with a warning (weak speed dependence).
WEAK_EXPLAINED = 0.2
#: Speed quantile bins of the binned regression, and contiguous blocks of the cross-validation.
N_SPEED_BINS = 10
N_BLOCKS = 10
#: Block t-statistic of the explained variance below which the dependence is "not clear".
#: Measured: good twins 5.8-24 (60-600 s) and at least 2.6 on twins cut to 5-10 phases, lab
#: rig 7.7-10.4; the null cases at most 0.4.
MIN_T_STATISTIC = 2.0
#: Slip phases needed for a fit, and for standard errors that can be trusted.
MIN_CYCLES = 2
FEW_CYCLES = 5
#: A slip phase is a speed peak at least this fraction of the 5-95 % speed span above the
#: valleys on both sides. It counts every phase of the twins exactly (41-60 per 300 s; so do
#: 0.1 and 0.25, while 0.35 misses low phases) and twins cut to 1-10 phases as 1-10.
CYCLE_PROMINENCE = 0.15
#: A time gap longer than this many median sample intervals separates two slip phases (stick
#: phases and the margins around them are removed from the usable samples).
GAP_SAMPLES = 10.0


@dataclass(frozen=True)
class FitDataAssessment:
    """What the usable slip samples contain, as measured by :func:`assess_fit_data`.

    Attributes
    ----------
    n_samples
        Number of samples.
    duration_s
        Time from the first to the last sample.
    speed_range_rad_s
        5th and 95th percentiles of the bit speed.
    speed_noise_rad_s
        Robust estimate of the white speed noise (from sample-to-sample differences).
    n_slip_phases
        Slip phases counted as speed excursions (time gaps count as valleys).
    explained_fraction
        Cross-validated fraction of the torque variance within acceleration-sign branches that
        a binned function of the bit speed explains (beyond the stated sensor noise when
        ``torque_noise_Nm`` is given); NaN when not computed (the speed check failed first).
    t_statistic
        The explained variance divided by its standard error over the held-out blocks.
    residual_std_Nm
        Standard deviation of the torque about its branch means (held-out), for unit checks.
    """

    n_samples: int
    duration_s: float
    speed_range_rad_s: tuple[float, float]
    speed_noise_rad_s: float
    n_slip_phases: int
    explained_fraction: float = math.nan
    t_statistic: float = math.nan
    residual_std_Nm: float = math.nan

    @property
    def speed_span_rad_s(self) -> float:
        return self.speed_range_rad_s[1] - self.speed_range_rad_s[0]


# ---------------------------------------------------------------------------------- helpers
def _validated(speed, torque, time, acceleration) -> tuple[np.ndarray, ...]:
    arrays = {"speed": speed, "torque": torque, "time": time}
    if acceleration is not None:
        arrays["acceleration"] = acceleration
    out = {name: np.asarray(value, dtype=float) for name, value in arrays.items()}
    n = out["speed"].shape
    for name, value in out.items():
        if value.ndim != 1 or value.shape != n:
            raise DataError(
                f"check_fit_data: {name} has shape {value.shape}, speed has {n}; pass 1-D "
                "arrays of the same usable slip samples"
            )
        if not np.all(np.isfinite(value)):
            raise DataError(
                f"check_fit_data: {name} has {int((~np.isfinite(value)).sum())} non-finite "
                "value(s); pass only the usable slip samples (masked samples removed)"
            )
    if out["time"].size > 1 and np.any(np.diff(out["time"]) <= 0):
        raise DataError("check_fit_data: time must be strictly increasing over the samples")
    return out["speed"], out["torque"], out["time"], out.get("acceleration")


def _runs(time: np.ndarray) -> list[np.ndarray]:
    """Indices of the contiguous runs of samples (split where the time step jumps)."""
    if time.size < 2:
        return [np.arange(time.size)]
    steps = np.diff(time)
    cuts = np.flatnonzero(steps > GAP_SAMPLES * np.median(steps)) + 1
    return np.split(np.arange(time.size), cuts)


def _speed_noise(speed: np.ndarray, runs: list[np.ndarray]) -> float:
    # Within runs only: a jump across a stick phase is not noise.
    labels = np.concatenate([np.full(run.size, k) for k, run in enumerate(runs)])
    noise = white_noise_std(speed, labels)
    return 0.0 if not math.isfinite(noise) else noise


def _acceleration_sign(speed, time, runs, acceleration) -> np.ndarray:
    """Branch of the hysteresis switch: True where the bit accelerates."""
    if acceleration is not None:
        return acceleration > 0.0
    # Central differences within each run; the sign is all the checks need, and it is robust
    # to the derivative's noise (measured on the twins: the explained fractions with this
    # estimate and with the fit's Savitzky-Golay acceleration agree within 0.02).
    estimate = np.zeros_like(speed)
    for run in runs:
        if run.size > 1:
            estimate[run] = np.gradient(speed[run], time[run])
    return estimate > 0.0


def _count_slip_phases(speed: np.ndarray, runs: list[np.ndarray], span: float) -> int:
    """Speed peaks standing out by CYCLE_PROMINENCE x span from the valleys on both sides."""
    if span <= 0:
        return 0
    # A gap is a stick phase (or excluded data): put a virtual valley there, so each slip
    # phase between two stick phases is a peak even when its slowest samples were excluded.
    # The record's ends are not valleys: a phase cut by the start or the end of the record
    # is not counted (one full cycle plus a fragment is still one cycle).
    floor = float(np.min(speed))
    pieces: list[np.ndarray] = []
    for index, run in enumerate(runs):
        if index:
            pieces.append(np.array([floor]))
        pieces.append(speed[run])
    trace = np.concatenate(pieces)
    peaks, _ = find_peaks(trace, prominence=CYCLE_PROMINENCE * span)
    return int(peaks.size)


def _explained_by_speed(speed: np.ndarray, torque: np.ndarray, branch: np.ndarray,
                        noise_Nm: float | None) -> tuple[float, float, float]:
    """Cross-validated variance fraction a binned function of speed explains within branches.

    Each of N_BLOCKS contiguous blocks is held out in turn; on the rest, the torque is
    averaged per acceleration-sign branch (the baseline) and per (speed bin, branch) cell (the
    model). The fraction is ``1 - SSE_model / SSE_baseline`` over the held-out predictions.
    Holding out contiguous blocks is what makes it robust to autocorrelation: a slow
    fluctuation unrelated to speed moves a held-out block's mean, which both predictions miss
    equally. Returns (fraction, block t-statistic, held-out residual std of the baseline).
    """
    n = speed.size
    branch = branch.astype(int)
    sse_base = sse_model = 0.0
    gains = []
    for block in np.array_split(np.arange(n), N_BLOCKS):
        train = np.ones(n, dtype=bool)
        train[block] = False
        w_train, t_train, b_train = speed[train], torque[train], branch[train]
        interior = np.quantile(w_train, np.linspace(0.0, 1.0, N_SPEED_BINS + 1))[1:-1]
        cell_train = np.searchsorted(interior, w_train, side="right") * 2 + b_train
        cell_test = np.searchsorted(interior, speed[block], side="right") * 2 + branch[block]
        overall = float(np.mean(t_train))
        branch_mean = np.array([
            float(np.mean(t_train[b_train == b])) if np.any(b_train == b) else overall
            for b in (0, 1)
        ])
        counts = np.bincount(cell_train, minlength=2 * N_SPEED_BINS)
        sums = np.bincount(cell_train, weights=t_train, minlength=2 * N_SPEED_BINS)
        # A cell empty in training predicts its branch mean (no speed information there).
        fallback = branch_mean[np.arange(2 * N_SPEED_BINS) % 2]
        cell_mean = np.where(counts > 0, sums / np.maximum(counts, 1), fallback)
        held_out = torque[block]
        base = float(np.sum((held_out - branch_mean[branch[block]]) ** 2))
        model = float(np.sum((held_out - cell_mean[cell_test]) ** 2))
        sse_base += base
        sse_model += model
        gains.append((base - model) / block.size)
    residual_variance = sse_base / n
    if residual_variance <= 0:
        return 0.0, 0.0, 0.0
    explained = (sse_base - sse_model) / n
    denominator = residual_variance
    if noise_Nm is not None:
        # Of the variance beyond white sensor noise; floored so that a stated noise as large
        # as the scatter can raise the fraction at most fourfold, never divide by ~zero.
        denominator = max(residual_variance - noise_Nm**2, 0.25 * residual_variance)
    gains_array = np.asarray(gains)
    spread = float(np.std(gains_array, ddof=1))
    t_statistic = (float(np.mean(gains_array)) / (spread / math.sqrt(gains_array.size))
                   if spread > 0 else math.copysign(math.inf, float(np.mean(gains_array))))
    return explained / denominator, t_statistic, math.sqrt(residual_variance)


# ---------------------------------------------------------------------------------- API
def assess_fit_data(speed: np.ndarray, torque: np.ndarray, time: np.ndarray, *,
                    acceleration: np.ndarray | None = None,
                    torque_noise_Nm: float | None = None) -> FitDataAssessment:
    """Measure what the usable slip samples contain for a law fit (no verdict).

    Parameters are those of :func:`check_fit_data`. The explained fraction is computed only
    when the speed span passes the constant-speed check (binning a constant is meaningless).

    Raises
    ------
    DataError
        Malformed input: arrays of different lengths, non-finite values, time not strictly
        increasing, or fewer than ``MIN_SAMPLES`` samples.
    """
    speed, torque, time, acceleration = _validated(speed, torque, time, acceleration)
    if torque_noise_Nm is not None and not (math.isfinite(torque_noise_Nm)
                                            and torque_noise_Nm >= 0):
        raise DataError(f"torque_noise_Nm must be a finite value >= 0, got {torque_noise_Nm}")
    n = speed.size
    if n < MIN_SAMPLES:
        raise DataError(
            f"only {n} usable slip samples; a law fit needs at least {MIN_SAMPLES} (check the "
            "stick threshold and the masks, or use a longer record)"
        )
    runs = _runs(time)
    low, high = (float(v) for v in np.percentile(speed, [5.0, 95.0]))
    noise = _speed_noise(speed, runs)
    phases = _count_slip_phases(speed, runs, high - low)
    values = dict(n_samples=n, duration_s=float(time[-1] - time[0]),
                  speed_range_rad_s=(low, high), speed_noise_rad_s=noise, n_slip_phases=phases)
    if high - low < _min_span(noise):
        return FitDataAssessment(**values)
    branch = _acceleration_sign(speed, time, runs, acceleration)
    fraction, t_statistic, residual_std = _explained_by_speed(speed, torque, branch,
                                                              torque_noise_Nm)
    return FitDataAssessment(**values, explained_fraction=fraction, t_statistic=t_statistic,
                             residual_std_Nm=residual_std)


def _min_span(noise: float) -> float:
    return max(MIN_SPEED_SPAN_RAD_S, SPEED_SPAN_NOISE_MULTIPLE * noise)


def check_fit_data(speed: np.ndarray, torque: np.ndarray, time: np.ndarray, *,
                   acceleration: np.ndarray | None = None,
                   torque_noise_Nm: float | None = None,
                   refuse_speed_independent: bool = True) -> list[str]:
    """Refuse a law fit the data cannot support; return milder warnings.

    Call it on the *usable slip samples only* (speed above the stick threshold, outside the
    stick margins, not flagged), in time order, before fitting.

    Parameters
    ----------
    speed
        Bit speed w [rad/s] of the usable samples.
    torque
        Torque on bit T [N m] at the same samples.
    time
        Their times [s], strictly increasing; gaps (stick phases, excluded samples) are
        allowed and separate slip phases.
    acceleration
        Bit acceleration [rad/s^2] at the same samples, as the fit uses it; only its sign is
        used (the law's hysteresis branch). None: estimated by differences within each
        contiguous run of samples.
    torque_noise_Nm
        Standard deviation of the white torque sensor noise, when known: the explained
        fraction is then of the torque variance beyond that noise, and a noise larger than
        the torque's scatter is reported (a unit mix-up).
    refuse_speed_independent
        Refuse a torque that the speed does not explain (default). A law whose effects make
        the torque depend on other channels or on time (weight on bit, rock drift) can explain
        what speed alone does not, so its fit gets a warning instead.

    Returns
    -------
    list of str
        Warnings (empty when nothing is doubtful): 2-4 slip phases (standard errors
        uncertain), a narrow speed range, a weak or unclear speed dependence, a stated noise
        larger than the torque's scatter.

    Raises
    ------
    DataError
        In this order: malformed input or fewer than ``MIN_SAMPLES`` samples; a speed span
        (5-95 %) below ``max(MIN_SPEED_SPAN_RAD_S, SPEED_SPAN_NOISE_MULTIPLE x speed noise)``;
        fewer than ``MIN_CYCLES`` slip phases; from ``FEW_CYCLES`` phases on, a speed that
        explains less than ``MIN_EXPLAINED`` of the torque variance. Each message says what
        the record lacks and what to do.
    """
    found = assess_fit_data(speed, torque, time, acceleration=acceleration,
                            torque_noise_Nm=torque_noise_Nm)
    low, high = found.speed_range_rad_s
    logger.debug("fit data: %s", found)
    if found.speed_span_rad_s < _min_span(found.speed_noise_rad_s):
        raise DataError(
            f"the bit speed spans only {low:.2f}-{high:.2f} rad/s (5-95 % of the "
            f"{found.n_samples} usable slip samples; speed noise about "
            f"{found.speed_noise_rad_s:.2g} rad/s): the law's speed dependence cannot be "
            "fitted from one speed. It needs stick-slip cycles, or a record over a range of "
            "speeds (for instance a speed ramp); check the bit-speed column and its unit"
        )
    phases = found.n_slip_phases
    if phases < MIN_CYCLES:
        raise DataError(
            f"only {phases} slip phase{'' if phases == 1 else 's'} in the usable samples "
            f"({found.duration_s:.3g} s): the fit needs at least {MIN_CYCLES} (better >= "
            f"{FEW_CYCLES}) stick-slip cycles to tell the law from what happened in one; use "
            "a longer record (or a wider time window)"
        )
    # A cross-validated fraction can be slightly negative (worse than the branch means); the
    # message shows it as 0 %, which is what it means.
    percent = max(100.0 * found.explained_fraction, 0.0)
    beyond = " beyond the stated sensor noise" if torque_noise_Nm is not None else ""
    warnings: list[str] = []
    if phases < FEW_CYCLES:
        # On 2-4 phases the explained fraction decides nothing: on twins cut to 2 phases, good
        # records gave as little as -0.87 (median 0.4-0.6) and torque = eta-like noise up to
        # 0.69. So there is no refusal here, only the warning.
        warnings.append(
            f"only {phases} slip phases in the usable samples: the fit runs, but its standard "
            f"errors are themselves uncertain (they need >= {FEW_CYCLES} cycles), and whether "
            f"the torque depends on the speed cannot be checked on so few (speed explains "
            f"{percent:.0f} % of its variance); use a longer record if you can"
        )
    elif found.explained_fraction < MIN_EXPLAINED and not refuse_speed_independent:
        warnings.append(
            f"the bit speed alone explains only {percent:.1f} % of the torque variance"
            f"{beyond}; the fit relies on the law's other inputs (channels, time) to explain "
            "the rest"
        )
    elif found.explained_fraction < MIN_EXPLAINED:
        raise DataError(
            f"the torque on bit does not depend on the bit speed on this record: the speed "
            f"explains {percent:.1f} % of the torque variance{beyond} (cross-validated over "
            f"time blocks, within each acceleration sign; a fit needs at least "
            f"{100 * MIN_EXPLAINED:.0f} %), so the law's shape is undetermined. Check the "
            "units and the column mapping (--columns): is the torque column the torque on bit "
            "and the speed column the bit speed of the same record?"
        )
    elif found.explained_fraction < WEAK_EXPLAINED:
        warnings.append(
            f"the bit speed explains only {percent:.0f} % of the torque variance{beyond}: the "
            "shape parameters will be poorly determined; check the identifiability report"
        )
    elif found.t_statistic < MIN_T_STATISTIC:
        warnings.append(
            f"the speed dependence of the torque is not consistent over the record (block "
            f"t = {found.t_statistic:.2g}); the fitted shape may describe part of it only"
        )
    if low > 0 and high / low < NARROW_SPEED_RATIO:
        warnings.append(
            f"the bit speed covers only {low:.2f}-{high:.2f} rad/s (a factor "
            f"{high / low:.2g}): the shape parameters b3, b4, b5 rest on a narrow band and "
            "the law is an extrapolation outside it"
        )
    if torque_noise_Nm is not None and torque_noise_Nm > found.residual_std_Nm:
        warnings.append(
            f"the stated torque noise {torque_noise_Nm:.3g} N m exceeds the torque's own "
            f"scatter ({found.residual_std_Nm:.3g} N m about its branch means): check the "
            "units of the noise and of the torque column"
        )
    return warnings
