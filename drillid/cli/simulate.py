"""``drillid simulate``: one deterministic (or stochastic) run of a string."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import click
import numpy as np

from drillid.cli.common import (
    apply_top_drive,
    effect_file_option,
    json_option,
    out_file_option,
    params_option,
    report_option,
    reports_errors,
    speed_option,
    start_option,
    step_option,
    string_option,
    top_drive_option,
    write_json,
)
from drillid.simulate.convergence import DEFAULT_CHECK_DURATION, resolve_step
from drillid.simulate.schemes import DEFAULT_SCHEME, SCHEMES

logger = logging.getLogger(__name__)


def run_summary(string: Any, result: Any, metrics: Any, params_path: Path) -> dict[str, Any]:
    """The JSON summary of one run (shared by ``simulate`` and ``demo``).

    Parameters
    ----------
    string, result, metrics
        What :func:`run_model` returns.
    params_path
        The parameter file the run used (recorded).
    """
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
        "dt_choice": result.step_choice,
        "params": str(params_path),
        "string": string.source,
        "top_drive": top_drive_summary(string, result),
        "start": result.start,
        "bistability": result.bistability,
    }


def top_drive_summary(string: Any, result: Any) -> dict[str, Any]:
    """The drive, its values (given or derived from the string) and the top's response."""
    from drillid.model.drives.system import string_properties

    spec = string.top_drive
    time = result.time
    steady = time >= time[-1] / 2
    top_speed = result.top_speed[steady]
    motor_torque = result.column("motor_torque_Nm")[steady]
    return {
        "name": spec.name,
        "values": spec.values(string_properties(string)),
        "given": sorted(dict(spec.given)),
        "top_speed_range_rad_s": _finite_range(top_speed),
        "motor_torque_range_Nm": _finite_range(motor_torque),
    }


