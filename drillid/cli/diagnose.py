"""``drillid diagnose``: which physical effect is the model missing? (and the lab report)."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    effect_file_option,
    json_option,
    lab_data_folder,
    lab_data_option,
    page_default,
    quick_option,
    record_options,
    report_option,
    reports_errors,
    string_option,
    write_json,
)


def load_record(data: Path, columns: str | None, window: tuple[float, float] | None = None,
                resample_hz: float | None = None):
    """Load a record for comparison or diagnosis (records without stick are allowed)."""
    from drillid.data import load_measurements

    return load_measurements(data, columns, nan_policy="mask", min_cycles=0,
                             resample_hz=resample_hz, time_window=window)


def split_names(text: str | None) -> list[str] | None:
    """``"a, b,"`` -> ["a", "b"]; None when the option was not given."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    return names


def starting_model(params: Path | None, law_name: str | None):
    """(law, values) from exactly one of --params and --law."""
    from drillid.model.law import BitRockLaw
    from drillid.model.params_io import ModelParameters

    if (params is None) == (law_name is None):
        raise click.UsageError(
            "give exactly one of --params FILE (start from a calibrated model) or --law "
            "base|paper (fit that structure to the data first)"
        )
    if params is not None:
        parameters = ModelParameters.read(params)
        return parameters.law, dict(parameters.values)
    return BitRockLaw.named(law_name), None


@click.command()
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--params", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Calibrated parameter file to start from.")
@click.option("--law", "law_name", default=None,
              help="Starting structure fitted to DATA first: base or paper.")
@click.option("--effects", default=None,
              help="Candidate effects, comma separated (default: every applicable one).")
@effect_file_option()
@record_options(lowpass_help="Zero-phase low-pass of speed and torque [Hz] (the UFRJ authors "
                             "use 10).")
@click.option("--folds", "n_folds", type=click.IntRange(min=2), default=5, show_default=True,
              help="Contiguous time blocks of the cross-validation (at least 2: each block is "
                   "predicted by a fit on the others).")
@click.option("--gap", "gap_s", type=float, default=None,
              help="Gap between test block and training samples [s] (default: from the "
                   "residual correlation time).")
@string_option(default=None, help="String that made the record (e.g. calibration/"
              "field_string.toml): dynamic-level effects (top_drive) are then scored on "
              "simulations of it. Default: not scored.")
@click.option("--threshold", type=float, default=0.02, show_default=True,
              help="Fraction of the CV mean-square error an effect must remove.")
@click.option("--auto", "auto", is_flag=True, default=False,
              help="Add significant effects one at a time until none is left.")
@json_option("Output JSON file.", required=True)
@report_option("Folder for the Markdown report and figures.")
@reports_errors
def diagnose(data: Path, params: Path | None, law_name: str | None, effects: str | None,
             effect_files: tuple[Path, ...], columns: str | None,
             window: tuple[float, float] | None,
             resample_hz: float | None, lowpass_hz: float | None, n_folds: int,
             gap_s: float | None, string_path: Path | None, threshold: float, auto: bool,
             json_path: Path, report_dir: Path | None,
             smoothing: str | float | None = "auto") -> None:
    """Score every applicable effect missing from the model by blocked cross-validation."""
    from drillid.diagnose.auto import AutoDiagnosis
    from drillid.diagnose.candidates import Diagnosis
    from drillid.diagnose.report import add_command
    from drillid.model.effects import get_effect, load_effect_file

    for path in effect_files:
        load_effect_file(path)
    names = split_names(effects)
    for name in names or []:
        get_effect(name)  # unknown names fail before any work
    law, values = starting_model(params, law_name)
    record = load_record(data, columns, window, resample_hz)
    options = {"n_folds": n_folds, "threshold": threshold, "lowpass_hz": lowpass_hz,
               "progress": True, "smoothing": smoothing}
    if string_path is not None:
        from drillid.model.string import StringDescription

        options["string"] = StringDescription.from_toml(string_path)
    if auto:
        run = AutoDiagnosis(law, values, effects=names, gap_s=gap_s, **options).fit(record)
        payload = run.to_dict()
        write_json(json_path, payload)
        click.echo(run.table().to_string(index=False))
        click.echo(f"added: {', '.join(run.added_) or 'nothing'}; final model "
                   f"{run.final_law_.label}")
        if report_dir is not None:
            from drillid.reports.diagnosis import write_auto_report

            page = write_auto_report(run, str(data), report_dir)
            click.echo(f"report: {page}")
        return
    diagnosis = Diagnosis(law, values=values, effects=names, gap_s=gap_s, **options).fit(record)
    payload = diagnosis.to_dict()
    write_json(json_path, payload)
    baseline = payload["model"]["law"]
    click.echo(f"model {baseline} (refitted on each fold): cross-validated RMSE "
               f"{payload['baseline']['cv_rmse_Nm']:.4g} N m")
    for c in payload["candidates"]:
        click.echo(f"  model {baseline} + {c['effect']:18s} cross-validated RMSE "
                   f"{c['cv_rmse_Nm']:.4g} N m, improvement {c['improvement']:+.1%}, "
                   f"{c['folds_improved']}/{c['n_folds']} folds, significant={c['significant']}"
                   f", identifiable={c['identifiable']}")
        cycles = c.get("dynamic", {}).get("cycle_statistics")
        if cycles and cycles["n_scored_statistics"]:
            click.echo(f"    cycle statistics (string level, not a test): mean error "
                       f"{cycles['mean_abs_relative_error_without']:.1%} with the model's "
                       f"drive, {cycles['mean_abs_relative_error_with']:.1%} with "
                       f"{c['effect']}")
        drive_fit = c.get("dynamic", {}).get("drive_fit")
        if drive_fit:
            click.echo("    " + (drive_fit["description"] if drive_fit["fitted"] else
                                 f"drive fit not possible: {drive_fit['reason']}"))
        for channel, line in c.get("dynamic", {}).get("spectral_lines", {}).items():
            # The spectral test can find an oscillating drive the slow-speed score misses.
            if line["found"]:
                click.echo(f"    found by the harmonic F-test: a line in {channel} at "
                           f"{line['frequency_hz']:.4g} Hz (period {line['period_s']:.3g} s), "
                           f"amplitude {line['relative_amplitude']:.1%} of the mean, F = "
                           f"{line['f_statistic']:.4g} (threshold {line['f_threshold']:.3g})")
    verdict = payload["verdict"]
    click.echo(f"verdict: {verdict}")
    if verdict:
        click.echo("add it: " + add_command(str(data), payload["model"]["effects"], verdict,
                                            None if string_path is None else str(string_path)))
    if report_dir is not None:
        from drillid.reports.diagnosis import write_diagnosis_report

        page = write_diagnosis_report(diagnosis, str(data), report_dir)
        click.echo(f"report: {page}")


@click.command("diagnose-lab-report")
@lab_data_option()
@report_option("Documentation folder the page diagnosis-lab.md and its figures/ go into "
               "(default: docs/ of the drillid checkout holding the working folder; required "
               "elsewhere).", aliases=("--docs",))
@quick_option("Fewer folds and a shorter window (for tests).")
@reports_errors
def diagnose_lab_report(data_dir: Path | None, report_dir: Path | None, quick: bool) -> None:
    """Run the whole diagnosis loop on the real lab record and write docs/diagnosis-lab.md."""
    from drillid.reports.lab_diagnosis import write_report

    folder = lab_data_folder(data_dir)
    path = write_report(folder, page_default(report_dir, "--report", "docs"), quick=quick)
    click.echo(f"wrote {path}")
