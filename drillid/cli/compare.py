"""``drillid compare``: the model against measurements, where it fails, and how badly."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    DEFAULT_STRING,
    params_option,
    reports_errors,
    smoothing_option,
    string_option,
    write_json,
)


@click.command()
@click.argument("data", type=click.Path(dir_okay=False, path_type=Path))
@params_option(help="Calibrated parameter file.")
@click.option("--after", "after_params", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="A second parameter file to show before/after.")
@click.option("--columns", default=None, help="Column mapping key=source[:unit],...")
@click.option("--window", default=None, help="Time window START:STOP [s].")
@click.option("--lowpass", "lowpass_hz", type=float, default=None,
              help="Zero-phase low-pass of speed and torque [Hz].")
@smoothing_option()
@string_option(default=None, help="String file for the dynamic level (default: the field "
                                   "string; use --no-dynamic for a record of another rig).")
@click.option("--dynamic/--no-dynamic", default=True, show_default=True,
              help="Also simulate the string and compare cycle statistics and spectra.")
@click.option("--predictions", "predictions_path",
              type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="CSV with one row per sample: measured, model, residual, phase, used.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Folder for the Markdown report and figures.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Metrics as JSON.")
@reports_errors
def compare(data: Path, params: Path, after_params: Path | None, columns: str | None,
            window: str | None, lowpass_hz: float | None, string_path: Path | None,
            dynamic: bool, predictions_path: Path | None, report_dir: Path | None,
            json_path: Path | None, smoothing: str | float | None = "auto") -> None:
    """Compare a calibrated model with DATA at the law and dynamic levels."""
    from drillid.cli.diagnose import load_record
    from drillid.diagnose.compare import compare_law, dynamic_comparison
    from drillid.diagnose.residuals import residual_maps, summarize
    from drillid.model.params_io import ModelParameters

    parameters = ModelParameters.read(params)
    record = load_record(data, columns, window)
    comparison = compare_law(record, parameters.law, parameters.values, lowpass_hz=lowpass_hz,
                             smoothing=smoothing)
    maps = residual_maps(comparison, parameters.psd)
    sentences = summarize(maps)
    metrics = {k: v for k, v in comparison.metrics.items() if k != "refit_values"}
    payload = {"model": parameters.law.label, "law_level": metrics, "where_it_fails": sentences}
    click.echo(f"model {parameters.law.label}: RMSE {metrics['rmse_Nm']:.4g} N m "
               f"(normalised {metrics['nrmse']:.3g}), cross-validated RMSE "
               f"{metrics['cv_rmse_Nm']:.4g} N m")
    click.echo("where it fails:")
    for sentence in sentences:
        click.echo(f"  - {sentence}")
    after = None
    if after_params is not None:
        second = ModelParameters.read(after_params)
        after = compare_law(record, second.law, second.values, lowpass_hz=lowpass_hz,
                            smoothing=smoothing)
        payload["after"] = {"model": second.law.label,
                            **{k: v for k, v in after.metrics.items() if k != "refit_values"}}
        click.echo(f"after ({second.law.label}): RMSE {after.metrics['rmse_Nm']:.4g} N m, "
                   f"cross-validated {after.metrics['cv_rmse_Nm']:.4g} N m")
    dynamic_result = None
    if dynamic and "top_speed_rad_s" in record.frame.columns:
        from drillid.model.string import StringDescription

        string = StringDescription.from_toml(string_path or DEFAULT_STRING)
        dynamic_result = dynamic_comparison(record, parameters.law, parameters.values, string)
        payload["dynamic_level"] = {k: dynamic_result[k] for k in
                                    ("drive", "omega_rad_s", "measured", "simulated",
                                     "relative_errors", "mean_abs_relative_error")}
        click.echo("dynamic level (measured vs simulated): " + ", ".join(
            f"{k} {dynamic_result['measured'][k]:.3g} vs {dynamic_result['simulated'][k]:.3g}"
            for k in dynamic_result["measured"]))
    if predictions_path is not None:
        columns_out = ["time_s", "torque_on_bit_Nm", "torque_model_Nm", "residual_Nm", "phase",
                       "used", "bit_speed_rad_s", "bit_acceleration_rad_s2"]
        predictions_path.parent.mkdir(parents=True, exist_ok=True)
        comparison.predictions[columns_out].to_csv(predictions_path, index=False,
                                                   float_format="%.8g")
        click.echo(f"predictions: {predictions_path}")
    if json_path is not None:
        write_json(json_path, payload)
    if report_dir is not None:
        from drillid.diagnose.report import compare_markdown
        from drillid.plots.diagnose import before_after, residual_map_figure

        report_dir.mkdir(parents=True, exist_ok=True)
        figures = [residual_map_figure(maps, report_dir / "residual_maps.png",
                                       title=parameters.law.label).name]
        if after is not None:
            figures.append(before_after(comparison.predictions, after.predictions,
                                        report_dir / "before_after.png",
                                        (parameters.law.label, after.law.label)).name)
        text = compare_markdown(metrics, sentences, parameters.law.label, figures,
                                dynamic_result)
        (report_dir / "compare.md").write_text(text)
        write_json(report_dir / "compare.json", payload)
        click.echo(f"report: {report_dir / 'compare.md'}")
