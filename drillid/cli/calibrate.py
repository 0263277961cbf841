"""``drillid calibrate``: fit the bit-rock law and the PSD of eta to a measurement file."""

from __future__ import annotations

import shlex
import sys
import tomllib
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
    parse_assignments,
    quick_option,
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
    return parse_assignments(text, "--fix")


def _parse_free(text: str | None) -> tuple[str, ...] | None:
    """``--free 'b2,b3,b5,zeta1'`` -> the names; None when not given."""
    if text is None:
        return None
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    if not names:
        raise ConfigError("--free is empty: name the parameters to fit, e.g. b2,b3,b5,zeta1")
    return names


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
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path), required=False)
@click.option("--level", type=click.Choice(["law", "cycles", "drive"]), default="law",
              show_default=True,
              help="'law': the law against the measured torque on slip samples. 'cycles': "
                   "then the chosen parameters (--free) so that the string simulated at the "
                   "record's top speed reproduces its stick-slip cycles (period, stick, slip, "
                   "gamma, torques), jointly with the slip samples' torque curve; needs "
                   "--string. 'drive': the top drive's PI gains and inertia from the record's "
                   "top speed and top torque; --out is then the string file (--string, default "
                   "the shipped one) with the fitted [top_drive] table.")
@click.option("--targets", "targets_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None,
              help="Cycle statistics TOML (values, uncertainties, sources) to fit instead of "
                   "the record's cycles, or without a record, e.g. "
                   "calibration/paper_field_cycles.toml (--level cycles).")
@click.option("--free", "free_text", default=None,
              help="Parameters the cycle level fits, e.g. 'b2,b3,b5,zeta1' (zetaN: damping "
                   "ratio of mode N); default b2,b3,b5.")
@click.option("--start", "start_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None,
              help="Parameter file the cycle level starts from without a record (default: "
                   "the paper's printed values).")
@click.option("--omega", type=float, default=None,
              help="Top speed [rad/s] of a record without a top_speed_rad_s column "
                   "(--level cycles).")
@click.option("--record-smoothing", "record_smoothing", type=click.FloatRange(min=0.0),
              default=0.0, show_default=True,
              help="Moving-average window [s] the record's sensor applied (see its data card); "
                   "the simulated cycles get the same before they are compared (--level "
                   "cycles).")
@click.option("--cycle-starts", "cycle_starts", type=click.IntRange(min=1), default=6,
              show_default=True, help="Starts of the cycle level (the given values and others "
                                      "within a factor of 3).")
@click.option("--search-range", "search_range", type=click.FloatRange(min=1.0, min_open=True),
              default=10.0, show_default=True,
              help="Largest factor a fitted value may move by from its start (--level cycles); "
                   "widen it when the fit warns that a value ended at the edge.")
@click.option("--duration", type=click.FloatRange(min=50.0), default=400.0, show_default=True,
              help="Simulated seconds per evaluation of the cycle level (the first 150 s are "
                   "the start-up transient).")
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
@click.option("--posterior", "posterior_draws", type=click.IntRange(min=20), default=None,
              help="Also draw N parameter sets from the posterior of the law's and the PSD's "
                   "parameters given the record (N >= 20; needs --posterior-out).")
@click.option("--posterior-out", "posterior_out",
              type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="File of the posterior draws, one row each, one column per parameter "
                   "(CSV or Parquet by the extension); read by robust-speed and robust-design "
                   "--posterior.")
@click.option("--posterior-method", "posterior_method",
              type=click.Choice(["auto", "laplace", "emcee"]), default="auto",
              show_default=True,
              help="'laplace': Gaussian in the fit's coordinates with the HAC covariance; "
                   "'emcee': ensemble sampler on the curvature-adjusted likelihood; 'auto': "
                   "Laplace unless its importance-sampling check (PSIS k > 0.7) fails.")
