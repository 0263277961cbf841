"""``drillid calibrate``: fit the bit-rock law and the PSD of eta to a measurement file."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import click

from drillid.cli.common import reports_errors, string_option, write_json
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
) -> dict[str, Any]:
    """Load, fit law and PSD; return the pieces (used by the CLI and the lab report)."""
    from drillid import __version__
    from drillid.data import fill_gaps, load_measurements
    from drillid.identify.lawfit import LawFit
    from drillid.identify.psdfit import PSDFit
    from drillid.model.effects import load_effect_file
    from drillid.model.law import BitRockLaw
    from drillid.model.params_io import ModelParameters

    for path in effect_files:
        load_effect_file(path)
    structure = BitRockLaw.named(law, effects)  # clear errors for unknown law or effect
    measurements = load_measurements(data, columns, time_window=window, resample_hz=resample_hz,
                                     nan_policy="mask", min_cycles=min_cycles)
    fit = LawFit(structure, fixed=fixed, starts=starts, target=target, uncertainty=uncertainty,
                 lowpass_hz=lowpass_hz).fit(measurements)
    psd_fit, psd_error = None, None
    if psd:
        # eta is defined only where the law sets the torque (slip); stick gaps are bridged by
        # linear interpolation so that Welch sees a uniform series (lowers the PSD a little at
        # frequencies above 1 / stick duration; see docs/calibration.md).
        eta = fit.eta()
        try:
            filled = fill_gaps(eta, fit.data_.used)
            psd_fit = PSDFit().fit_series(filled, measurements.sample_rate_hz)
        except (DataError, FitError) as error:
            psd_error = str(error)
            logger.warning("PSD fit skipped: %s", error)
    summary = fit.summary()
    metadata = {
        "description": f"drillid calibrate on {Path(data).name} ({structure.label}, "
                       f"target {target}, {uncertainty} standard errors)",
        "data_file": str(measurements.source),
        "data_sha256": measurements.sha256,
        "drillid_version": __version__,
        "time_window_s": list(window) if window else "whole record",
        "lowpass_hz": lowpass_hz if lowpass_hz is not None else "none",
        "fit_rmse_Nm": summary["fit_rmse_Nm"],
        "n_samples_used": summary["n_samples_used"],
        "n_samples_masked": summary["n_samples_masked"],
        "ipopt_status": summary["ipopt_status"],
        "uncertainty": summary["uncertainty"],
        "fixed": sorted(summary["fixed"]),
        "warnings": summary["warnings"],
    }
    if psd_fit is not None:
        metadata["psd_r2_loglog"] = psd_fit.r2_loglog_
        metadata["psd_std_errors"] = dict(psd_fit.std_errors_)
    if psd_error is not None:
        metadata["psd_error"] = psd_error
    sources = {name: ("fixed (not fitted)" if name in summary["fixed"]
                      else f"drillid calibrate on {Path(data).name}")
               for name in structure.parameters.names}
    string_table = {"file": str(string)} if string is not None else {}
    parameters = ModelParameters(
        law=structure, values=fit.params_,
        std_errors={k: v for k, v in fit.std_errors_.items() if not math.isnan(v)},
        psd=psd_fit.model_ if psd_fit is not None else None, sources=sources,
        metadata=metadata, string=string_table,
    )
    return {"measurements": measurements, "fit": fit, "psd_fit": psd_fit,
            "psd_error": psd_error, "parameters": parameters, "summary": summary}


def json_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The JSON summary written by ``--json``."""
    summary = dict(result["summary"])
    measurements = result["measurements"]
    summary["data_file"] = str(measurements.source)
    summary["data_sha256"] = measurements.sha256
    psd_fit = result["psd_fit"]
    if psd_fit is not None:
        summary["psd"] = {"parameters": psd_fit.params_, "std_errors": psd_fit.std_errors_,
                          "r2_loglog": psd_fit.r2_loglog_, "ipopt_status": psd_fit.ipopt_status_}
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
        error_text = "-" if math.isnan(error) else f"{error:.4g}"
        lines.append(f"| {name} | {parameter.unit} | {fit.params_[name]:.6g} | {error_text} | "
                     f"{note} |")
    psd_fit = result["psd_fit"]
    if psd_fit is not None:
        for name, value in psd_fit.params_.items():
            lines.append(f"| {name} (PSD) | | {value:.4g} | {psd_fit.std_errors_[name]:.3g} | |")
    lines += [
        "",
        "| metric | value |",
        "| --- | --- |",
        f"| fit RMSE [N m] | {fit.fit_rmse_Nm_:.4g} |",
        f"| samples used / masked | {fit.n_samples_used_} / {fit.n_samples_masked_} |",
        f"| Ipopt status | {fit.ipopt_status_} |",
        f"| uncertainty | {fit.uncertainty_.method}, bandwidth {fit.uncertainty_.bandwidth} "
        f"samples, about {fit.uncertainty_.n_effective:.0f} independent samples |",
    ]
    if psd_fit is not None:
        lines.append(f"| PSD fit R2 (log-log) | {psd_fit.r2_loglog_:.3f} |")
    for warning in fit.warnings_:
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
              help="Complete stick-slip cycles the record must hold (0: no check, for records "
                   "without full stick; the slip-sample fit does not need cycles).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Parameter file to write (TOML, read by simulate, sweep, ...).")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Folder for figures and the summary table.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Write a JSON summary here.")
@reports_errors
def calibrate(data, columns, law_name, effects, effect_files, string_path, window, resample_hz,
              lowpass_hz, target, uncertainty, fix, starts, min_cycles, out, report_dir,
              json_path):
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
        min_cycles=min_cycles,
    )
    result["parameters"].write(out)
    if json_path is not None:
        write_json(json_path, json_summary(result))
    if report_dir is not None:
        write_report(result, report_dir)
    click.echo(parameter_table(result))
    click.echo(f"wrote {out}")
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
