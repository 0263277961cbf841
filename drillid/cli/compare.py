"""``drillid compare``: the model against measurements, where it fails, and how badly.

Two models are behind the errors of a comparison, and every printed line names its model: the
parameter file's values as given (``rmse_Nm``, judged on every slip sample) and the same
structure refitted to this record (``refit_rmse_Nm`` in-sample, ``cv_rmse_Nm`` on held-out
blocks). ``drillid demo`` prints the same lines through :func:`echo_law_errors` and
:func:`echo_where_it_fails`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from drillid.cli.common import (
    DEFAULT_STRING,
    check_output_file,
    effect_file_option,
    json_option,
    params_option,
    record_options,
    report_option,
    reports_errors,
    string_option,
    write_json,
)


def echo_law_errors(label: str, metrics: dict[str, Any], prefix: str = "") -> None:
    """Print the errors of ``compare_law`` metrics, each line naming the model it belongs to.

    Parameters
    ----------
    label
        The law's label (``BitRockLaw.label``).
    metrics
        :attr:`LawComparison.metrics`.
    prefix
        Put before the model's name (e.g. ``"after: "``).
    """
    click.echo(f"{prefix}model {label}, values as given: RMSE {metrics['rmse_Nm']:.4g} N m "
               f"(normalised {metrics['nrmse']:.3g}) on {metrics['n_used']} slip samples")
    if metrics.get("cv_fold_rmse_Nm"):
        click.echo(f"{prefix}model {label}, refitted to this record: in-sample RMSE "
                   f"{metrics['refit_rmse_Nm']:.4g} N m, cross-validated RMSE "
                   f"{metrics['cv_rmse_Nm']:.4g} N m ({metrics['cv_n_folds']} blocks)")


def where_it_fails(comparison: Any, psd: Any, label: str,
                   metadata: dict[str, Any] | None = None) -> tuple[Any, list[str]]:
    """Residual maps of a comparison and the sentences saying where the model fails (printed).

    Parameters
    ----------
    comparison
        A :class:`~drillid.diagnose.compare.LawComparison`.
    psd
        The PSD of eta of the parameter file (None without one): it sets what counts as a
        residual larger than the noise.
    label
        The model's name, printed in the heading.
    metadata
        The parameter file's ``[source]`` metadata: its ``torque_noise_Nm`` (a calibration's)
        is the residual budget's white noise.

    Returns
    -------
    tuple
        (the residual maps, with the residual budget under ``"budget"``, the sentences).
    """
    from drillid.diagnose.residuals import residual_maps, summarize

    maps = residual_maps(comparison, psd)
    maps["budget"] = comparison_budget(comparison, psd, metadata or {})
    sentences = summarize(maps, maps["budget"])
    echo_where_it_fails(label, sentences)
    return maps, sentences


def comparison_budget(comparison: Any, psd: Any, metadata: dict[str, Any]) -> Any:
    """The residual budget of a comparison against the parameter file's noise model (its PSD
    and torque noise; either fitted to the residual when the file lacks it). None when no noise
    model can be made (a record too short for a spectrum)."""
    import numpy as np

    from drillid.diagnose.discovery import NoiseModel, budget_of
    from drillid.errors import DrillidError

    prepared = comparison.prepared
    model = comparison.predictions["torque_model_Nm"].to_numpy()
    residual = np.where(prepared.used, prepared.torque - model, np.nan)
    try:
        noise = NoiseModel.from_parameters(psd, metadata, residual, model, prepared.used,
                                           prepared.sample_rate_hz)
        return budget_of(prepared, comparison.predictions, comparison.law, comparison.values,
                         noise)
    except DrillidError as error:
        click.echo(f"residual budget skipped: {error}")
        return None


def echo_where_it_fails(label: str, sentences: list[str]) -> None:
    """Print the "where it fails" sentences of the model ``label``."""
    click.echo(f"where {label} fails:")
    for sentence in sentences:
        click.echo(f"  - {sentence}")


#: Keys of a ``dynamic_comparison`` result that go to the JSON payload.
DYNAMIC_KEYS = ("drive", "omega_rad_s", "stick_threshold_rad_s", "measured", "simulated",
                "relative_errors", "mean_abs_relative_error", "n_scored_statistics")


def dynamic_payload(label: str, result: dict[str, Any]) -> dict[str, Any]:
    """The JSON part of a :func:`~drillid.diagnose.compare.dynamic_comparison` result."""
    return {"model": label, **{k: result[k] for k in DYNAMIC_KEYS if k in result}}


def _value(value: float) -> str:
    return f"{value:.4g}" if math.isfinite(value) else "n/a"


def _error(value: float) -> str:
    return f"{100 * value:+.1f} %" if math.isfinite(value) else "n/a"


def dynamic_table(models: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """The lines of the string-level table: statistic | measured | each model (error %).

    Parameters
    ----------
    models
        ``(column heading, dynamic_comparison result)`` pairs, all on the same record (the
        measured column is the first's). One model: columns ``model`` and ``error``; several:
        one ``heading (error %)`` column each.
    """
    from drillid.diagnose.dynamic import UNSCORED

    measured = models[0][1]["measured"]
    single = len(models) == 1
    header = ["statistic", "measured"] + (["model", "error"] if single else
                                          [f"{name} (error %)" for name, _ in models])
    rows = [header]
    for key, value in measured.items():
        row = [key, _value(value)]
        for _, result in models:
            simulated = _value(result["simulated"][key])
            error = result["relative_errors"][key]
            shown = "not scored" if key in UNSCORED else _error(error)
            if single:
                row += [simulated, shown]
            else:
                row.append(simulated if simulated == shown == "n/a" else f"{simulated} ({shown})")
        rows.append(row)
    mean = ["mean |error|", ""]
    for _, result in models:
        text = (f"{_error(result['mean_abs_relative_error']).lstrip('+')} over "
                f"{result['n_scored_statistics']}")
        mean += ["", text] if single else [text]
    rows.append(mean)
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    return ["  " + "  ".join(cell.ljust(w) if i == 0 else cell.rjust(w)
                             for i, (cell, w) in enumerate(zip(row, widths, strict=True)))
            for row in rows]


def echo_dynamic_level(models: Sequence[tuple[str, str, dict[str, Any]]]) -> None:
    """Print the string level of one model (measured | model | error) or of a before and an
    after model (measured | before (error %) | after (error %)).

    Parameters
    ----------
    models
        ``(role, law label, dynamic_comparison result)``; the role (``before``, ``after``)
        heads the model's column when there are several.
    """
    drive = models[0][2]["drive"]
    if len(models) == 1:
        click.echo(f"dynamic level, model {models[0][1]} on the string driven by the {drive} "
                   "top speed: cycle statistics, measured vs simulated")
    else:
        click.echo(f"dynamic level, the string driven by the {drive} top speed: cycle "
                   "statistics, measured vs simulated by "
                   + ", ".join(f"{role} = model {label}" for role, label, _ in models))
    for line in dynamic_table([(role, result) for role, _, result in models]):
        click.echo(line)
    click.echo("  (error: (simulated - measured) / |measured|; the mean is over the statistics "
               "both have, n/a where the series has no complete stick-slip cycle)")


def _metrics(comparison: Any) -> dict[str, Any]:
    """The metrics without the refitted values (a dict of parameters, not a metric)."""
    return {k: v for k, v in comparison.metrics.items() if k != "refit_values"}


@click.command()
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path))
@params_option(help="Calibrated parameter file.")
@click.option("--after", "after_params", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="A second parameter file to show before/after.")
@record_options(resample=False)
@effect_file_option()
@string_option(default=None, help="String file for the dynamic level (default: the field "
                                   "string; use --no-dynamic for a record of another rig).")
@click.option("--dynamic/--no-dynamic", default=True, show_default=True,
              help="Also simulate the string and compare cycle statistics and spectra.")
@click.option("--predictions", "predictions_path",
              type=click.Path(dir_okay=False, path_type=Path), default=None,
              callback=lambda _context, _param, value: check_output_file(value, "--predictions"),
              help="CSV with one row per sample: measured, model, residual, phase, used.")
@report_option("Folder for the Markdown report and figures.")
@json_option("Metrics as JSON.")
@reports_errors
def compare(data: Path, params: Path, after_params: Path | None, columns: str | None,
            window: tuple[float, float] | None, lowpass_hz: float | None,
            string_path: Path | None, dynamic: bool, predictions_path: Path | None,
            report_dir: Path | None, json_path: Path | None,
            smoothing: str | float | None = "auto",
            effect_files: tuple[Path, ...] = (), unit_check: bool = True) -> None:
    """Compare a calibrated model with DATA at the law and dynamic levels."""
    from drillid.cli.diagnose import load_record
    from drillid.diagnose.compare import compare_law, dynamic_comparison
    from drillid.model.effects import load_effect_file
    from drillid.model.params_io import ModelParameters

    for path in effect_files:
        load_effect_file(path)

    parameters = ModelParameters.read(params)
    label = parameters.law.label
    record = load_record(data, columns, window, unit_check=unit_check)
    comparison = compare_law(record, parameters.law, parameters.values, lowpass_hz=lowpass_hz,
                             smoothing=smoothing)
    metrics = _metrics(comparison)
    echo_law_errors(label, metrics)
    maps, sentences = where_it_fails(comparison, parameters.psd, label, parameters.metadata)
    payload: dict[str, Any] = {"model": label, "law_level": metrics,
                               "where_it_fails": sentences}
    if maps["budget"] is not None:
        payload["budget"] = maps["budget"].to_dict()
    after = None
    if after_params is not None:
        second = ModelParameters.read(after_params)
        after = compare_law(record, second.law, second.values, lowpass_hz=lowpass_hz,
                            smoothing=smoothing)
        payload["after"] = {"model": second.law.label, **_metrics(after)}
        echo_law_errors(second.law.label, after.metrics, prefix="after: ")
    dynamic_result = None
    dynamic_after = None
    if dynamic and "top_speed_rad_s" in record.frame.columns:
        from drillid.model.string import StringDescription

        string = StringDescription.from_toml(string_path or DEFAULT_STRING)
        if string_path is None:
            # A record of another rig scored against the 5-km field string would look like a
            # model error (a one-mode user record came out 76 % off): say whose string it is.
            click.echo("string of the dynamic level: the shipped field string (the paper's "
                       "Table 1), no --string given; for a record of another rig give --string "
                       "FILE, or --no-dynamic")
        dynamic_result = dynamic_comparison(record, parameters.law, parameters.values, string)
        payload["dynamic_level"] = dynamic_payload(label, dynamic_result)
        payload["dynamic_level"]["string"] = (str(string_path) if string_path is not None
                                              else "the shipped field string (default)")
        models = [("before", label, dynamic_result)]
        if after is not None:
            dynamic_after = dynamic_comparison(record, after.law, after.values, string)
            payload["dynamic_level_after"] = dynamic_payload(after.law.label, dynamic_after)
            models.append(("after", after.law.label, dynamic_after))
        echo_dynamic_level(models)
    if predictions_path is not None:
        from drillid.serialize import write_text_atomic

        columns_out = ["time_s", "torque_on_bit_Nm", "torque_model_Nm", "residual_Nm", "phase",
                       "used", "bit_speed_rad_s", "bit_acceleration_rad_s2"]
        write_text_atomic(predictions_path, comparison.predictions[columns_out].to_csv(
            index=False, float_format="%.8g"))
        click.echo(f"predictions: {predictions_path}")
    if json_path is not None:
        write_json(json_path, payload)
    if report_dir is not None:
        from drillid.diagnose.report import compare_markdown
        from drillid.plots.diagnose import before_after, residual_map_figure
        from drillid.serialize import write_text_atomic

        report_dir.mkdir(parents=True, exist_ok=True)
        figures = [residual_map_figure(maps, report_dir / "residual_maps.png",
                                       title=label).name]
        if after is not None:
            figures.append(before_after(comparison.predictions, after.predictions,
                                        report_dir / "before_after.png",
                                        (label, after.law.label)).name)
        text = compare_markdown(metrics, sentences, label, figures, dynamic_result,
                                dynamic_after=dynamic_after,
                                after_label=None if after is None else after.law.label)
        write_text_atomic(report_dir / "compare.md", text)
        write_json(report_dir / "compare.json", payload)
        click.echo(f"report: {report_dir / 'compare.md'}")
