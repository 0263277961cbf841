"""``drillid calibrate``: fit the bit-rock law and the PSD of eta to a measurement file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from drillid.cli.common import (
    effect_file_option,
    json_option,
    lab_data_folder,
    lab_data_option,
    out_file_option,
    page_default,
    record_options,
    report_option,
    reports_errors,
    string_option,
    write_json,
)
from drillid.errors import ConfigError
from drillid.identify.calibration import calibrate_file, json_summary, parameter_table
from drillid.serialize import write_text_atomic


def _parse_fixed(text: str | None) -> dict[str, float] | None:
    """``--fix 'b1=938,beta2=10.6'`` -> {"b1": 938.0, "beta2": 10.6}; None when not given."""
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


def write_report(result: dict[str, Any], folder: Path) -> list[Path]:
    """Figures and a summary table (Markdown) of a :func:`calibrate_file` result into ``folder``.

    Returns
    -------
    list of Path
        The files written.
    """
    from drillid.plots.calibration import write_calibration_figures

    fit = result["fit"]
    paths = write_calibration_figures(fit, folder, result["psd_fit"])
    table = write_text_atomic(folder / "summary.md", parameter_table(result) + "\n")
    return [*paths, table]


@click.command()
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path))
@record_options(columns_help="Column mapping, e.g. "
                "'time=T,bit_speed=W:rpm,torque_on_bit=TOB:N m'.",
                window_help="Time window START:STOP [s] to calibrate on.")
@click.option("--law", "law_name", default="paper", show_default=True,
              help="Starting structure: 'paper' (with hysteresis) or 'base' (beta1 = 0).")
@click.option("--effects", default="", help="Extra effects, comma separated (registry names).")
@effect_file_option()
@string_option(default=None, help="String description the parameters are meant for (recorded).")
@click.option("--target", type=click.Choice(["slip", "mean_cycle"]), default="slip",
              show_default=True, help="Fit all slip samples or the mean cycle.")
@click.option("--uncertainty", type=click.Choice(["hac", "block_bootstrap"]), default="hac",
              show_default=True, help="Standard-error method.")
@click.option("--fix", "fix", default=None,
              help="Parameters held fixed, e.g. 'b1=938,beta2=10.6' (default: b1 fixed).")
@click.option("--starts", type=click.IntRange(min=1), default=4, show_default=True,
              help="Number of starts.")
@click.option("--min-cycles", "min_cycles", type=click.IntRange(min=0), default=3,
              show_default=True,
              help="Complete stick-slip cycles needed for cycle-based outputs (cycle "
                   "statistics, --target mean_cycle). With fewer, the slip-sample fit (which "
                   "needs no cycles) still runs and a warning says the rest is skipped; "
                   "--target mean_cycle is then an error.")
@out_file_option("Parameter file to write (TOML, read by simulate, sweep, ...).", required=True)
@report_option("Folder for figures and the summary table.")
@json_option()
@reports_errors
def calibrate(data: Path, columns: str | None, law_name: str, effects: str,
              effect_files: tuple[Path, ...], string_path: Path | None,
              window: tuple[float, float] | None, resample_hz: float | None,
              lowpass_hz: float | None, target: str, uncertainty: str, fix: str | None,
              starts: int, min_cycles: int, out: Path, report_dir: Path | None,
              json_path: Path | None, smoothing: str | float | None = "auto") -> None:
    """Calibrate the bit-rock law (and the PSD of eta) on the measurement file DATA."""
    effect_names = tuple(e.strip() for e in effects.split(",") if e.strip())
    result = calibrate_file(
        data, columns=columns, law=law_name, effects=effect_names, effect_files=effect_files,
        string=string_path, window=window, resample_hz=resample_hz, lowpass_hz=lowpass_hz,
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
@lab_data_option()
@report_option("Documentation folder the page calibration-lab.md and its figures/ go into "
               "(default: docs/ of the drillid checkout holding the working folder; required "
               "elsewhere).", aliases=("--docs",))
@reports_errors
def calibrate_lab_report(data_dir: Path | None, report_dir: Path | None) -> None:
    """Calibrate the real lab-rig record and write docs/calibration-lab.md."""
    from drillid.reports.lab_calibration import write_lab_report

    folder = lab_data_folder(data_dir)
    page = write_lab_report(folder, page_default(report_dir, "--report", "docs"))
    click.echo(f"wrote {page}")
