"""Every variable a record has or implies, on the samples the residual is judged on.

The discovery asks what the residual of a fitted law depends on. The candidates are the
record's own channels and what follows from them:

``bit_speed_rad_s``, ``bit_acceleration_rad_s2``
    The law's own inputs (a missing shape of the law, a viscous or Stribeck term).
``branch``
    The sign of the acceleration (the forward and backward branches of the torque-speed loop).
``torque_model_Nm``
    The torque level the model predicts (a scale error that grows with the torque).
``time_s``
    The record's clock (trends: bit wear, rock strength; steps: a formation boundary).
``wob_N``, ``top_speed_rad_s``, ``depth_m``
    Measured channels, when the record has them (a constant top speed is skipped).
``bit_angle_rad``
    The bit's angle, its speed integrated (:mod:`drillid.channels`): faults of a rotating
    machine repeat once per revolution.
``cycle_phase``
    Where in the stick-slip cycle the sample lies, 0 to 1 from one peak of the bit speed to the
    next.
``torque_rate_Nm_s``
    The model torque's rate of change, for a lag between the channels: a channel recorded
    ``tau`` late leaves ``tau dT/dt`` in the residual.

A variable the record cannot give is skipped with the reason (no WOB column, a constant top
speed), never an error.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from drillid.channels import BIT_ANGLE, bit_angle
from drillid.data.checks import fill_gaps
from drillid.data.prepared import PreparedData

logger = logging.getLogger(__name__)

__all__ = ["MEASURED_CHANNELS", "RecordVariables", "cycle_phase", "record_variables"]

#: Measured channels the discovery looks at when the record has them.
MEASURED_CHANNELS = ("wob_N", "top_speed_rad_s", "depth_m")
#: A channel whose range (1st to 99th percentile) is below this fraction of its mean magnitude is
#: constant (a depth that grows by a metre over a record of 5 km is not).
CONSTANT_CHANNEL = 1e-6
#: Samples the dependence tests are run on at most (the residual is correlated over seconds,
#: so 10 Hz of a 50 Hz record loses nothing and keeps the permutation tests fast).
MAX_TEST_RATE_HZ = 10.0


@dataclass
class RecordVariables:
    """The residual and the candidate variables on the judged samples of one record.

    Attributes
    ----------
    residual
        Measured minus model torque [N m] on the judged samples (thinned, see ``positions``).
    model_torque
        The model's torque on the same samples [N m].
    values
        Variable name -> values on the same samples (the module docstring's names).
    positions
        Indices of the judged samples in the full record.
    time
        Their times [s].
    skipped
        Variable -> why it is not tested.
    full_residual, full_model, full_used, sample_rate_hz
        The whole record (residual and model torque at every sample, the judged mask), for
        spectra.
    law_slope
        dT_model/dw on the judged samples [N m s/rad] (a delayed speed channel leaves
        ``tau a dT/dw`` in the residual).
    """

    residual: np.ndarray
    model_torque: np.ndarray
    values: dict[str, np.ndarray]
    positions: np.ndarray
    time: np.ndarray
    skipped: dict[str, str]
    full_residual: np.ndarray
    full_model: np.ndarray
    full_used: np.ndarray
    sample_rate_hz: float
    law_slope: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n(self) -> int:
        return int(self.residual.size)


def cycle_phase(time: np.ndarray, speed: np.ndarray, sample_rate_hz: float) -> np.ndarray:
    """Position in the stick-slip cycle, 0 at a peak of the bit speed and 1 at the next one.

    Peaks are the maxima of the speed at least half its dominant period apart and standing out
    by a third of its range; NaN before the first peak, after the last and where the speed does
    not oscillate.
    """
    from scipy.signal import find_peaks

    from drillid.identify.preprocessing import dominant_period

    speed = np.asarray(speed, dtype=float)
    phase = np.full(speed.size, np.nan)
    period = dominant_period(speed, sample_rate_hz)
    spread = float(np.ptp(speed)) if speed.size else 0.0
    if not (math.isfinite(period) and spread > 0):
        return phase
    peaks, _ = find_peaks(speed, distance=max(1, int(0.5 * period * sample_rate_hz)),
                          prominence=spread / 3.0)
    for start, end in zip(peaks[:-1], peaks[1:], strict=True):
        phase[start:end] = (np.asarray(time[start:end]) - time[start]) / (time[end] - time[start])
    return phase


def record_variables(prepared: PreparedData, frame: pd.DataFrame, model_torque: np.ndarray,
                     law_slope: np.ndarray | None = None,
                     valid: dict[str, np.ndarray] | None = None,
                     max_rate_hz: float = MAX_TEST_RATE_HZ) -> RecordVariables:
    """The residual of a model and every candidate variable (module docstring).

    Parameters
    ----------
    prepared
        The record as the fit saw it (speed smoothed, acceleration estimated, ``used`` the
        judged samples).
    frame
        The loaded record (its measured channels: WOB, top speed, depth).
    model_torque
        The model's torque at every sample of ``prepared`` [N m].
    law_slope
        dT_model/dw at every sample [N m s/rad] (for the lag of the speed channel); None leaves
        that test out.
    valid
        Channel name -> mask of its trustworthy samples (the loader's flags); None trusts all.
    max_rate_hz
        The judged samples are thinned to about this rate.
    """
    rate = prepared.sample_rate_hz
    used = np.asarray(prepared.used, dtype=bool)
    step = max(1, int(round(rate / max_rate_hz)))
    positions = np.flatnonzero(used)[::step]
    model = np.asarray(model_torque, dtype=float)
    residual_full = np.where(used, prepared.torque - model, np.nan)
    time = prepared.time
    values: dict[str, np.ndarray] = {
        "bit_speed_rad_s": prepared.speed[positions],
        "bit_acceleration_rad_s2": prepared.acceleration[positions],
        "branch": np.sign(prepared.acceleration[positions]),
        "torque_model_Nm": model[positions],
        "time_s": time[positions],
    }
    skipped: dict[str, str] = {}
    for name in MEASURED_CHANNELS:
        if name not in frame.columns:
            skipped[name] = f"the record has no {name} column"
            continue
        mask = None if valid is None else valid.get(name)
        try:
            signal = fill_gaps(frame[name].to_numpy(dtype=float), mask)
        except Exception as error:  # a channel with no valid sample says nothing
            skipped[name] = f"{name} has no usable sample ({error})"
            continue
        judged = signal[used]
        spread = float(np.percentile(judged, 99) - np.percentile(judged, 1))
        if spread <= CONSTANT_CHANNEL * max(float(np.mean(np.abs(judged))), 1.0):
            skipped[name] = f"{name} is constant over the judged samples"
            continue
        values[name] = signal[positions]
    angle = (prepared.channels[BIT_ANGLE] if BIT_ANGLE in prepared.channels
             else bit_angle(time, fill_gaps(frame["bit_speed_rad_s"].to_numpy(dtype=float),
                                            None if valid is None
                                            else valid.get("bit_speed_rad_s"))))
    values["bit_angle_rad"] = np.asarray(angle)[positions]
    phase = cycle_phase(time, prepared.speed, rate)
    if np.isfinite(phase[positions]).mean() > 0.5:
        values["cycle_phase"] = phase[positions]
    else:
        skipped["cycle_phase"] = "the bit speed has too few stick-slip cycles for a phase"
    filled_model = fill_gaps(model, np.isfinite(model))
    values["torque_rate_Nm_s"] = np.gradient(filled_model, time)[positions]
    if law_slope is None:
        skipped["bit_speed_lag"] = "the law's slope dT/dw was not given"
        slope = np.full(positions.size, np.nan)
    else:
        slope = np.asarray(law_slope, dtype=float)[positions]
    return RecordVariables(
        residual=residual_full[positions], model_torque=model[positions], values=values,
        positions=positions, time=time[positions], skipped=skipped,
        full_residual=residual_full, full_model=model, full_used=used,
        sample_rate_hz=rate, law_slope=slope,
    )