@click.option("--posterior-steps", "posterior_steps", type=click.IntRange(min=500),
              default=20000, show_default=True,
              help="Most sampler steps per walker for the law (the PSD's, whose likelihood "
                   "is far cheaper, three times as many); a chain stopped there is flagged "
                   "not converged.")
@out_file_option("Parameter file to write (TOML, read by simulate, sweep, ...).", required=True)
@report_option("Folder for figures and the summary table.")
@json_option()
@reports_errors
def calibrate(data: Path | None, level: str, targets_path: Path | None, free_text: str | None,
              start_path: Path | None, omega: float | None, record_smoothing: float,
              cycle_starts: int, search_range: float, duration: float,
              columns: str | None, law_name: str, effects: str,
              effect_files: tuple[Path, ...], string_path: Path | None,
              window: tuple[float, float] | None, resample_hz: float | None,
              lowpass_hz: float | None, target: str, uncertainty: str, fix: str | None,
              starts: int, min_cycles: int, out: Path, report_dir: Path | None,
              json_path: Path | None, posterior_draws: int | None = None,
              posterior_out: Path | None = None, posterior_method: str = "auto",
              posterior_steps: int = 20000,
              smoothing: str | float | None = "auto", unit_check: bool = True) -> None:
    """Calibrate the bit-rock law (and the PSD of eta) on the measurement file DATA.

    With --level cycles, also fit the string's stick-slip cycles (of DATA, or of published
    statistics given by --targets, with or without DATA).
    """
    effect_names = tuple(e.strip() for e in effects.split(",") if e.strip())
    law_options = dict(
        columns=columns, law=law_name, effects=effect_names, effect_files=effect_files,
        window=window, resample_hz=resample_hz, lowpass_hz=lowpass_hz,
        target=target, uncertainty=uncertainty, fixed=_parse_fixed(fix), starts=starts,
        min_cycles=min_cycles, smoothing=smoothing, check_units=unit_check,
    )
    if (posterior_draws is None) != (posterior_out is None):
        raise ConfigError("--posterior N and --posterior-out FILE go together: give both "
                          "(e.g. --posterior 500 --posterior-out draws.csv)")
    if posterior_out is not None and posterior_out.suffix.lower() not in (".csv", ".parquet"):
        raise ConfigError(f"--posterior-out {posterior_out}: the extension must be .csv or "
                          ".parquet")
    if posterior_draws is not None and level != "law":
        raise ConfigError("--posterior belongs to the law level (the posterior of the law's "
                          "and the PSD's parameters given the record): leave out --level")
    if level == "drive":
        _calibrate_drive(data, columns, window, resample_hz, string_path, out, json_path,
                         unit_check)
        return
    if level == "cycles":
        _calibrate_cycles(data, targets_path, free_text, start_path, omega, record_smoothing,
                          cycle_starts, search_range, duration, string_path, out, json_path,
                          law_options)
        return
    for option, value in (("--targets", targets_path), ("--free", free_text),
                          ("--start", start_path), ("--omega", omega)):
        if value is not None:
            raise ConfigError(f"{option} belongs to the cycle level: add --level cycles")
    if data is None:
        raise ConfigError("missing DATA: name the measurement file to calibrate on (or use "
                          "--level cycles --targets FILE.toml for published cycle statistics)")
    result = calibrate_file(data, string=string_path, **law_options)
    result["parameters"].write(out)
    posterior = predictive = None
    if posterior_draws is not None:
        posterior = _posterior(result, data, posterior_draws, posterior_method,
                               posterior_steps, posterior_out)
        if string_path is not None:
            from drillid.identify.predictive import predictive_check
            from drillid.model.string import StringDescription

            predictive = predictive_check(
                posterior.draws_, result["fit"].law_, StringDescription.from_toml(string_path),
                result["measurements"].frame)
    if json_path is not None:
        summary = json_summary(result)
        if posterior is not None:
            from drillid.identify.posterior import posterior_summary

            summary["posterior"] = {**posterior_summary(posterior),
                                    "file": str(posterior_out),
                                    "predictive_check": predictive}
        write_json(json_path, summary)
    if report_dir is not None:
        write_report(result, report_dir)
    click.echo(parameter_table(result))
    click.echo(f"wrote {out}")
    if posterior is not None:
        from drillid.identify.posterior import posterior_table

        click.echo("")
        click.echo(posterior_table(posterior))
        click.echo(f"wrote {posterior_out}")
        click.echo(_predictive_lines(predictive))
    for warning in result["warnings"] + (posterior.warnings_ if posterior is not None else []):
        click.echo(f"warning: {warning}")
    if result["psd_error"]:
        click.echo(f"PSD fit skipped: {result['psd_error']}")