def _positive_duration(_context: click.Context, _param: click.Parameter, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise click.BadParameter(f"must be a positive number of seconds, got {value:g}")
    return value


def _finite_range(values: Any) -> list[float]:
    """[min, max] of the finite values (NaN when there are none), as pandas gave them."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return [math.nan, math.nan]
    return [float(finite.min()), float(finite.max())]


def run_model(string_path: Path, params: Path, omega: float, duration: float, scheme: str,
              dt: float | str | None, seed: int | None = None, eta_scale: float = 1.0,
              top_drive: tuple[str, dict[str, float]] | None = None,
              start: str = "rest", check_bistability: bool = False,
              threshold: float = 0.5) -> tuple[Any, Any, Any]:
    """Load the string and parameters, simulate, and return (string, result, metrics).

    Parameters
    ----------
    string_path, params
        String description and parameter file.
    omega, duration
        Top-drive speed [rad/s] and simulated time [s].
    scheme, dt
        Time-stepping scheme and step [s]; ``"auto"``: the largest step within 0.05 % of a
        converged reference (:func:`drillid.simulate.convergence.choose_step`); None: the
        scheme's fixed default.
    seed
        Seed of a realization of eta (a stochastic run); None for the deterministic law.
    eta_scale
        Multiplies the standard deviation of eta (its PSD scale).
    top_drive
        ``(name, values)`` of ``--top-drive``; None keeps the string file's drive.
    start
        Named initial state (:data:`drillid.simulate.start.STARTS`).
    check_bistability
        Also run the deterministic model from rest and from steady rotation with a kick and
        record whether they end in different regimes (``result.bistability``).
    threshold
        Severity threshold separating the regimes of that check.
    """
    from drillid.model.gaussian import GaussianProcess
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.simulate.runner import Simulator

    string = apply_top_drive(StringDescription.from_toml(string_path), top_drive)
    parameters = ModelParameters.read(params)
    string = parameters.apply_to_string(string)
    if parameters.law.measured_channels:
        raise click.UsageError(
            f"the law in {params} needs measured channels "
            f"({', '.join(parameters.law.measured_channels)});"
            " simulate it with `drillid compare` on the measurement file instead"
        )
    step, choice = resolve_step(dt, string, parameters.law, parameters.values, [omega],
                                scheme=scheme, input_dt=0.02 if seed is not None else None,
                                duration=min(DEFAULT_CHECK_DURATION, duration))
    simulator = Simulator(string, parameters.law, scheme=scheme, dt=step)
    eta = None
    if seed is not None:
        if parameters.psd is None:
            raise click.UsageError(f"{params} has no [psd] table: a stochastic run needs one")
        psd = parameters.psd
        if eta_scale != 1.0:
            psd = type(psd).from_values({**psd.values, "scale": psd.values.get("scale", 1.0)
                                         * eta_scale})
        eta = GaussianProcess(psd, dt=0.02, duration=duration).sample(seed)
    result = simulator.run(omega, duration, parameters.values, eta=eta, start=start)
    if check_bistability:
        from drillid.simulate.start import bistability

        result.bistability = bistability(
            lambda name: simulator.run(omega, duration, parameters.values,
                                       start=name).metrics().gamma,
            omega, threshold).to_dict()
    if choice is not None:
        result.step_choice = choice.to_dict()
    return string, result, result.metrics()


@click.command()
@string_option(help="String description file (sections, mesh, modes, damping).",
               aliases=("--config",))
@top_drive_option()
@params_option(help="Bit-rock parameter file (as written by `drillid calibrate`).")
@effect_file_option()
@speed_option(default=None, help="Top-drive speed [rad/s].")
@click.option("--duration", type=float, default=2000.0, show_default=True,
              callback=_positive_duration,
              help="Simulated time [s].")
@click.option("--scheme", type=click.Choice(sorted(SCHEMES)), default=DEFAULT_SCHEME,
              show_default=True, help="Time-stepping scheme.")
@step_option()
@click.option("--seed", type=int, default=None,
              help="Seed of a realization of eta (stochastic run); omit for the deterministic law.")
@start_option("Initial state of the run.")
@click.option("--check-bistability", is_flag=True, default=False,
              help="Also run the deterministic model from rest and from steady rotation with "
                   "a kick, and report whether they end in different regimes (gamma on either "
                   "side of --threshold); needs the clamped top.")
@click.option("--threshold", type=float, default=0.5, show_default=True,
              help="Severity threshold on gamma separating the regimes of --check-bistability.")
@out_file_option("Write the time series (50 Hz) to this Parquet file.")
@json_option("Write the summary to this JSON file.")
@report_option("Write figures (PNG) into this folder.", aliases=("--figures",))
@reports_errors
def simulate(string_path: Path, top_drive: tuple[str, dict[str, float]] | None, params: Path,
             omega: float, duration: float, scheme: str, dt: float | None, seed: int | None,
             out: Path | None, json_path: Path | None, report_dir: Path | None,
             effect_files: tuple[Path, ...] = (), start: str = "rest",
             check_bistability: bool = False, threshold: float = 0.5) -> None:
    """Simulate the string at top speed OMEGA and report the steady-state response."""
    from drillid.model.effects import load_effect_file

    for path in effect_files:
        load_effect_file(path)
    string, result, metrics = run_model(string_path, params, omega, duration, scheme, dt, seed,
                                        top_drive=top_drive, start=start,
                                        check_bistability=check_bistability,
                                        threshold=threshold)
    summary = run_summary(string, result, metrics, params)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        result.frame().to_parquet(out, index=False)
    if json_path is not None:
        write_json(json_path, summary)
    if report_dir is not None:
        from drillid.plots.response import response_figures

        response_figures(result, metrics, report_dir)
    click.echo(format_summary(summary))


def format_summary(summary: dict[str, Any]) -> str:
    """The printed summary of one run (from :func:`run_summary`)."""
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
    drive = summary["top_drive"]
    if drive["values"]:
        values = ", ".join(f"{name} = {value:.4g}{'' if name in drive['given'] else ' (default)'}"
                           for name, value in drive["values"].items())
        speeds, torques = drive["top_speed_range_rad_s"], drive["motor_torque_range_Nm"]
        lines.append(f"top drive {drive['name']}: {values}; top speed {speeds[0]:.3f} .. "
                     f"{speeds[1]:.3f} rad/s, motor torque {torques[0]:.0f} .. "
                     f"{torques[1]:.0f} N m")
    else:
        lines.append(f"top drive {drive['name']} (the top turns at the set speed)")
    if summary.get("start"):
        lines.append(f"start: {summary['start']}")
    check = summary.get("bistability")
    if check:
        runs = ", ".join(f"from {name} gamma = {g:.3g}" for name, g in check["gamma"].items())
        lines.append(("BISTABLE: " if check["bistable"] else "not bistable: ")
                     + f"{runs} (threshold {check['threshold']:g})"
                     + (": the regime depends on the initial state; one disturbance can move "
                        "the bit between steady rotation and stick-slip" if check["bistable"]
                        else ""))
    choice = summary.get("dt_choice")
    if choice:
        worst = max((abs(t["gamma_error"]) for t in choice["trials"]
                     if t["dt_s"] == choice["dt_s"]), default=float("nan"))
        lines.append(
            f"step chosen by accuracy: gamma within {100 * worst:.2g} % of the "
            f"dt = {choice['reference_dt_s'] * 1e3:.3g} ms reference (tolerance "
            f"{100 * choice['tolerance']:g} %); bound {choice['bound_s'] * 1e3:g} ms, "
            f"{choice['bound_reason']}" + ("" if choice["converged"] else
                                           "; NOT converged: the scheme's default step"))
    return "\n".join(lines)
