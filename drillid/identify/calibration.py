"""Calibration of a measurement file: the bit-rock law, the PSD of eta and what they rest on.

:func:`calibrate_file` loads a record, counts its stick-slip cycles, fits the law
(:class:`~drillid.identify.lawfit.LawFit`) and the PSD of eta
(:class:`~drillid.identify.psdfit.PSDFit`), and returns the pieces with a parameter file
(:class:`~drillid.model.params_io.ModelParameters`) ready to write. ``drillid calibrate`` and the
lab-record page (:mod:`drillid.reports.lab_calibration`) both call it; it prints nothing.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drillid.errors import ConfigError, DataError, FitError

logger = logging.getLogger(__name__)

__all__ = ["calibrate_cycles", "calibrate_file", "count_cycles", "cycle_statistics", "cycle_table",
           "eta_samples", "json_summary",
           "parameter_table", "psd_band_limit", "psd_metadata"]


def count_cycles(measurements: Any) -> tuple[Any, float]:
    """Complete stick-slip cycles of a loaded record and the stick threshold used.

    The same rule as :func:`drillid.data.load_measurements` applies with ``min_cycles > 0``:
    bit-speed flags bridged, phases and cycles from :mod:`drillid.data.preprocess`.
    """
    from drillid.data import fill_gaps
    from drillid.data.preprocess import segment_cycles, segment_phases

    frame, flags = measurements.frame, measurements.flags
    # Only the bit-speed flags matter here: a top-speed glitch says nothing about the bit.
    speed_flags = [reason for reason in flags.columns if reason.endswith(":bit_speed_rad_s")]
    speed_valid = ~flags[speed_flags].any(axis=1).to_numpy()
    speed = fill_gaps(frame["bit_speed_rad_s"].to_numpy(), speed_valid)
    time = frame["time_s"].to_numpy()
    phases = segment_phases(speed, time=time, sample_rate_hz=measurements.sample_rate_hz)
    return segment_cycles(time, speed, phases), float(phases.threshold_rad_s)


def cycle_statistics(cycles: Any) -> dict[str, float]:
    """Means of the complete cycles (period, slip, stick, peak speed)."""
    return {
        f"mean_{column}": float(cycles[column].mean())
        for column in ("period_s", "slip_s", "stick_s", "peak_speed_rad_s")
    }


#: eta is read only where the law's torque is certain to within this fraction of the
#: residual's spread, given the noise of the speed it is evaluated at (:func:`eta_samples`).
ETA_LAW_NOISE = 0.25


def eta_samples(fit: Any) -> np.ndarray:
    """The fitted samples eta is read from: those where the law's torque, evaluated at the
    smoothed speed, is not made uncertain by the speed's noise.

    Near zero speed the law is steep (``dT/dw`` of thousands of N m per rad/s where the speed
    term rises), and the speed noise left after the smoothing (``sigma_w`` through the
    Savitzky-Golay smoothing kernel) moves the predicted torque by ``|dT/dw| sigma_w``. Where
    that exceeds :data:`ETA_LAW_NOISE` of the residual's robust spread, the residual there is
    the law's error more than eta, and read as eta it flattens the PSD's tail; those samples are
    left out of the spectrum (bridged, like stick). Measured on an unsmoothed independent twin
    (300 s, 120 N m, 0.1 rad/s): 2.4 % of the samples, the slope -1.6 with them and -3.0 without.
    """
    from scipy.signal import savgol_coeffs

    prepared = fit.data_
    used = np.asarray(prepared.used, dtype=bool)
    noise = float(fit.smoothing_.speed_noise_rad_s)
    if not (math.isfinite(noise) and noise > 0) or used.sum() < 10:
        return used
    window = fit.smoothing_.window_samples
    gain = (float(np.sqrt(np.sum(savgol_coeffs(window, 3) ** 2))) if window else 1.0)
    step = 1e-3
    speed, acceleration = prepared.speed, prepared.acceleration
    low = np.maximum(speed - step, 0.5 * np.abs(speed) + 1e-9)
    channels = prepared.channels
    slope = ((fit.law_.evaluate(speed + step, acceleration, fit.params_, prepared.time, channels)
              - fit.law_.evaluate(low, acceleration, fit.params_, prepared.time, channels))
             / (speed + step - low))
    residual = (prepared.torque - fit.predict())[used]
    spread = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
    certain = np.abs(slope) * noise * gain <= ETA_LAW_NOISE * spread
    return used & certain


def psd_band_limit(lowpass_hz: float | None) -> float | None:
    """Upper PSD band edge imposed by a low-pass filter applied before the fit [Hz].

    Half the cut-off: the zero-phase Butterworth of :func:`drillid.data.preprocess.lowpass` (4th
    order, run twice) keeps 99 % of the power there and rolls off steeply above, which a flat
    noise floor cannot follow. None without a filter (PSDFit's own default band applies).
    """
    if lowpass_hz is None:
        return None
    from drillid.identify.psdfit import DEFAULT_F_MAX

    return min(DEFAULT_F_MAX, 0.5 * float(lowpass_hz))


def calibrate_file(
    data: Path,
    *,
    columns: str | None = None,
    law: str = "paper",
    effects: tuple[str, ...] = (),
    effect_files: tuple[Path, ...] = (),
    string: Path | None = None,
    window: tuple[float, float] | None = None,
    resample_hz: float | None = None,
    lowpass_hz: float | None = None,
    target: str = "slip",
    uncertainty: str = "hac",
    fixed: dict[str, float] | None = None,
    starts: int = 4,
    psd: bool = True,
    min_cycles: int = 3,
    smoothing: str | float | None = "auto",
    fit_options: Mapping[str, Any] | None = None,
    check_units: bool = True,
) -> dict[str, Any]:
    """Load a record, fit the law and the PSD of eta; return the pieces.

    The PSD of eta is fitted with a white noise floor (:class:`~drillid.identify.psdfit.PSDFit`).
    Only its eta part is written as the parameter file's ``[psd]`` (what simulations use); the
    floor is recorded in the metadata (``torque_noise_Nm``, ``psd_noise_*``).

    Parameters
    ----------
    data
        Measurement file (or data card) readable by :func:`drillid.data.load_measurements`.
    columns
        Column mapping ``key=source[:unit],...``; None for the standard column names.
    law, effects, effect_files
        Starting structure (``"paper"`` or ``"base"``), extra effects by registry name, and
        Python files that register user effects (loaded first).
    string
        String description the parameters are meant for (recorded in the parameter file).
    window, resample_hz, lowpass_hz, smoothing
        Data preparation: time window [s], uniform resampling [Hz], zero-phase low-pass [Hz],
        speed smoothing (``"auto"``, None or a window in seconds).
    fit_options
        Further :class:`~drillid.identify.lawfit.LawFit` settings (``margin_s``,
        ``mask_turning_points``, ...), for studies of what each preprocessing step does.
    target, uncertainty, fixed, starts
        Passed to :class:`~drillid.identify.lawfit.LawFit`.
    psd
        Also fit the PSD of eta.
    min_cycles
        Complete stick-slip cycles needed for the cycle-based outputs (the cycle statistics in
        the summary; the mean cycle of ``target="mean_cycle"``). With fewer, the slip-sample
        fit still runs (it needs no cycles) and a warning says the cycle-based outputs are
        skipped; ``target="mean_cycle"`` with too few cycles is an error.
    check_units
        Refuse speeds and torques whose size says their unit is not the declared one
        (:func:`drillid.data.load_measurements`; ``--no-unit-check`` turns it off).

    Returns
    -------
    dict
        ``measurements``, ``fit`` (the fitted LawFit), ``psd_fit`` (or None), ``psd_error``
        (why the PSD fit was skipped, or None), ``parameters`` (ModelParameters to write),
        ``summary`` (the fit's summary with warnings and cycles), ``cycles`` and ``warnings``.

    Raises
    ------
    ConfigError
        For an unknown law or effect, or a negative ``min_cycles``.
    DataError
        For a record that cannot be loaded, or ``target="mean_cycle"`` without cycles.
    """
    from drillid import __version__
    from drillid.data import load_measurements
    from drillid.identify.lawfit import LawFit
    from drillid.identify.psdfit import PSDFit, nyquist_fraction_for
    from drillid.model.effects import load_effect_file
    from drillid.model.law import BitRockLaw
    from drillid.model.params_io import ModelParameters

    for path in effect_files:
        load_effect_file(path)
    structure = BitRockLaw.named(law, effects)  # clear errors for unknown law or effect
    if min_cycles < 0:
        raise ConfigError(f"min_cycles must be >= 0, got {min_cycles}")
    # Cycles are counted here rather than required by the loader: the slip-sample fit needs
    # none, so too few of them only skips what is computed from cycles.
    measurements = load_measurements(data, columns, time_window=window, resample_hz=resample_hz,
                                     nan_policy="mask", min_cycles=0, check_units=check_units)
    warnings: list[str] = []
    cycles, threshold = count_cycles(measurements)
    cycle_summary: dict[str, Any] = {"n_cycles": len(cycles), "min_cycles": min_cycles,
                                     "stick_threshold_rad_s": threshold}
    if len(cycles) < max(min_cycles, 1):
        if target == "mean_cycle":
            raise DataError(
                f"--target mean_cycle averages complete stick-slip cycles, but the record has "
                f"{len(cycles)} (stick threshold {threshold:.3g} rad/s; --min-cycles "
                f"{min_cycles}); use --target slip (the default), which fits the slip samples "
                "and needs no cycles, or a longer record or time window"
            )
        message = (
            f"only {len(cycles)} complete stick-slip cycle(s) (stick threshold "
            f"{threshold:.3g} rad/s, --min-cycles {min_cycles}): cycle-based outputs (mean "
            "cycle, cycle statistics) skipped; the law is fitted on the slip samples, which "
            "needs no cycles"
        )
        warnings.append(message)
        cycle_summary["skipped"] = message
        logger.warning(message)
    else:
        cycle_summary.update(cycle_statistics(cycles))
    fit = LawFit(structure, fixed=fixed, starts=starts, target=target, uncertainty=uncertainty,
                 lowpass_hz=lowpass_hz, smoothing=smoothing,
                 **dict(fit_options or {})).fit(measurements)
    psd_fit, psd_error = None, None
    if psd:
        # eta is defined only where the law sets the torque (slip); PSDFit bridges stick gaps
        # by linear interpolation so that Welch sees a uniform series (lowers the PSD a little
        # at frequencies above 1 / stick duration; see docs/calibration.md) and corrects the
        # noise level for them. The law torque turns the noise floor into N m.
        used = fit.data_.used
        torque_law = fit.predict()
        usable_torque = bool(np.all(np.isfinite(torque_law[used])) and np.all(torque_law[used]))
        try:
            fraction = nyquist_fraction_for(fit.data_.torque[used])
            psd_fit = PSDFit(f_max=psd_band_limit(lowpass_hz),
                             nyquist_fraction=fraction).fit_series(
                fit.eta(), measurements.sample_rate_hz, valid=eta_samples(fit),
                torque_law=torque_law if usable_torque else None,
            )
        except (DataError, FitError) as error:
            psd_error = str(error)
            logger.warning("PSD fit skipped: %s", error)
        else:
            warnings += [f"PSD fit: {warning}" for warning in psd_fit.warnings_]
    summary = fit.summary()
    summary["warnings"] = [*warnings, *summary["warnings"]]
    summary["cycles"] = cycle_summary
    metadata = {
        "description": f"drillid calibrate on {Path(data).name} ({structure.label}, "
                       f"target {target}, {uncertainty} standard errors)",
        "data_file": str(measurements.source),
        "data_sha256": measurements.sha256,
        "drillid_version": __version__,
        "time_window_s": list(window) if window else "whole record",
        "lowpass_hz": lowpass_hz if lowpass_hz is not None else "none",
        "smoothing": fit.smoothing_.describe(),
        "smoothing_window_s": (fit.smoothing_.window_s if fit.smoothing_.window_s is not None
                               else "none"),
        "fit_rmse_Nm": summary["fit_rmse_Nm"],
        "n_samples_used": summary["n_samples_used"],
        "n_samples_masked": summary["n_samples_masked"],
        "n_cycles": len(cycles),
        "ipopt_status": summary["ipopt_status"],
        "uncertainty": summary["uncertainty"],
        "fixed": sorted(summary["fixed"]),
        "warnings": summary["warnings"],
    }
    if psd_fit is not None:
        metadata.update(psd_metadata(psd_fit))
    if psd_error is not None:
        metadata["psd_error"] = psd_error
    sources = {name: ("fixed (not fitted)" if name in summary["fixed"]
                      else f"drillid calibrate on {Path(data).name}")
               for name in structure.parameters.names}
    string_table = {"file": str(string)} if string is not None else {}
    parameters = ModelParameters(
        law=structure, values=fit.params_,
        std_errors={k: v for k, v in fit.std_errors_.items() if not math.isnan(v)},
        # The eta part only: the white noise floor is the sensor's, not the bit's.
        psd=psd_fit.model_ if psd_fit is not None else None, sources=sources,
        metadata=metadata, string=string_table,
    )
    return {"measurements": measurements, "fit": fit, "psd_fit": psd_fit,
            "psd_error": psd_error, "parameters": parameters, "summary": summary,
            "cycles": cycles, "warnings": warnings}


def psd_metadata(psd_fit: Any) -> dict[str, Any]:
    """Flat ``[source]`` entries of the PSD fit (TOML has no null: absent values are left out)."""
    entries: dict[str, Any] = {
        "psd_r2_loglog": psd_fit.r2_loglog_,
        "psd_std_errors": dict(psd_fit.std_errors_),
        "psd_band_hz": list(psd_fit.band_),
        "psd_band_note": psd_fit.band_note_,
        "psd_is": "eta part only (Eq. 15); the white noise floor below is not in [psd]",
        "psd_noise_psd_per_Hz": psd_fit.noise_psd_,
        "psd_noise_at_lower_bound": bool(psd_fit.noise_at_bound_),
        "psd_noise_std_eta": psd_fit.noise_std_,
    }
    if psd_fit.noise_std_Nm_ is not None:
        entries["torque_noise_Nm"] = psd_fit.noise_std_Nm_
        entries["psd_torque_level_Nm"] = psd_fit.torque_level_Nm_
    return entries


def json_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The JSON summary written by ``--json``.

    ``psd`` is :meth:`PSDFit.summary` (eta part in ``parameters``/``std_errors``, the white
    floor in ``noise``) plus ``torque_noise_Nm``; ``cycles`` counts the complete stick-slip
    cycles (with their mean statistics, or ``skipped`` and the reason); ``warnings`` lists
    the calibration's warnings, the skip of cycle-based outputs among them.
    """
    summary = dict(result["summary"])
    measurements = result["measurements"]
    summary["data_file"] = str(measurements.source)
    summary["data_sha256"] = measurements.sha256
    psd_fit = result["psd_fit"]
    if psd_fit is not None:
        summary["psd"] = psd_fit.summary()
        summary["psd"]["torque_noise_Nm"] = psd_fit.noise_std_Nm_
    else:
        summary["psd"] = {"error": result["psd_error"]}
    return summary


def parameter_table(result: dict[str, Any]) -> str:
    """Markdown table of parameters, units, values, standard errors and fit metrics."""
    fit = result["fit"]
    law = fit.law_
    lines = ["| parameter | unit | value | std. error | note |", "| --- | --- | --- | --- | --- |"]
    for parameter in law.parameters:
        name = parameter.name
        error = fit.std_errors_.get(name, math.nan)
        note = "fixed" if name in fit.fixed_ else ""
        if name in getattr(fit, "on_bounds_", {}):
            note = f"on its {fit.on_bounds_[name]} bound"
        error_text = "-" if math.isnan(error) else f"{error:.4g}"
        lines.append(f"| {name} | {parameter.unit} | {fit.params_[name]:.6g} | {error_text} | "
                     f"{note} |")
    psd_fit = result["psd_fit"]
    if psd_fit is not None:
        for name, value in psd_fit.params_.items():
            lines.append(f"| {name} (PSD) | | {value:.4g} | {psd_fit.std_errors_[name]:.3g} | |")
        note = "at its lower bound: no floor detected" if psd_fit.noise_at_bound_ else (
            "sensor noise; not part of the eta PSD")
        lines.append(f"| noise floor (PSD) | 1/Hz | {psd_fit.noise_psd_:.3g} | "
                     f"{psd_fit.noise_psd_std_error_:.3g} | {note} |")
        if psd_fit.noise_std_Nm_ is not None:
            lines.append(f"| torque noise | N m | {psd_fit.noise_std_Nm_:.3g} | | white, "
                         "equivalent at the sample rate |")
    lines += [
        "",
        "| metric | value |",
        "| --- | --- |",
        f"| fit RMSE [N m] | {fit.fit_rmse_Nm_:.4g} |",
        f"| preprocessing | {fit.smoothing_.describe()} |",
        "| fit coordinates | " + ", ".join(
            f"{name} = {value:.4g} +/- {fit.fit_std_errors_[name]:.2g}"
            for name, value in fit.fit_values_.items()) + " |",
        f"| condition number (fit coordinates) | {fit.condition_number_:.3g} |",
        f"| samples used / masked | {fit.n_samples_used_} / {fit.n_samples_masked_} |",
        f"| Ipopt status | {fit.ipopt_status_} |",
        f"| uncertainty | {fit.uncertainty_.method}, bandwidth {fit.uncertainty_.bandwidth} "
        f"samples, about {fit.uncertainty_.n_effective:.0f} independent samples |",
    ]
    if psd_fit is not None:
        lines.append(f"| PSD fit R2 (log-log) | {psd_fit.r2_loglog_:.3f} |")
        lines.append(f"| PSD band [Hz] | {psd_fit.band_[0]:.3g}-{psd_fit.band_[1]:.3g} |")
    for warning in [*result.get("warnings", []), *fit.warnings_]:
        lines.append(f"| warning | {warning} |")
    return "\n".join(lines)


def calibrate_cycles(
    data: Path | None,
    *,
    string: Path,
    targets: Path | None = None,
    start: Path | None = None,
    free: tuple[str, ...] | None = None,
    omega: float | None = None,
    cycle_starts: int = 6,
    duration: float = 400.0,
    steady_from: float = 150.0,
    progress: bool = False,
    record_smoothing_s: float = 0.0,
    search_range: float = 10.0,
    start_values: dict[str, float] | None = None,
    command: str | None = None,
    **law_options: Any,
) -> dict[str, Any]:
    """Cycle-level calibration (:class:`~drillid.identify.cyclefit.CycleFit`) of a record, of
    published cycle statistics, or of both.

    With a record (``data``): the law-level fit of :func:`calibrate_file` first (``law_options``
    go to it), then the cycle fit from its values, jointly with the slip samples' torque curve
    (:class:`~drillid.identify.cyclefit.TorqueCurve`); the targets are the record's complete
    cycles unless ``targets`` names a TOML file of statistics. Without a record: the statistics
    of ``targets`` alone, from the values of ``start`` (default the paper's printed set).

    Parameters
    ----------
    data
        Measurement file, or None with ``targets``.
    string
        The string file the record was measured on (the model simulated).
    targets
        Cycle targets TOML (:meth:`drillid.data.cycles.CycleTargets.from_toml`).
    start
        Parameter file to start from without a record (its PSD is carried over).
    free
        Names fitted (default :data:`~drillid.identify.cyclefit.DEFAULT_FREE`).
    omega
        Top speed [rad/s] of a record without a ``top_speed_rad_s`` column.
    cycle_starts, duration, steady_from, progress, search_range
        Passed to :class:`~drillid.identify.cyclefit.CycleFit` (``starts`` is the cycle fit's
        ``cycle_starts``; a ``starts`` among ``law_options`` is the law-level fit's).
    record_smoothing_s
        The moving average the record's sensor applied [s] (``smoothing_s`` of CycleFit).
    command
        The command line that ran the calibration (recorded in the parameter file).
    start_values
        Law values replacing the start's (the law-level fit's or ``start``'s) before the cycle
        fit, e.g. to start a twin experiment away from the answer.

    Returns
    -------
    dict
        ``cycle_fit`` (the fitted CycleFit), ``parameters`` (ModelParameters to write),
        ``law_result`` (the :func:`calibrate_file` result, or None), ``targets``.

    Raises
    ------
    ConfigError
        Without a record and without targets, or for an unknown parameter in ``free``.
    DataError
        When the record has too few complete cycles (the message says what to do).
    """

    from drillid import __version__
    from drillid.data.cycles import CycleTargets
    from drillid.data.preprocess import segment_cycles, segment_phases
    from drillid.identify.cyclefit import DEFAULT_FREE, CycleFit, TorqueCurve
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription

    if data is None and targets is None:
        raise ConfigError("a cycle-level calibration needs a record (DATA) or --targets "
                          "FILE.toml (published cycle statistics, e.g. "
                          "calibration/paper_field_cycles.toml)")
    string_description = StringDescription.from_toml(string)
    law_result = None
    curve = None
    if data is not None:
        if targets is None:
            _require_cycles(data, law_options)
        law_result = calibrate_file(data, string=string, **law_options)
        fit = law_result["fit"]
        prepared = fit.data_
        frame = law_result["measurements"].frame
        if omega is None:
            if "top_speed_rad_s" not in frame.columns:
                raise DataError(
                    f"{Path(data).name} has no top_speed_rad_s column: give the top speed the "
                    "record was drilled at with --omega (rad/s)"
                )
            omega = float(np.nanmean(frame["top_speed_rad_s"].to_numpy(dtype=float)))
        # The torque curve of the record as the law fit prepared it (its smoothed speed and
        # its stick threshold); the cycle statistics are the record's own, by the one
        # definition drillid compare shows too (drillid.data.cycles.record_cycles).
        phases = segment_phases(prepared.speed, prepared.threshold_rad_s, time=prepared.time)
        cycles = segment_cycles(prepared.time, prepared.speed, phases)
        if targets is None:
            cycle_targets = CycleTargets.from_record(_record_frame(law_result["measurements"]),
                                                     omega, source=str(Path(data)))
        curve = TorqueCurve.from_law_fit(fit, cycles)
        law, values = fit.law_, dict(fit.params_)
        psd = law_result["parameters"].psd
        base_metadata = dict(law_result["parameters"].metadata)
        std_errors = dict(law_result["parameters"].std_errors)
        string_description = law_result["parameters"].apply_to_string(string_description)
    else:
        start_parameters = (ModelParameters.read(start) if start is not None
                            else ModelParameters.paper())
        law, values, psd = start_parameters.law, dict(start_parameters.values), start_parameters.psd
        base_metadata, std_errors = {}, {}
        string_description = start_parameters.apply_to_string(string_description)
    if targets is not None:
        cycle_targets = CycleTargets.from_toml(targets)
        if omega is not None and abs(omega - cycle_targets.omega_rad_s) > 1e-9:
            raise ConfigError(f"--omega {omega} contradicts the targets' omega_rad_s "
                              f"{cycle_targets.omega_rad_s}; leave --omega out")
    values.update(start_values or {})
    cycle_fit = CycleFit(string_description, law, values, free=free or DEFAULT_FREE,
                         duration=duration, steady_from=steady_from, starts=cycle_starts,
                         progress=progress, smoothing_s=record_smoothing_s,
                         search_range=search_range).fit(cycle_targets, curve)
    summary = cycle_fit.summary()
    source_name = Path(data).name if data is not None else Path(targets).name
    description = (f"drillid calibrate --level cycles on {source_name} ({law.label}; fitted "
                   f"{', '.join(cycle_fit.free_)} to the cycle statistics"
                   + (" and the slip samples' torque curve" if curve is not None else "") + ")")
    if data is None:
        # Published statistics, no measurement: say so first, where a reader looks.
        description = ("RECONSTRUCTED from published cycle statistics, not measured and not "
                       f"the source's printed values; never a default. Targets: "
                       f"{cycle_targets.source}. " + description)
    metadata = {
        **base_metadata,
        "description": description,
        "drillid_version": __version__,
        "level": "cycles",
        "cycle_targets": cycle_targets.source,
        "cycle_free": list(cycle_fit.free_),
        "cycle_objective": cycle_fit.objective_,
        "cycle_start_objective": cycle_fit.start_objective_,
        "cycle_simulations": cycle_fit.n_simulations_,
        "cycle_step_s": cycle_fit.dt_ if cycle_fit.dt_ is not None else "scheme default",
        "cycle_step_rounds_s": [step for step in cycle_fit.step_rounds_ if step is not None],
        "cycle_ipopt_status": cycle_fit.ipopt_status_,
        "cycle_measured": dict(cycle_fit.cycles_measured_),
        "cycle_model": dict(cycle_fit.cycles_model_),
        "cycle_determined": dict(cycle_fit.determined_),
        "cycle_warnings": list(cycle_fit.warnings_),
    }
    if command is not None:
        metadata["command"] = command
    sources = {name: (f"drillid calibrate --level cycles on {source_name}"
                      if name in cycle_fit.values_ else
                      (law_result["parameters"].sources.get(name, "") if law_result else
                       f"start value ({'the paper' if start is None else Path(start).name})"))
               for name in law.parameters.names}
    for name in cycle_fit.values_:
        if name in std_errors:
            std_errors[name] = cycle_fit.std_errors_[name]
    string_table: dict[str, Any] = {"file": str(string)}
    if any(name.startswith("zeta") for name in cycle_fit.free_):
        string_table["damping_ratios"] = list(cycle_fit.string_.damping_ratios)
        string_table["damping_ratio_rest"] = cycle_fit.string_.damping_ratio_rest
    parameters = ModelParameters(law=law, values=cycle_fit.params_, std_errors=std_errors,
                                 psd=psd, sources=sources, metadata=metadata,
                                 string=string_table)
    if law_result is not None:
        summary["law"] = json_summary(law_result)
    return {"cycle_fit": cycle_fit, "parameters": parameters, "law_result": law_result,
            "targets": cycle_targets, "summary": summary}


def _record_frame(measurements: Any) -> Any:
    """The record's time, bit speed and torque as loaded, masked samples bridged (the input of
    its cycle statistics)."""
    import pandas as pd

    from drillid.data import fill_gaps

    frame = measurements.frame
    return pd.DataFrame({
        "time_s": frame["time_s"].to_numpy(dtype=float),
        **{name: fill_gaps(frame[name].to_numpy(dtype=float), measurements.valid_for(name))
           for name in ("bit_speed_rad_s", "torque_on_bit_Nm")},
    })


def _require_cycles(data: Path, law_options: dict[str, Any]) -> None:
    """Fail before the law-level fit (tens of seconds) when the record has no cycles to fit."""
    from drillid.data import load_measurements
    from drillid.data.cycles import MIN_CYCLES

    measurements = load_measurements(
        data, law_options.get("columns"), time_window=law_options.get("window"),
        resample_hz=law_options.get("resample_hz"), nan_policy="mask", min_cycles=0,
        check_units=law_options.get("check_units", True))
    cycles, threshold = count_cycles(measurements)
    if len(cycles) < MIN_CYCLES:
        raise DataError(
            f"{Path(data).name} has {len(cycles)} complete stick-slip cycle(s) (stick threshold "
            f"{threshold:.3g} rad/s); --level cycles fits the cycles, so it needs at least "
            f"{MIN_CYCLES}: use a longer record or window, --level law (the slip samples "
            "alone), or --targets FILE.toml with cycle statistics measured elsewhere"
        )


def cycle_table(result: dict[str, Any]) -> str:
    """Markdown tables of a :func:`calibrate_cycles` result: the cycles measured against the
    model, then the fitted parameters with what determines them."""
    fit = result["cycle_fit"]
    lines = ["| statistic | measured | model | error |", "| --- | --- | --- | --- |"]
    for name, value in fit.cycles_measured_.items():
        model = fit.cycles_model_[name]
        error = (model - value) / abs(value) if value else math.nan
        lines.append(f"| {name} | {value:.4g} | {model:.4g} | {100 * error:+.2f} % |")
    lines += ["", "| parameter | start | fitted | std. error | determined by |",
              "| --- | --- | --- | --- | --- |"]
    for name, value in fit.values_.items():
        carried = ", ".join(f"{k} {100 * v:.0f} %" for k, v in fit.determined_by_[name].items())
        note = "" if fit.determined_[name] else " (not separately determined)"
        lines.append(f"| {name} | {fit.start_[name]:.4g} | {value:.4g} | "
                     f"{fit.std_errors_[name]:.2g} | {carried}{note} |")
    lines += ["", f"objective {fit.objective_:.4g} (start {fit.start_objective_:.4g}), "
              f"{fit.n_simulations_} simulations, Ipopt: {fit.ipopt_status_}"]
    lines += [f"warning: {w}" for w in fit.warnings_]
    return "\n".join(lines)