def _predictive_lines(check: dict[str, Any] | None) -> str:
    """The posterior predictive check as text (or how to get it)."""
    if check is None:
        return ("posterior predictive check: give --string (the string the record was "
                "measured on) to compare the cycles simulated from the draws with the record's")
    lines = [f"posterior predictive check: {check['runs']} runs of {check['duration_s']:.0f} s "
             f"at {check['omega']:.3g} rad/s (the first {check['warmup_s']:.0f} s dropped)"
             + (f", {check['failed']} failed" if check["failed"] else "")]
    for name, entry in check["statistics"].items():
        if entry["simulated"] is None:
            lines.append(f"  {name:<16} record {entry['record']:.4g}: not judged (undefined)")
            continue
        low, middle, high = entry["simulated"]
        verdict = "bracketed" if entry["bracketed"] else "NOT bracketed"
        lines.append(f"  {name:<16} record {entry['record']:.4g}, simulated {middle:.4g} "
                     f"[{low:.4g}, {high:.4g}]: {verdict} (rank {entry['rank']:.2f})")
    return "\n".join(lines)


def _posterior(result: dict[str, Any], data: Path, n_draws: int, method: str, steps: int,
               out: Path) -> Any:
    """The posterior draws of a law-level calibration, written to ``out``."""
    from drillid.identify.posterior import Posterior

    if result["psd_fit"] is None:
        raise ConfigError(f"--posterior needs the PSD of eta, whose fit was skipped: "
                          f"{result['psd_error']}")
    posterior = Posterior(n_draws, method=method, max_steps=steps,  # type: ignore[arg-type]
                          progress=sys.stderr.isatty()).fit(result["fit"], result["psd_fit"],
                                                            source=Path(data).name)
    posterior.draws_.write(out)
    return posterior


def _calibrate_drive(data: Path | None, columns: str | None,
                     window: tuple[float, float] | None, resample_hz: float | None,
                     string_path: Path | None, out: Path, json_path: Path | None,
                     unit_check: bool = True) -> None:
    """``--level drive``: the PI drive fitted to the top speed and torque, as a string file."""
    from drillid.cli.common import DEFAULT_STRING
    from drillid.data.load import load_measurements
    from drillid.errors import DataError
    from drillid.identify.drivefit import TopDriveFit, require_columns
    from drillid.model.string import StringDescription

    if data is None:
        raise ConfigError("missing DATA: --level drive fits the record's top speed and top "
                          "torque; name the measurement file")
    source = string_path or DEFAULT_STRING
    string = StringDescription.from_toml(source)
    if not string.top_drive.clamped or "[top_drive]" in Path(source).read_text():
        raise ConfigError(f"{source} already has a [top_drive] table: give a string file "
                          "without one (the fitted drive is added to it)")
    # No stick-slip cycles are needed: the drive is fitted on every sample.
    measurements = load_measurements(data, columns, min_cycles=0, time_window=window,
                                     resample_hz=resample_hz, nan_policy="mask",
                                     check_units=unit_check)
    require_columns(measurements.frame.columns)
    keep = measurements.valid_for("top_speed_rad_s", "top_torque_Nm")
    if not keep.all():
        raise DataError(
            f"{int((~keep).sum())} samples of the top speed or top torque are masked "
            f"({', '.join(sorted(measurements.summary()['flags']))}); the drive fit integrates "
            "the speed, so it needs a contiguous record: choose a clean --window")
    fit = TopDriveFit().fit(measurements.frame)
    text = Path(source).read_text().rstrip() + (
        f"\n\n# Fitted by {_command_line()} on {Path(data).name}: {fit.describe()}\n"
        + fit.table())
    StringDescription.from_dict(tomllib.loads(text), source=str(out))  # the file reads back
    write_text_atomic(out, text)
    if json_path is not None:
        write_json(json_path, {
            "top_drive": {"name": "pi", "values": fit.params_, "std_errors": fit.std_errors_,
                          "set_speed_rad_s": fit.set_speed_, "r_squared": fit.r_squared_,
                          "residual_rms_Nm": fit.residual_rms_Nm_, "at_bound": fit.at_bound_},
            "data": str(data), "string": str(source)})
    click.echo(fit.describe())
    click.echo(f"wrote {out}")


