"""``drillid diagnose``: which physical effect is the model missing? (and the lab report)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Any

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
                resample_hz: float | None = None, unit_check: bool = True):
    """Load a record for comparison or diagnosis (records without stick are allowed);
    ``unit_check`` is ``--unit-check/--no-unit-check``."""
    from drillid.data import load_measurements

    return load_measurements(data, columns, nan_policy="mask", min_cycles=0,
                             resample_hz=resample_hz, time_window=window,
                             check_units=unit_check)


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
@click.option("--discover", is_flag=True, default=False,
              help="Also look for what the residual depends on when the effect library does "
                   "not hold it: the residual budget, where the unexplained residual lives "
                   "(speed, acceleration, time, WOB, top speed, depth, torque level, the bit's "
                   "angle, the cycle's phase, a lag) and the form of the missing term "
                   "(docs/discovery.md).")
@click.option("--write-effect", "write_effect_path", default=None,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Write the discovered form as an effect module FILE.py (implies "
                   "--discover); load it with --effect-file FILE.py.")
@click.option("--effect-name", default="discovered", show_default=True,
              help="Registry name of the effect --write-effect writes.")
@click.option("--force", is_flag=True, default=False,
              help="Let --write-effect replace an existing file.")
@json_option("Output JSON file.", required=True)
@report_option("Folder for the Markdown report and figures.")
@reports_errors
def diagnose(data: Path, params: Path | None, law_name: str | None, effects: str | None,
             effect_files: tuple[Path, ...], columns: str | None,
             window: tuple[float, float] | None,
             resample_hz: float | None, lowpass_hz: float | None, n_folds: int,
             gap_s: float | None, string_path: Path | None, threshold: float, auto: bool,
             json_path: Path, report_dir: Path | None,
             smoothing: str | float | None = "auto", discover: bool = False,
             write_effect_path: Path | None = None, effect_name: str = "discovered",
             force: bool = False, unit_check: bool = True) -> None:
    """Score every applicable effect missing from the model by blocked cross-validation."""
    from drillid.diagnose.auto import AutoDiagnosis
    from drillid.diagnose.candidates import Diagnosis
    from drillid.diagnose.report import add_command
    from drillid.model.effects import get_effect, load_effect_file

    discover = discover or write_effect_path is not None
    if write_effect_path is not None:
        # Refused before any work, not after a minute of fitting.
        check_effect_target(write_effect_path, effect_name, force)
    for path in effect_files:
        load_effect_file(path)
    names = split_names(effects)
    for name in names or []:
        get_effect(name)  # unknown names fail before any work
    law, values = starting_model(params, law_name)
    record = load_record(data, columns, window, resample_hz, unit_check)
    options = {"n_folds": n_folds, "threshold": threshold, "lowpass_hz": lowpass_hz,
               "progress": True, "smoothing": smoothing}
    if string_path is not None:
        from drillid.model.string import StringDescription

        options["string"] = StringDescription.from_toml(string_path)
    command = "drillid " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if auto:
        run = AutoDiagnosis(law, values, effects=names, gap_s=gap_s, **options).fit(record)
        payload = run.to_dict()
        for line in auto_table(run):
            click.echo(line)
        click.echo(f"added: {', '.join(run.added_) or 'nothing'}; final model "
                   f"{run.final_law_.label}")
        found = None
        if discover:
            found = discovery_step(run.diagnoses_[-1], record, payload, str(data),
                                   write_effect_path, effect_name, force, command)
        write_json(json_path, payload)
        if report_dir is not None:
            from drillid.reports.diagnosis import write_auto_report

            page = write_auto_report(run, str(data), report_dir, discovery=found)
            click.echo(f"report: {page}")
        return
    diagnosis = Diagnosis(law, values=values, effects=names, gap_s=gap_s, **options).fit(record)
    payload = diagnosis.to_dict()
    echo_candidates(payload)
    found = None
    if discover:
        found = discovery_step(diagnosis, record, payload, str(data), write_effect_path,
                               effect_name, force, command)
    else:
        budget = diagnosis_budget(diagnosis, record)
        if budget is not None:
            payload["budget"] = budget.to_dict()
    write_json(json_path, payload)
    verdict = payload["verdict"]
    click.echo(f"verdict: {verdict}")
    if verdict:
        click.echo("add it: " + add_command(str(data), payload["model"]["effects"], verdict,
                                            None if string_path is None else str(string_path)))
    elif found is None and payload.get("budget", {}).get("excess"):
        click.echo("no library effect explains it, but " + payload["budget"]["sentence"])
    if report_dir is not None:
        from drillid.reports.diagnosis import write_diagnosis_report

        page = write_diagnosis_report(diagnosis, str(data), report_dir, discovery=found)
        click.echo(f"report: {page}")


def echo_candidates(payload: dict[str, Any]) -> None:
    """Print the baseline's and every candidate's cross-validated error (one line each)."""
    baseline = payload["model"]["law"]
    click.echo(f"model {baseline} (refitted on each fold): cross-validated RMSE "
               f"{payload['baseline']['cv_rmse_Nm']:.4g} N m")
    for note in payload["baseline"].get("notes", []):
        click.echo(f"  note: {note}")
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


def diagnosis_budget(diagnosis: Any, record: Any) -> Any:
    """The residual budget of the diagnosis's starting model (None when its noise model
    cannot be fitted: a record too short for a spectrum says nothing about the budget)."""
    from drillid.diagnose.discovery import budget_of, judged_record
    from drillid.errors import DrillidError

    try:
        return budget_of(judged_record(diagnosis), record.frame, diagnosis.law_,
                         diagnosis.baseline_["parameters"])
    except DrillidError as error:
        click.echo(f"residual budget skipped: {error}")
        return None


def check_effect_target(path: Path, name: str, force: bool) -> None:
    """Refuse a --write-effect target before any work: an existing file without --force, a
    name that is not an identifier or is a library effect's."""
    from drillid.diagnose.discovery.writer import check_name

    if path.suffix != ".py":
        raise click.BadParameter(f"{path}: an effect module is a Python file; give a name "
                                 "ending in .py", param_hint="--write-effect")
    if path.exists() and not force:
        raise click.BadParameter(f"{path} exists; choose another file or give --force to "
                                 "replace it", param_hint="--write-effect")
    try:
        check_name(name)
    except Exception as error:  # the library's message names the fix
        raise click.BadParameter(str(error), param_hint="--effect-name") from None


