"""Dynamic-level diagnosis: does an effect on the string's drive make simulations follow the data?

A dynamic-level effect (``top_drive``: the measured top speed, not a constant Omega, drives the
string) changes how the string is driven, not the bit-rock law, so the law-level
cross-validation of :mod:`drillid.diagnose.candidates` is blind to it by construction. It is
scored here on simulations of the string over the record, with the law calibrated on the record.

What is compared
----------------
Stick-slip cycles cannot be matched sample by sample: their phase is set by the start of the
simulation and by eta, which the simulation does not know. The *slow* bit speed can: its
centred moving average over :data:`SLOW_WINDOW_PERIODS` dominant periods of the measured bit
speed averages the cycles out and leaves how fast the bit turns on average, which over many
cycles is how fast the top drive turns it. A varying drive moves the slow speed; a simulation
driven by a constant Omega cannot follow that, one driven by the measured top speed can.

For each contiguous block of the diagnosis (the test blocks of its folds) the mean-square
difference between the measured and the simulated slow speed is computed twice: with the
model's drive (the dynamic effects it has already) and with the candidate added. The law-level
significance rule (:func:`drillid.diagnose.crossval.significance`) is applied to these block
errors: the candidate must remove more than the threshold of the pooled error and improve most
blocks by more than the threshold. The first and last half window are left out (the moving
average is one-sided there). Nothing is fitted at this level (``top_drive`` has no parameters),
so there is no training set to hold out.

The string level
----------------
The cycle statistics of ``drillid compare`` (period, stick and slip durations, gamma, peak
speed, the torques approaching stick and at the top of slip) are computed for both runs and
reported with their mean relative error against the record's: what the effect does to the
cycles a driller sees. They are not a test of their own (a record holds a few cycles and no
significance rule is defined on them), so they do not decide the verdict.

The spectral test
-----------------
The slow speed averages out a drive that *oscillates* with a period near the stick-slip period
(between half and twice it, say) without wandering: that drive changes the cycles, not the
slow speed, and the block errors miss it. Each channel the effect varies
(:attr:`~drillid.model.effects.base.Effect.varied_channels`: the top speed) is therefore also
tested for a periodic line that is not a harmonic of the stick-slip frequency, by Thomson's
multitaper harmonic F-test at a false-alarm rate of :data:`~drillid.diagnose.spectral.FALSE_ALARM`
per record, corrected for the number of frequencies tested
(:func:`drillid.diagnose.spectral.detect_line`). The stick-slip frequency is the dominant one of
the measured bit speed, refined to the record's resolution. A line found makes the effect
significant (``found_by`` names the tests that fired: ``"slow_speed"``, ``"spectral_line"``);
its frequency, amplitude and F statistic are reported, with the bit-speed residual's line at
the same frequency (measured minus simulated with the model's drive: F and amplitude there,
one frequency, so uncorrected), which says whether the bit follows the drive's oscillation.

The drive itself
----------------
With a top torque channel as well as the top speed, the drive is identified from its own
boundary (:class:`drillid.identify.drivefit.TopDriveFit`): ``details["drive_fit"]`` says "the
drive is a PI with these gains" (or why the fit could not run), which a string file's
``[top_drive]`` table then reproduces in simulations instead of the measured top speed.

Identifiability
---------------
An effect that changes the simulated slow speed by less than :data:`INERT_FRACTION` of Omega
(RMS over the record) and whose channels carry no line does nothing on these data, e.g. a top
speed that is constant up to its sensor noise: it is reported as not identifiable, whatever
the block errors say.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.checks import fill_gaps
from drillid.data.load import Measurements
from drillid.diagnose.crossval import IMPROVEMENT_THRESHOLD, significance
from drillid.diagnose.spectral import FALSE_ALARM, detect_line, harmonic_f_test, refine_peak
from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.drivefit import TopDriveFit
from drillid.model.effects import get_effect
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["INERT_FRACTION", "SLOW_WINDOW_PERIODS", "TORQUE_STATISTICS", "UNSCORED",
           "RecordSimulation", "dominant_period", "score_dynamic_effect", "simulate_record",
           "slow_speed", "spectral_lines", "stick_slip_frequency", "string_level_statistics"]

#: Width of the slow-speed moving average, in dominant periods of the measured bit speed.
SLOW_WINDOW_PERIODS = 3.0
#: An effect moving the simulated slow speed by less than this fraction of Omega (RMS) is inert.
INERT_FRACTION = 1e-3
#: Simulated time before the record starts, at the record's first inputs [s].
DEFAULT_WARMUP_S = 100.0
#: Band searched for the dominant stick-slip frequency [Hz].
_PERIOD_BAND_HZ = (0.02, 5.0)
#: Segment of the Welch estimate of the dominant period [s] (its bins are 1 / 64 Hz).
_WELCH_SEGMENT_S = 64.0


@dataclass
class RecordSimulation:
    """A deterministic simulation of the string over a record's span.

    Attributes
    ----------
    time
        The record's time grid [s] (its own origin).
    bit_speed
        Simulated bit speed on that grid [rad/s].
    torque_on_bit
        Simulated torque on bit on that grid [N m].
    omega
        The constant top speed of the runs without a top-speed input: the record's mean [rad/s].
    effects
        Dynamic-level effects applied.
    """

    time: np.ndarray
    bit_speed: np.ndarray
    torque_on_bit: np.ndarray
    omega: float
    effects: tuple[str, ...]


def _frame_and_validity(data: Measurements | pd.DataFrame):
    if isinstance(data, Measurements):
        return data.frame, data.valid_for
    if isinstance(data, pd.DataFrame):
        return data, lambda name: np.isfinite(data[name].to_numpy(dtype=float))
    raise DataError(
        f"expected drillid.data.Measurements or a pandas DataFrame, got {type(data).__name__}; "
        "load files with drillid.data.load_measurements"
    )


def record_signals(data: Measurements | pd.DataFrame,
                   names: Sequence[str]) -> dict[str, np.ndarray]:
    """Gap-free channels of the record (masked and non-finite samples interpolated)."""
    frame, valid_for = _frame_and_validity(data)
    missing = [name for name in names if name not in frame.columns]
    if missing:
        raise DataError(
            f"the dynamic level needs column(s) {', '.join(missing)}, which the data lacks (it "
            f"has: {', '.join(map(str, frame.columns))}); map them with --columns"
        )
    return {name: fill_gaps(frame[name].to_numpy(dtype=float), valid_for(name))
            for name in names}


def simulate_record(data: Measurements | pd.DataFrame, law: BitRockLaw,
                    values: Mapping[str, float], string: Any, effects: Sequence[str] = (), *,
                    warmup_s: float = DEFAULT_WARMUP_S, simulator: Any | None = None
                    ) -> RecordSimulation:
    """Simulate the string over the record with the law and the given dynamic-level effects.

    The law's channels (weight on bit...) are fed from the record; each dynamic effect sets its
    ``Simulator.run`` inputs through :meth:`~drillid.model.effects.base.Effect.simulation_inputs`.
    Without such an input the string turns at the record's mean top speed. Every input holds its
    first value during the warm-up.

    Raises
    ------
    ConfigError
        For an effect that is not dynamic-level, or two effects setting the same input.
    DataError
        For a record without a top-speed channel (the operating point) or a missing column.
    SimulationError
        When the simulation fails (the calibrated law may drive it unstable).
    """
    from drillid.simulate.runner import Simulator

    frame, _ = _frame_and_validity(data)
    time = frame["time_s"].to_numpy(dtype=float)
    if time.size < 3:
        raise DataError("the record is too short to simulate (fewer than 3 samples)")
    dt = float(np.median(np.diff(time)))
    inputs: dict[str, np.ndarray] = {}
    for name in effects:
        effect = get_effect(name)
        if effect.level != "dynamic":
            raise ConfigError(f"{name!r} is a law-level effect; simulate it through the law")
        for key, signal in effect.simulation_inputs(record_signals(data, effect.requires)).items():
            if key in inputs:
                raise ConfigError(f"effects {list(effects)} set the simulation input {key!r} "
                                  "twice; use one of them")
            inputs[key] = np.asarray(signal, dtype=float)
    omega = float(np.mean(record_signals(data, ["top_speed_rad_s"])["top_speed_rad_s"]))
    if not (math.isfinite(omega) and omega > 0):
        raise DataError(f"the mean top speed is {omega:g} rad/s; the string must turn forwards")
    # The bit's angle (a state channel) is the simulation's own, not the record's.
    channels = record_signals(data, law.measured_channels) if law.measured_channels else {}
    warm = int(round(warmup_s / dt))

    def with_warmup(signal: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full(warm, signal[0]), signal])

    simulator = simulator if simulator is not None else Simulator(string, law, output_dt=dt)
    duration = warm * dt + float(time[-1] - time[0])
    result = simulator.run(
        omega, duration, dict(values),
        channels={k: with_warmup(v) for k, v in channels.items()} or None,
        input_dt=dt, **{k: with_warmup(v) for k, v in inputs.items()},
    )
    grid = time - time[0] + warm * dt
    return RecordSimulation(time, np.interp(grid, result.time, result.bit_speed),
                            np.interp(grid, result.time, result.torque_on_bit), omega,
                            tuple(effects))


def dominant_period(speed: np.ndarray, rate_hz: float) -> float:
    """Period [s] of the strongest line of the bit speed's spectrum (Welch, 64-s segments)."""
    from scipy.signal import welch

    segment = int(min(speed.size, round(_WELCH_SEGMENT_S * rate_hz)))
    frequency, density = welch(speed - speed.mean(), fs=rate_hz, nperseg=segment)
    band = (frequency >= _PERIOD_BAND_HZ[0]) & (frequency <= _PERIOD_BAND_HZ[1])
    if not band.any() or not np.any(density[band] > 0):
        raise DataError("the bit speed has no oscillation between 0.02 and 5 Hz to average over")
    return float(1.0 / frequency[band][np.argmax(density[band])])