def _command_line() -> str:
    """``drillid calibrate ...`` as typed; absolute paths by file name only (they name
    somebody's folders, not how the result was made)."""
    words = []
    for word in sys.argv[1:]:
        path = Path(word)
        words.append(path.name if path.is_absolute() else word)
    return "drillid " + " ".join(shlex.quote(word) for word in words)


def _calibrate_cycles(data: Path | None, targets_path: Path | None, free_text: str | None,
                      start_path: Path | None, omega: float | None, record_smoothing: float,
                      cycle_starts: int, search_range: float, duration: float,
                      string_path: Path | None, out: Path,
                      json_path: Path | None,
                      law_options: dict[str, Any]) -> None:
    """``--level cycles``: the cycle-level fit, its table, its files."""
    from drillid.identify.calibration import calibrate_cycles, cycle_table

    if string_path is None:
        raise ConfigError("--level cycles simulates the string the record was measured on: "
                          "give its file with --string (e.g. calibration/field_string.toml, "
                          "the paper's field string)")
    if data is None and (law_options["fixed"] is not None or law_options["effects"]):
        raise ConfigError("without DATA there is no law-level fit: leave out --fix and "
                          "--effects, or give the record")
    result = calibrate_cycles(
        data, string=string_path, targets=targets_path, start=start_path,
        free=_parse_free(free_text), omega=omega, duration=duration, progress=True,
        record_smoothing_s=record_smoothing, cycle_starts=cycle_starts,
        search_range=search_range, command=_command_line(),
        **(law_options if data is not None else {}))
    result["parameters"].write(out)
    if json_path is not None:
        write_json(json_path, result["summary"])
    if result["law_result"] is not None:
        click.echo(parameter_table(result["law_result"]))
        click.echo("")
    click.echo(cycle_table(result))
    click.echo(f"wrote {out}")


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


@click.command("identification-report")
@report_option("Documentation folder the page identification.md goes into (default: docs/ of "
               "the drillid checkout holding the working folder; required elsewhere).",
               aliases=("--docs",))
@quick_option("The compact cells (every level of every factor in three cells per regime) "
              "instead of one factor at a time.")
@reports_errors
def identification_report(report_dir: Path | None, quick: bool) -> None:
    """Run the default calibration on the independent generator's conventions matrix and write
    docs/identification.md (inside a drillid checkout: the generator is test code)."""
    from drillid.bench.identify import write_identification_page

    def progress(row: dict) -> None:
        click.echo(f"  {row['cell']}: curve {100 * row['curve_error']:.2f} %, slope "
                   f"{row['slope']:.2f}, floor {1 + row['floor_error']:.2f} x true "
                   f"({row['wall_s']:.0f} s)", err=True)

    page = write_identification_page(page_default(report_dir, "--report", "docs"), quick,
                                     progress)
    click.echo(f"wrote {page}")
