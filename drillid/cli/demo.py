"""``drillid demo``: the main job of the quick start, on files shipped in the repository."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import DEFAULT_PARAMS, DEFAULT_STRING, reports_errors, write_json
from drillid.cli.simulate import format_summary, run_model, run_summary


@click.command()
@click.option("--out-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("demo_output"), show_default=True,
              help="Folder for the figures and summaries.")
@click.option("--omega", type=float, default=12.6, show_default=True,
              help="Top-drive speed [rad/s] (the field record's 12.6 rad/s).")
@click.option("--duration", type=float, default=2000.0, show_default=True,
              help="Simulated time [s].")
@reports_errors
def demo(out_dir: Path, omega: float, duration: float) -> None:
    """Simulate the paper's field string with the paper's law and save figures and a summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    click.echo(f"== deterministic response of the paper's field string at {omega:g} rad/s ==")
    string, result, metrics = run_model(DEFAULT_STRING, DEFAULT_PARAMS, omega, duration,
                                        "exponential", None)
    summary = run_summary(string, result, metrics, DEFAULT_PARAMS)
    figures = out_dir / "response"
    from drillid.plots.response import response_figures

    written = response_figures(result, metrics, figures,
                               title=f"paper's law, field string, top speed {omega:g} rad/s")
    write_json(out_dir / "response_summary.json", summary)
    click.echo(format_summary(summary))
    click.echo(f"figures: {', '.join(str(p) for p in written)}")
    click.echo(f"summary: {out_dir / 'response_summary.json'}")