def stick_slip_frequency(speed: np.ndarray, rate_hz: float) -> float:
    """The stick-slip frequency [Hz]: :func:`dominant_period`'s line refined to the record's
    resolution (the multitaper peak within one Welch bin of it)."""
    coarse = 1.0 / dominant_period(speed, rate_hz)
    welch_bin = rate_hz / min(speed.size, round(_WELCH_SEGMENT_S * rate_hz))
    return refine_peak(speed, rate_hz, coarse, welch_bin)


def spectral_lines(signals: Mapping[str, np.ndarray], residual: np.ndarray, rate_hz: float,
                   stick_slip_hz: float, false_alarm: float = FALSE_ALARM
                   ) -> dict[str, dict[str, Any]]:
    """The line test of each channel in ``signals`` (module docstring, *The spectral test*).

    Parameters
    ----------
    signals
        Gap-free channels by canonical name (the effect's varied channels: the top speed).
    residual
        Measured minus simulated bit speed with the model's own drive, on the same grid.
    rate_hz
        Sample rate [Hz].
    stick_slip_hz
        The stick-slip frequency, whose harmonics are not tested.
    false_alarm
        False-alarm rate per record and channel.

    Returns
    -------
    dict
        By channel: :meth:`~drillid.diagnose.spectral.LineDetection.to_dict` plus
        ``bit_speed_residual`` (``f_statistic``, ``p_value``, ``amplitude_rad_s`` of the
        residual's line at the channel's line frequency; None when no frequency was tested).
    """
    tests: dict[str, dict[str, Any]] = {}
    spectrum = None
    for channel, signal in signals.items():
        line = detect_line(signal, rate_hz, stick_slip_hz, channel=channel,
                           false_alarm=false_alarm)
        entry = line.to_dict()
        entry["bit_speed_residual"] = None
        if math.isfinite(line.frequency_hz):
            if spectrum is None:
                spectrum = harmonic_f_test(residual, rate_hz)
            at = int(np.argmin(np.abs(spectrum.frequency_hz - line.frequency_hz)))
            statistic = float(spectrum.f_statistic[at])
            entry["bit_speed_residual"] = {
                "f_statistic": statistic, "p_value": spectrum.p_value(statistic),
                "amplitude_rad_s": float(spectrum.amplitude[at]),
            }
        tests[channel] = entry
    return tests


