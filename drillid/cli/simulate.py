"""``drillid simulate``: one deterministic (or stochastic) run of a string."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    DEFAULT_STRING,
    params_option,
    reports_errors,
    write_json,
)
from drillid.simulate.schemes import DEFAULT_SCHEME, SCHEMES


def run_summary(string, result, metrics, params_path) -> dict:
    """The JSON summary of one run (shared by ``simulate`` and ``demo``)."""
    return {
        "natural_frequencies_hz": string.reduced.all_frequencies_hz[:10],
        "omega_rad_s": result.omega,
        "gamma_ss": metrics.gamma,
        "period_s": metrics.period_s,
        "regime": metrics.regime,
        "stick_durations_s": metrics.stick_durations_s,
        "slip_durations_s": metrics.slip_durations_s,
        "regime_stick_durations_s": metrics.regime_stick_durations_s,
        "regime_slip_durations_s": metrics.regime_slip_durations_s,
        "speed_min_rad_s": metrics.speed_min,
        "speed_max_rad_s": metrics.speed_max,
        "steady_window_s": [metrics.window_start_s, metrics.window_end_s],
        "stick_threshold_rad_s": metrics.stick_threshold_rad_s,
        "scheme": result.scheme,
        "dt_s": result.dt_s,
        "wall_s": result.wall_s,
        "backend": result.backend,
        "evaluations_per_step": result.stats.get("evaluations_per_step"),
        "params": str(params_path),
        "string": string.source,
    }


def run_model(config, params, omega, duration, scheme, dt, seed=None, eta_scale=1.0):
    """Load the string and parameters, simulate, and return (string, result, metrics)."""
    from drillid.model.gaussian import GaussianProcess
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.simulate.runner import Simulator

    string = StringDescription.from_toml(config)
    parameters = ModelParameters.read(params)
    string = parameters.apply_to_string(string)
    simulator = Simulator(string, parameters.law, scheme=scheme, dt=dt)
    eta = None
    if seed is not None:
        if parameters.psd is None:
            raise click.UsageError(f"{params} has no [psd] table: a stochastic run needs one")
        psd = parameters.psd
        if eta_scale != 1.0:
            psd = type(psd).from_values({**psd.values, "scale": psd.values.get("scale", 1.0)
                                         * eta_scale})
        eta = GaussianProcess(psd, dt=0.02, duration=duration).sample(seed)
    channels = {}
    if parameters.law.channels:
        raise click.UsageError(
            f"the law in {params} needs measured channels ({', '.join(parameters.law.channels)});"
            " simulate it with `drillid compare` on the measurement file instead"
        )
    result = simulator.run(omega, duration, parameters.values, eta=eta, channels=channels)
    return string, result, result.metrics()


@click.command()
@click.option("--config", type=click.Path(dir_okay=False, path_type=Path),
              default=DEFAULT_STRING, show_default=True,
              help="String description file (sections, mesh, modes, damping).")
@params_option(help="Bit-rock parameter file (as written by `drillid calibrate`).")
@click.option("--omega", type=float, required=True, help="Top-drive speed [rad/s].")
@click.option("--duration", type=float, default=2000.0, show_default=True,
              help="Simulated time [s].")
@click.option("--scheme", type=click.Choice(sorted(SCHEMES)), default=DEFAULT_SCHEME,
              show_default=True, help="Time-stepping scheme.")
@click.option("--dt", type=float, default=None, help="Time step [s] (default: the scheme's).")
@click.option("--seed", type=int, default=None,
              help="Seed of a realization of eta (stochastic run); omit for the deterministic law.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the time series (50 Hz) to this Parquet file.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Write the summary to this JSON file.")
@click.option("--figures", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write figures (PNG) into this folder.")
@reports_errors
def simulate(config, params, omega, duration, scheme, dt, seed, out, json_path, figures):
    """Simulate the string at top speed OMEGA and report the steady-state response."""
    string, result, metrics = run_model(config, params, omega, duration, scheme, dt, seed)
    summary = run_summary(string, result, metrics, params)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        result.frame().to_parquet(out, index=False)
    if json_path is not None:
        write_json(json_path, summary)
    if figures is not None:
        from drillid.plots.response import response_figures

        response_figures(result, metrics, figures)
    click.echo(format_summary(summary))


def format_summary(summary: dict) -> str:
    frequencies = ", ".join(f"{f:.3f}" for f in summary["natural_frequencies_hz"][:5])
    period = summary["period_s"]
    lines = [
        f"natural frequencies [Hz]: {frequencies}, ...",
        f"top speed {summary['omega_rad_s']:g} rad/s, scheme {summary['scheme']} "
        f"(dt = {summary['dt_s'] * 1e3:g} ms, {summary['backend']}), "
        f"wall {summary['wall_s']:.3f} s",
        f"steady state {summary['steady_window_s'][0]:g}-{summary['steady_window_s'][1]:g} s: "
        f"gamma = {summary['gamma_ss']:.4f}, bit speed {summary['speed_min_rad_s']:.3f} .. "
        f"{summary['speed_max_rad_s']:.3f} rad/s",
        "cycle period: " + (f"{period:.3f} s" if period else "none (no oscillation)")
        + f", regime: {summary['regime']}",
        f"stick phases (speed < {summary['stick_threshold_rad_s']:g} rad/s): "
        f"{len(summary['stick_durations_s'])}",
    ]
    return "\n".join(lines)