def discovery_step(diagnosis: Any, record: Any, payload: dict[str, Any], data: str,
                   write_effect_path: Path | None, effect_name: str, force: bool,
                   command: str) -> Any:
    """Run the discovery on a fitted diagnosis, print it, add it to the JSON payload and
    write the effect module when asked."""
    from drillid.diagnose.discovery import discover_diagnosis, write_effect
    from drillid.model.effects import load_effect_file

    click.echo(f"discovery on model {diagnosis.law_.label} (what the library may not hold):")
    found = discover_diagnosis(diagnosis, record)
    payload["discovery"] = found.to_dict()
    payload["budget"] = found.budget_.to_dict()
    for line in found.lines():
        click.echo(f"  {line}")
    if write_effect_path is not None:
        if found.form_.empty:
            click.echo("  no effect written: the discovery selected no term")
            payload["discovery"]["written_effect"] = None
        else:
            path = write_effect(found.form_, found.findings_, write_effect_path,
                                name=effect_name, command=command, record=data, force=force)
            found.written_effect_ = {"file": str(path), "name": effect_name}
            payload["discovery"]["written_effect"] = found.written_effect_
            click.echo(f"  wrote the effect {effect_name!r} to {path}")
            # Scored at once beside the library's candidates (the same folds and rule), so the
            # user sees the error fall with the same numbers as for a library effect.
            load_effect_file(path)
            candidate = diagnosis.add_candidate(effect_name, record)
            payload.update({k: v for k, v in diagnosis.to_dict().items()
                            if k in ("candidates", "verdict")})
            click.echo(f"  model {diagnosis.law_.label} + {effect_name}: cross-validated RMSE "
                       f"{candidate['cv_rmse_Nm']:.4g} N m (baseline "
                       f"{diagnosis.baseline_['cv_rmse_Nm']:.4g}), improvement "
                       f"{candidate['improvement']:+.1%}, {candidate['folds_improved']}/"
                       f"{candidate['n_folds']} folds, significant={candidate['significant']}, "
                       f"identifiable={candidate['identifiable']}")
            click.echo(f"  again later: drillid diagnose {data} --law {_law_option(diagnosis)} "
                       f"--effect-file {path} --effects {effect_name} --json OUT")
    return found


def _law_option(diagnosis: Any) -> str:
    from drillid.model.law import LAWS

    effects = diagnosis.law_.effect_names
    return "paper" if set(LAWS["paper"]) <= set(effects) else "base"


def auto_table(run: Any) -> list[str]:
    """The --auto steps as an aligned table: the model, its cross-validated error with the
    fold spread, the in-sample error, the best candidate of the step and what was added."""
    rows = [["step", "model", "CV RMSE [N m]", "folds min-max", "in-sample", "best candidate",
             "adds"]]
    for index, (step, diagnosis) in enumerate(zip(run.steps_, run.diagnoses_, strict=True)):
        folds = step.fold_rmse_Nm
        best = diagnosis.candidates_[0] if diagnosis.candidates_ else None
        candidate = (f"{best['effect']} {best['improvement']:+.1%}" if best is not None
                     else "-")
        rows.append([str(index), step.label, f"{step.cv_rmse_Nm:.4g}",
                     f"{min(folds):.4g}-{max(folds):.4g}", f"{step.fit_rmse_Nm:.4g}", candidate,
                     step.added or "-"])
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return ["  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True))
            .rstrip() for row in rows]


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


@click.command("discovery-report")
@report_option("Documentation folder the page discovery.md, its figures (figures/discovery/) "
               "and the written effect (examples/) go into (default: docs/ of the drillid "
               "checkout holding the working folder; required elsewhere).", aliases=("--docs",))
@quick_option("The record's first 300 s and three folds (for tests).")
@reports_errors
def discovery_report(report_dir: Path | None, quick: bool) -> None:
    """Run the open-world loop on the shipped record and write docs/discovery.md."""
    from drillid.reports.discovery_page import write_discovery_page

    page = write_discovery_page(page_default(report_dir, "--report", "docs"), quick=quick)
    click.echo(f"wrote {page}")