def slow_speed(speed: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` samples (NaN where the window is incomplete)."""
    return pd.Series(speed).rolling(window, center=True).mean().to_numpy()


# ---------------------------------------------------------------------------- string level
#: Statistics shown but left out of ``mean_abs_relative_error``: the lowest speed is about zero
#: in stick, so its relative error means nothing.
UNSCORED = ("min_speed_rad_s",)
#: The torque statistics of :mod:`drillid.data.cycles` the dynamic level adds to the durations.
TORQUE_STATISTICS = ("torque_stick_onset_Nm", "torque_slip_top_Nm")


def string_level_statistics(frame: pd.DataFrame, sim_time: np.ndarray, sim_speed: np.ndarray,
                            sim_torque: np.ndarray, omega: float) -> dict[str, Any]:
    """Cycle statistics of a record and of a simulation over it, and their errors.

    Parameters
    ----------
    frame
        The record (``time_s``, ``bit_speed_rad_s``, and ``torque_on_bit_Nm`` for the torque
        statistics).
    sim_time, sim_speed, sim_torque
        The simulation on the record's grid, time from the record's first sample [s].
    omega
        The top speed the severity is relative to [rad/s].

    Returns
    -------
    dict
        ``measured`` and ``simulated`` (statistic -> value), ``relative_errors``,
        ``mean_abs_relative_error``, ``n_scored_statistics`` and ``stick_threshold_rad_s``, as
        described by :func:`drillid.diagnose.compare.dynamic_comparison`.
    """
    from drillid.data.cycles import SPEED_STATISTICS, record_cycle_statistics, trace_statistics

    # One definition of a record's cycles (drillid.data.cycles.record_cycles), the one
    # calibrate --level cycles fits; the simulation's are the same statistics of a noiseless
    # trace, with the record's stick threshold so both are judged alike.
    measured_all = record_cycle_statistics(frame, omega)
    threshold = float(measured_all["stick_threshold_rad_s"])
    simulated_all = trace_statistics(sim_time, sim_speed, sim_torque, omega, threshold)
    order = ("period_s", "stick_s", "slip_s", "gamma", *SPEED_STATISTICS, *TORQUE_STATISTICS)
    measured = {key: float(measured_all[key]) for key in order}
    simulated = {key: float(simulated_all[key]) for key in order}
    errors = {}
    for key in measured:
        if math.isfinite(measured[key]) and math.isfinite(simulated[key]) and measured[key]:
            errors[key] = (simulated[key] - measured[key]) / abs(measured[key])
        else:
            errors[key] = math.nan
    finite = [abs(v) for k, v in errors.items() if math.isfinite(v) and k not in UNSCORED]
    return {
        "measured": measured,
        "simulated": simulated,
        "relative_errors": errors,
        "mean_abs_relative_error": float(np.mean(finite)) if finite else math.nan,
        "n_scored_statistics": len(finite),
        "stick_threshold_rad_s": threshold,
    }


def _cycle_scores(frame: pd.DataFrame, time: np.ndarray,
                  runs: Mapping[str, RecordSimulation]) -> dict[str, Any]:
    """The string level of ``drillid compare`` for each run: the record's cycle statistics,
    each run's, and each run's mean relative error over them (reported beside the tests)."""
    scores: dict[str, Any] = {}
    for key, run in runs.items():
        level = string_level_statistics(frame, run.time - time[0], run.bit_speed,
                                        run.torque_on_bit, run.omega)
        scores["measured"] = level["measured"]
        scores[key] = level["simulated"]
        scores[f"mean_abs_relative_error_{key}"] = level["mean_abs_relative_error"]
        scores["n_scored_statistics"] = level["n_scored_statistics"]
    return scores


def identify_drive(frame: pd.DataFrame) -> dict[str, Any] | None:
    """The record's top drive fitted as a PI (None without top speed and top torque)."""
    if not {"top_speed_rad_s", "top_torque_Nm"} <= set(frame.columns):
        return None
    try:
        fit = TopDriveFit().fit(frame)
    except (DataError, FitError) as error:
        return {"fitted": False, "reason": str(error)}
    return {"fitted": True, "description": fit.describe(), "values": fit.params_,
            "std_errors": fit.std_errors_, "set_speed_rad_s": fit.set_speed_,
            "r_squared": fit.r_squared_, "top_drive_table": fit.table()}


def score_dynamic_effect(name: str, data: Measurements | pd.DataFrame, law: BitRockLaw,
                         values: Mapping[str, float], string: Any,
                         blocks: Sequence[tuple[float, float]],
                         threshold: float = IMPROVEMENT_THRESHOLD,
                         simulator: Any | None = None,
                         false_alarm: float = FALSE_ALARM) -> dict[str, Any]:
    """Score the dynamic-level effect ``name`` against the model's own drive (module docstring).

    Parameters
    ----------
    name
        A dynamic-level effect not in ``law`` yet.
    data
        The record (bit speed, top speed and the law's channels).
    law, values
        The calibrated law (its dynamic effects are the drive of the comparison run).
    string
        The :class:`~drillid.model.string.StringDescription` of the string that made the record.
    blocks
        ``(start_s, end_s)`` of each block, in the record's time.
    threshold
        The significance threshold.
    simulator
        A :class:`~drillid.simulate.runner.Simulator` for ``law`` (reused for both runs).
    false_alarm
        False-alarm rate per record of the spectral line test.

    Returns
    -------
    dict
        ``improvement``, the slow-speed rule's fields (``fold_improvements``,
        ``folds_improved``...), ``significant_slow_speed`` (that rule's answer), ``found_by``
        (the tests that fired: ``"slow_speed"``, ``"spectral_line"``), ``significant`` (any
        did), ``identifiable`` with ``reasons``, ``details`` (window, block errors, the
        effect's RMS change of the slow speed, the stick-slip frequency and
        ``spectral_lines``, :func:`spectral_lines`) and ``series`` (numpy arrays: ``time`` and
        the slow speeds ``measured``, ``without``, ``with``, NaN where the window is
        incomplete; for figures, not for JSON). ``details["cycle_statistics"]`` has the
        string level of ``drillid compare`` for both runs: the record's cycle statistics
        (``measured``), each run's (``without``, ``with``) and
        ``mean_abs_relative_error_without`` / ``_with``. It is reported, not a test (no
        significance rule over a record's few cycles).
    """
    from drillid.simulate.runner import Simulator

    if name in law.effect_names:
        raise ConfigError(f"{name!r} is already in the model {law.label}")
    drive = [e for e in law.effect_names if get_effect(e).level == "dynamic"]
    frame, _ = _frame_and_validity(data)
    time = frame["time_s"].to_numpy(dtype=float)
    rate = 1.0 / float(np.median(np.diff(time)))
    simulator = simulator if simulator is not None else Simulator(string, law,
                                                                  output_dt=1.0 / rate)
    without = simulate_record(data, law, values, string, drive, simulator=simulator)
    with_effect = simulate_record(data, law, values, string, [*drive, name], simulator=simulator)
    measured = record_signals(data, ["bit_speed_rad_s"])["bit_speed_rad_s"]
    period = dominant_period(measured, rate)
    window = max(3, int(round(SLOW_WINDOW_PERIODS * period * rate)))
    slow = {"measured": slow_speed(measured, window),
            "without": slow_speed(without.bit_speed, window),
            "with": slow_speed(with_effect.bit_speed, window)}
    complete = np.isfinite(slow["measured"])
    errors = {"without": [], "with": []}
    counts = []
    for start, end in blocks:
        inside = complete & (time >= start) & (time <= end)
        if inside.sum() < 2:
            raise DataError(
                f"block {start:g}-{end:g} s has no sample with a complete {window / rate:.3g}-s "
                "slow-speed window; use a longer record or fewer folds"
            )
        counts.append(int(inside.sum()))
        for key in errors:
            errors[key].append(float(np.mean((slow[key][inside] - slow["measured"][inside])**2)))
    rule = significance(np.array(errors["without"]), np.array(errors["with"]),
                        np.array(counts), threshold)
    change = float(np.sqrt(np.mean((slow["with"][complete] - slow["without"][complete])**2)))
    stick_slip_hz = stick_slip_frequency(measured, rate)
    lines = spectral_lines(record_signals(data, get_effect(name).varied_channels),
                           measured - without.bit_speed, rate, stick_slip_hz, false_alarm)
    found_by = (["slow_speed"] if rule["significant"] else []) + (
        ["spectral_line"] if any(line["found"] for line in lines.values()) else [])
    reasons = []
    if change < INERT_FRACTION * without.omega and "spectral_line" not in found_by:
        reasons.append(
            f"it changes the simulated slow bit speed by {change:.2g} rad/s RMS, less than "
            f"{INERT_FRACTION:.1%} of Omega, and its channels carry no line: it does nothing "
            "on these data")
    cycles = _cycle_scores(frame, time, {"without": without, "with": with_effect})
    drive_fit = identify_drive(frame)
    logger.info("dynamic %s: slow-speed improvement %.3g (significant %s); line test %s",
                name, rule["improvement"], rule["significant"],
                "; ".join(line["reason"] for line in lines.values()) or "not applicable")
    return {
        **rule,
        "significant_slow_speed": rule["significant"],
        "significant": bool(found_by),
        "found_by": found_by,
        "identifiable": not reasons,
        "reasons": reasons,
        "details": {
            "score": "mean-square error of the slow bit speed (simulated vs measured)",
            "window_s": window / rate,
            "dominant_period_s": period,
            "omega_rad_s": without.omega,
            "block_rms_without_rad_s": np.sqrt(errors["without"]).tolist(),
            "block_rms_with_rad_s": np.sqrt(errors["with"]).tolist(),
            "slow_speed_change_rms_rad_s": change,
            "drive_without": drive or ["constant"],
            "stick_slip_frequency_hz": stick_slip_hz,
            "spectral_lines": lines,
            "cycle_statistics": cycles,
            "drive_fit": drive_fit,
        },
        "series": {"time": time, **slow},
    }
