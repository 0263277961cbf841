"""Compare a calibrated model with measurements, at the law level and at the dynamic level.

Law level (:func:`compare_law`)
    The model's torque on bit at every measured sample, from the measured speed and the
    estimated acceleration (plus the channels the law's effects need). The errors are computed
    on the samples a law may be judged on (slip, away from stick, unflagged: the ``used``
    column); in stick the torque is set by the string, not by the law. Metrics: RMSE,
    normalised RMSE (RMSE divided by the RMS measured torque over the same samples) and a
    cross-validated RMSE (the model's *structure* refitted on contiguous time blocks and
    scored on the held-out block, see :mod:`drillid.diagnose.crossval`).

Dynamic level (:func:`dynamic_comparison`)
    A simulation of the calibrated string driven by the measured top speed when the record has
    one (the ``top_drive`` effect) or by its mean otherwise, compared with the measured bit speed
    through cycle statistics (period, stick and slip durations, gamma, peak speed, and the
    torque on bit as the bit approaches stick and at the top of a slip:
    :class:`drillid.data.cycles.CycleTargets` on the record,
    :func:`drillid.data.cycles.trace_statistics` on the simulation) and the bit speed spectra.
    The simulation is deterministic (no eta): cycle statistics are averages over the record,
    which eta changes little at the paper's amplitude. Whether the measured drive
    matters is scored by the diagnosis (:mod:`drillid.diagnose.dynamic`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from drillid.channels import derivable
from drillid.data.checks import fill_gaps
from drillid.data.load import Measurements
from drillid.data.prepared import PreparedData
from drillid.diagnose.crossval import DEFAULT_FOLDS, MIN_GAP_S, block_folds, cross_validate
from drillid.diagnose.dynamic import string_level_statistics
from drillid.diagnose.fitting import WeightedLawProblem
from drillid.errors import ConfigError, DataError
from drillid.identify.policy import held_from_values
from drillid.identify.preprocessing import prepare_smoothed
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["LawComparison", "compare_law", "dynamic_comparison"]


@dataclass
class LawComparison:
    """Law-level comparison of one model with one record.

    Attributes
    ----------
    predictions
        One row per sample: ``time_s``, ``bit_speed_rad_s``, ``bit_acceleration_rad_s2``,
        ``torque_on_bit_Nm`` (measured), ``torque_model_Nm``, ``residual_Nm``, ``phase``
        (``stick``/``slip``), ``used`` (bool), plus the law's channels.
    metrics
        ``rmse_Nm``, ``nrmse``, ``cv_rmse_Nm``, ``cv_fold_rmse_Nm``, ``n_used``,
        ``mean_torque_Nm``, ``rms_torque_Nm``.
    law, values
        The model compared.
    prepared
        The record as the law sees it.
    """

    predictions: pd.DataFrame
    metrics: dict[str, Any]
    law: BitRockLaw
    values: dict[str, float]
    prepared: PreparedData = field(repr=False)


def compare_law(
    data: Measurements | pd.DataFrame,
    law: BitRockLaw,
    values: Mapping[str, float],
    *,
    cross_validation: bool = True,
    n_folds: int = DEFAULT_FOLDS,
    gap_s: float = MIN_GAP_S,
    lowpass_hz: float | None = None,
    acceleration_window_s: float = 0.1,
    margin_s: float | None = None,
    stick_threshold_rad_s: float | None = None,
    fit_rate_hz: float | None = 25.0,
    smoothing: str | float | None = "auto",
) -> LawComparison:
    """The model's torque at every measured sample, its errors and its cross-validated error.

    Parameters
    ----------
    data
        The record.
    law, values
        The model (e.g. ``ModelParameters.law`` and ``.values``).
    cross_validation
        Also refit the law's structure on ``n_folds`` contiguous blocks (with ``gap_s``) and
        report the held-out RMSE. Data-derived constants of effects keep their values from
        ``values``.
    lowpass_hz, acceleration_window_s, margin_s, stick_threshold_rad_s
        Data preparation (:func:`drillid.data.prepared.prepare_data`).
    fit_rate_hz
        Thinning of the samples used by the cross-validation fits (see
        :class:`drillid.diagnose.candidates.Diagnosis`); the predictions cover every sample.
    smoothing
        Speed smoothing and acceleration estimate (:mod:`drillid.identify.preprocessing`):
        ``"auto"`` chooses it with this law's structure, as the calibration does.
    """
    given = (data.frame if isinstance(data, Measurements) else data).columns
    missing = [c for c in law.channels if c not in given and not derivable(c, given)]
    if missing:
        raise DataError(
            f"the model {law.label} needs column(s) {', '.join(missing)}, which the data lacks; "
            "map them with --columns or use a model without those effects"
        )
    values = law.parameters.resolve(values)
    # The model's own constants (b1, the effects' data constants) are held while the smoothing
    # is chosen, as in every fit.
    held = held_from_values(law, values)
    prepared, smoothing_choice = prepare_smoothed(
        data, law, held, smoothing, lowpass_hz=lowpass_hz,
        acceleration_window_s=acceleration_window_s, margin_s=margin_s,
        stick_threshold_rad_s=stick_threshold_rad_s)
    model = law.evaluate(prepared.speed, prepared.acceleration, values, prepared.time,
                         prepared.channels)
    residual = prepared.torque - model
    used = prepared.used
    if used.sum() < 10:
        raise DataError(f"only {int(used.sum())} usable slip samples: nothing to compare")
    predictions = pd.DataFrame({
        "time_s": prepared.time,
        "bit_speed_rad_s": prepared.speed,
        "bit_acceleration_rad_s2": prepared.acceleration,
        "torque_on_bit_Nm": prepared.torque,
        "torque_model_Nm": model,
        "residual_Nm": residual,
        "phase": np.where(prepared.stick, "stick", "slip"),
        "used": used,
        **prepared.channels,
    })
    rms_torque = float(np.sqrt(np.mean(prepared.torque[used] ** 2)))
    rmse = float(np.sqrt(np.mean(residual[used] ** 2)))
    metrics: dict[str, Any] = {
        "rmse_Nm": rmse,
        "nrmse": rmse / rms_torque,
        "mean_torque_Nm": float(np.mean(prepared.torque[used])),
        "rms_torque_Nm": rms_torque,
        "n_used": int(used.sum()),
        "n_samples": int(used.size),
        "cv_rmse_Nm": math.nan,
        "cv_fold_rmse_Nm": [],
        "preprocessing": smoothing_choice.to_dict(),
    }
    if cross_validation:
        metrics.update(_cross_validated(prepared, law, values, n_folds, gap_s, fit_rate_hz))
    return LawComparison(predictions, metrics, law, dict(values), prepared)


def _cross_validated(prepared: PreparedData, law: BitRockLaw, values: Mapping[str, float],
                     n_folds: int, gap_s: float, fit_rate_hz: float | None) -> dict[str, Any]:
    thinned = PreparedData(**{**prepared.__dict__})
    if fit_rate_hz is not None:
        step = max(1, int(round(prepared.sample_rate_hz / fit_rate_hz)))
        keep = np.zeros(prepared.used.size, dtype=bool)
        keep[::step] = True
        thinned.used = prepared.used & keep
    problem = WeightedLawProblem(law, thinned, held_from_values(law, values),
                                 scale_values=values)
    span = (float(prepared.time[0]), float(prepared.time[-1]))
    folds = block_folds(thinned.time[thinned.used], n_folds, gap_s, span=span)
    score = cross_validate(problem, folds, [dict(values)])
    return {"cv_rmse_Nm": score.cv_rmse_Nm, "cv_fold_rmse_Nm": score.fold_rmse_Nm.tolist(),
            "refit_rmse_Nm": score.fit_rmse_Nm, "refit_values": score.full.values,
            "cv_n_folds": n_folds, "cv_gap_s": gap_s}


# ---------------------------------------------------------------------------------- dynamic
def _spectrum(speed: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import welch

    segment = int(min(speed.size, round(64.0 * rate)))
    frequency, density = welch(speed - speed.mean(), fs=rate, nperseg=segment)
    return frequency, density


def dynamic_comparison(
    data: Measurements | pd.DataFrame,
    law: BitRockLaw,
    values: Mapping[str, float],
    string: Any,
    *,
    drive: str = "auto",
    warmup_s: float = 100.0,
    simulator: Any | None = None,
) -> dict[str, Any]:
    """Simulate the string for the record's duration and compare cycle statistics and spectra.

    Parameters
    ----------
    data
        The record (``time_s``, ``bit_speed_rad_s``, ``top_speed_rad_s``).
    law, values
        The calibrated law.
    string
        A :class:`~drillid.model.string.StringDescription` of the string that made the record.
    drive
        ``"measured"`` (the measured top speed drives the string: the ``top_drive`` effect),
        ``"constant"`` (its mean) or ``"auto"`` (measured).
    warmup_s
        Simulated time before the record starts, at the first measured inputs.

    Returns
    -------
    dict
        ``measured`` and ``simulated`` (statistic -> value: the durations, gamma, peak and
        lowest speed, and :data:`TORQUE_STATISTICS`; NaN where the series has no complete
        cycle), ``relative_errors`` ((simulated - measured) / |measured|),
        ``mean_abs_relative_error`` (over the finite errors but those of :data:`UNSCORED`) and
        ``n_scored_statistics`` (how many: a model whose bit never sticks scores a stick of
        0 s, so it is not scored on fewer statistics than one that sticks), ``drive``,
        ``omega_rad_s``, ``top_speed_std_rad_s``, ``stick_threshold_rad_s``, ``spectra``,
        ``simulated_series`` (time, bit speed) and ``simulated_torque`` on the same grid.
    """
    from drillid.diagnose.dynamic import simulate_record

    frame = data.frame if isinstance(data, Measurements) else data
    if "top_speed_rad_s" not in frame.columns:
        raise DataError(
            "the dynamic comparison needs the top-drive speed (column top_speed_rad_s) to set "
            "the operating point; map it with --columns"
        )
    if drive not in ("auto", "measured", "constant"):
        raise ConfigError(f"drive must be 'auto', 'measured' or 'constant', got {drive!r}")
    drive = "measured" if drive == "auto" else drive
    time = frame["time_s"].to_numpy(dtype=float)
    dt = float(np.median(np.diff(time)))
    rate = 1.0 / dt
    speed = frame["bit_speed_rad_s"].to_numpy(dtype=float)
    run = simulate_record(data, law, values, string,
                          ["top_drive"] if drive == "measured" else [], warmup_s=warmup_s,
                          simulator=simulator)
    omega = run.omega
    sim_time = run.time - time[0]
    sim_speed = run.bit_speed
    sim_torque = run.torque_on_bit
    cycles = string_level_statistics(frame, sim_time, sim_speed, sim_torque, omega)
    f_measured, p_measured = _spectrum(speed, rate)
    f_simulated, p_simulated = _spectrum(sim_speed, rate)
    top = fill_gaps(frame["top_speed_rad_s"].to_numpy(dtype=float),
                    data.valid_for("top_speed_rad_s") if isinstance(data, Measurements) else None)
    return {
        "drive": drive,
        "omega_rad_s": omega,
        "top_speed_std_rad_s": float(np.std(top)),
        **cycles,
        "spectra": {"measured": (f_measured, p_measured),
                    "simulated": (f_simulated, p_simulated)},
        "simulated_series": (sim_time, sim_speed),
        "simulated_torque": sim_torque,
    }
