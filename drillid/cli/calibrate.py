"""``drillid calibrate``: fit the bit-rock law and the PSD of eta to a measurement file."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import click
import numpy as np

from drillid.cli.common import reports_errors, smoothing_option, string_option, write_json
from drillid.errors import ConfigError, DataError, FitError

logger = logging.getLogger(__name__)


def _parse_fixed(text: str | None) -> dict[str, float] | None:
    if text is None:
        return None
    fixed: dict[str, float] = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        if "=" not in item:
            raise ConfigError(f"--fix item {item!r} must look like NAME=VALUE (e.g. b1=938)")
        name, value = (part.strip() for part in item.split("=", 1))
        try:
            fixed[name] = float(value)
        except ValueError:
            raise ConfigError(f"--fix {name}: {value!r} is not a number") from None
    return fixed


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


def _cycle_statistics(cycles: Any) -> dict[str, float]:
    """Means of the complete cycles (period, slip, stick, peak speed)."""
    return {
        f"mean_{column}": float(cycles[column].mean())
        for column in ("period_s", "slip_s", "stick_s", "peak_speed_rad_s")
    }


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
) -> dict[str, Any]:
    """Load, fit law and PSD; return the pieces (used by the CLI and the lab report).

    ``min_cycles`` is the number of complete stick-slip cycles needed for the cycle-based
    outputs (the cycle statistics in the summary; the mean cycle of ``target="mean_cycle"``).
    With fewer, the slip-sample fit still runs (it needs no cycles): a warning says that the
    cycle-based outputs are skipped. ``target="mean_cycle"`` with too few cycles is an error.

    The PSD of eta is fitted with a white noise floor (:class:`~drillid.identify.psdfit.PSDFit`).
    Only its eta part is written as the parameter file's ``[psd]`` (what simulations use); the
    floor is recorded in the metadata (``torque_noise_Nm``, ``psd_noise_*``).
    """
    from drillid import __version__
    from drillid.data import load_measurements
    from drillid.identify.lawfit import LawFit
    from drillid.identify.psdfit import PSDFit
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
                                     nan_policy="mask", min_cycles=0)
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
        cycle_summary.update(_cycle_statistics(cycles))
    fit = LawFit(structure, fixed=fixed, starts=starts, target=target, uncertainty=uncertainty,
                 lowpass_hz=lowpass_hz, smoothing=smoothing).fit(measurements)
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
            psd_fit = PSDFit(f_max=psd_band_limit(lowpass_hz)).fit_series(
                fit.eta(), measurements.sample_rate_hz, valid=used,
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
        metadata.update(_psd_metadata(psd_fit))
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


def _psd_metadata(psd_fit: Any) -> dict[str, Any]:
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


def write_report(result: dict[str, Any], folder: Path) -> list[Path]:
    """Figures and a summary table (Markdown) into ``folder``."""
    from drillid.plots.calibration import write_calibration_figures

    fit = result["fit"]
    paths = write_calibration_figures(fit, folder, result["psd_fit"])
    table = folder / "summary.md"
    table.write_text(parameter_table(result) + "\n")
    return [*paths, table]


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


@click.command()
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--columns", default=None,
              help="Column mapping, e.g. 'time=T,bit_speed=W:rpm,torque_on_bit=TOB:N m'.")
@click.option("--law", "law_name", default="paper", show_default=True,
              help="Starting structure: 'paper' (with hysteresis) or 'base' (beta1 = 0).")
@click.option("--effects", default="", help="Extra effects, comma separated (registry names).")
@click.option("--effect-file", "effect_files", multiple=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Python file defining and registering a user effect (repeatable).")
@string_option(default=None, help="String description the parameters are meant for (recorded).")
@click.option("--window", default=None, help="Time window START:STOP [s] to calibrate on.")
@click.option("--resample", "resample_hz", type=float, default=None,
              help="Resample onto a uniform grid [Hz] (irregular records).")
@click.option("--lowpass", "lowpass_hz", type=float, default=None,
              help="Zero-phase low-pass of speed and torque before fitting [Hz].")
@click.option("--target", type=click.Choice(["slip", "mean_cycle"]), default="slip",
              show_default=True, help="Fit all slip samples or the mean cycle.")
@click.option("--uncertainty", type=click.Choice(["hac", "block_bootstrap"]), default="hac",
              show_default=True, help="Standard-error method.")
@click.option("--fix", "fix", default=None,
              help="Parameters held fixed, e.g. 'b1=938,beta2=10.6' (default: b1 fixed).")
@click.option("--starts", type=int, default=4, show_default=True, help="Number of starts.")
@click.option("--min-cycles", "min_cycles", type=click.IntRange(min=0), default=3,
              show_default=True,
              help="Complete stick-slip cycles needed for cycle-based outputs (cycle "
                   "statistics, --target mean_cycle). With fewer, the slip-sample fit (which "
                   "needs no cycles) still runs and a warning says the rest is skipped; "
                   "--target mean_cycle is then an error.")
@smoothing_option()
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Parameter file to write (TOML, read by simulate, sweep, ...).")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Folder for figures and the summary table.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Write a JSON summary here.")
@reports_errors
def calibrate(data, columns, law_name, effects, effect_files, string_path, window, resample_hz,
              lowpass_hz, target, uncertainty, fix, starts, min_cycles, out, report_dir,
              json_path, smoothing="auto"):
    """Calibrate the bit-rock law (and the PSD of eta) on the measurement file DATA."""
    from drillid.cli.common import parse_range

    span = None
    if window is not None:
        start, stop, _ = parse_range(window, "--window")
        span = (start, stop)
    effect_names = tuple(e.strip() for e in effects.split(",") if e.strip())
    result = calibrate_file(
        data, columns=columns, law=law_name, effects=effect_names, effect_files=effect_files,
        string=string_path, window=span, resample_hz=resample_hz, lowpass_hz=lowpass_hz,
        target=target, uncertainty=uncertainty, fixed=_parse_fixed(fix), starts=starts,
        min_cycles=min_cycles, smoothing=smoothing,
    )
    result["parameters"].write(out)
    if json_path is not None:
        write_json(json_path, json_summary(result))
    if report_dir is not None:
        write_report(result, report_dir)
    click.echo(parameter_table(result))
    click.echo(f"wrote {out}")
    for warning in result["warnings"]:
        click.echo(f"warning: {warning}")
    if result["psd_error"]:
        click.echo(f"PSD fit skipped: {result['psd_error']}")


@click.command("calibrate-lab-report")
@click.option("--data-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder of the lab record (default ../shared/data/lab_rig_real2018).")
@click.option("--docs", "docs_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Documentation folder (default: the repository's docs/).")
@reports_errors
def calibrate_lab_report(data_dir, docs_dir):
    """Calibrate the real lab-rig record and write docs/calibration-lab.md."""
    from drillid.cli.common import REPOSITORY_ROOT
    from drillid.reports.lab_calibration import write_lab_report

    folder = data_dir or REPOSITORY_ROOT.parent / "shared" / "data" / "lab_rig_real2018"
    if not (folder / "lab_rig_175.csv").is_file():
        raise DataError(f"lab record not found in {folder}; pass --data-dir")
    page = write_lab_report(folder, docs_dir or REPOSITORY_ROOT / "docs")
    click.echo(f"wrote {page}")
