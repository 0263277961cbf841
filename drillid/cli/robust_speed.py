"""``drillid robust-speed`` and ``drillid robust-design``: design under the stochastic law."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    params_option,
    parse_range,
    reports_errors,
    string_option,
    write_json,
)


def _sampler(params, string_path, duration, seed, workers, scheduler, psd_scale=1.0):
    from drillid.design.sampler import CommonRandomSampler
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.sweep.executors import SerialExecutor, make_executor

    parameters = ModelParameters.read(params)
    string = StringDescription.from_toml(string_path)
    executor = SerialExecutor() if workers == 1 and not scheduler else make_executor(
        workers, scheduler)
    return CommonRandomSampler(parameters, string, duration=duration, root_seed=seed,
                               executor=executor, psd_scale=psd_scale), executor


def _common(function):
    options = [
        params_option(help="Parameter file."),
        string_option(help="String description."),
        click.option("--threshold", type=float, default=0.5, show_default=True,
                     help="Severity threshold on gamma."),
        click.option("--risk", type=float, default=0.05, show_default=True,
                     help="Acceptable P(gamma > threshold)."),
        click.option("--confidence", type=float, default=0.95, show_default=True,
                     help="One-sided confidence of the bound on that probability."),
        click.option("--duration", type=float, default=2000.0, show_default=True,
                     help="Length of each run [s] (steady state: its second half)."),
        click.option("--seed", type=int, default=0, show_default=True, help="Root seed."),
        click.option("--workers", type=int, default=None,
                     help="Local worker processes (default: all cores)."),
        click.option("--scheduler", default=None, help="Dask scheduler address."),
        click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
                     default=None, help="Write the result as JSON."),
        click.option("--report", type=click.Path(file_okay=False, path_type=Path),
                     default=None, help="Folder for figures."),
    ]
    for option in reversed(options):
        function = option(function)
    return function


@click.command("robust-speed")
@_common
@click.option("--omega-range", default="6:27", show_default=True,
              help="Searched speeds LOW:HIGH [rad/s].")
@click.option("--grid-step", type=float, default=1.0, show_default=True,
              help="Spacing of the coarse scan [rad/s].")
@click.option("--resolution", type=float, default=0.25, show_default=True,
              help="Width to which each boundary is bisected [rad/s].")
@click.option("--max-samples", type=int, default=500, show_default=True,
              help="Largest number of realizations at one speed.")
@click.option("--psd-scales", default="", help="Also report Omega* with eta's std scaled by "
              "these factors, e.g. 1,5,14 (the paper's text suggests std 20 %, 14x its PSD).")
@reports_errors
def robust_speed(params, string_path, threshold, risk, confidence, duration, seed, workers,
                 scheduler, json_path, report, omega_range, grid_step, resolution, max_samples,
                 psd_scales):
    """The lowest top speed whose upper confidence bound on P(gamma > THRESHOLD) <= RISK."""
    from drillid.design.robust_speed import RobustSpeed, deterministic_threshold

    low, high, _ = parse_range(omega_range, "--omega-range")
    scales = [float(s) for s in psd_scales.split(",") if s.strip()] if psd_scales else []
    sampler, executor = _sampler(params, string_path, duration, seed, workers, scheduler)
    try:
        search = RobustSpeed(threshold=threshold, risk=risk, confidence=confidence,
                             omega_range=(low, high), grid_step=grid_step,
                             resolution=resolution, max_samples=max_samples)
        search.fit(sampler, progress=lambda message: click.echo(message, err=True))
        grid = sorted({round(w, 9) for w in search.decisions_})
        deterministic = deterministic_threshold(sampler, grid, threshold)
        result = search.to_dict(deterministic_threshold=deterministic["falls_below_at"])
        result["deterministic"] = deterministic
        robustness = []
        for scale in scales:
            scaled, _ = _sampler(params, string_path, duration, seed, 1, None, psd_scale=scale)
            scaled.executor = executor
            other = RobustSpeed(threshold=threshold, risk=risk, confidence=confidence,
                                omega_range=(low, high), grid_step=grid_step,
                                resolution=resolution, max_samples=max_samples).fit(scaled)
            robustness.append({"psd_std_scale": scale, "omega_star": other.omega_star_,
                               "omega_star_low": other.omega_star_low_,
                               "omega_star_high": other.omega_star_high_,
                               "status": other.status_, "message": other.message(),
                               "realizations": other.realizations_})
        result["psd_scale_study"] = robustness
    finally:
        executor.close()
    if json_path is not None:
        write_json(json_path, result)
    if report is not None:
        from drillid.plots.design import risk_curve

        risk_curve(result, report / "risk_curve.png")
    click.echo(result["message"])
    click.echo(f"realizations: {result['realizations']} (against {result['grid_realizations']} "
               f"for {result['grid_description']})")
    click.echo(describe_deterministic(deterministic, threshold, high))
    for entry in result["psd_scale_study"]:
        click.echo(f"eta std x{entry['psd_std_scale']:g}: {entry['message']}")


@click.command("robust-design")
@_common
@click.option("--omega-range", default="4:9", show_default=True, help="Bounds of Omega [rad/s].")
@click.option("--wob-scale-range", default="0.6:1.2", show_default=True,
              help="Bounds of the weight-on-bit scale on b0.")
@click.option("--gamma-max", type=float, default=0.4, show_default=True,
              help="Bound on the mean severity.")
@click.option("--objective", type=click.Choice(["min-omega", "max-rop"]), default="min-omega",
              show_default=True, help="Lowest speed, or the largest Omega x WOB scale.")
@click.option("--samples", type=int, default=30, show_default=True,
              help="Realizations per design point.")
@click.option("--grid", default="6x4", show_default=True, help="Design grid NOMEGAxNSCALE.")
@reports_errors
def robust_design(params, string_path, threshold, risk, confidence, duration, seed, workers,
                  scheduler, json_path, report, omega_range, wob_scale_range, gamma_max,
                  objective, samples, grid):
    """Optimise (Omega, WOB scale) on a surrogate with Ipopt, under risk and mean-gamma bounds."""
    from drillid.design.design_vector import DesignVectorStudy

    omega_low, omega_high, _ = parse_range(omega_range, "--omega-range")
    scale_low, scale_high, _ = parse_range(wob_scale_range, "--wob-scale-range")
    try:
        shape = tuple(int(v) for v in grid.lower().split("x"))
        assert len(shape) == 2
    except (ValueError, AssertionError):
        raise click.BadParameter(f"--grid must look like 6x4, got {grid!r}") from None
    sampler, executor = _sampler(params, string_path, duration, seed, workers, scheduler)
    try:
        study = DesignVectorStudy(omega_range=(omega_low, omega_high),
                                  scale_range=(scale_low, scale_high), threshold=threshold,
                                  risk=risk, confidence=confidence, gamma_max=gamma_max,
                                  grid=shape, samples=samples, objective=objective)
        study.fit(sampler, progress=lambda message: click.echo(message, err=True))
    finally:
        executor.close()
    result = study.to_dict()
    if json_path is not None:
        write_json(json_path, result)
    if report is not None:
        from drillid.plots.design import design_map

        design_map(study, report / "design_map.png")
    click.echo(result["message"])
    verification = result["verification"]
    if verification:
        click.echo(f"verified with {verification['samples']} fresh realizations: "
                   f"{verification['severe']} severe, P <= {verification['p_high']:.3f}, "
                   f"mean gamma {verification['gamma_mean']:.3f}")


def describe_deterministic(deterministic: dict, threshold: float, high: float) -> str:
    if deterministic["falls_below_at"] is not None:
        return (f"deterministic threshold: gamma < {threshold:g} above "
                f"{deterministic['falls_below_at']:.3f} rad/s")
    if deterministic["rises_above_at"] is not None:
        return (f"deterministic: gamma rises with the speed and exceeds {threshold:g} above "
                f"{deterministic['rises_above_at']:.3f} rad/s (no falling threshold)")
    return f"deterministic: gamma exceeds {threshold:g} at every speed up to {high:g} rad/s"


@click.command("design-report")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Page to write (default docs/design.md).")
@params_option(help="Parameter file.")
@string_option(help="String description.")
@click.option("--workers", type=int, default=None, help="Local worker processes.")
@click.option("--quick", is_flag=True, help="Short runs and few samples (for tests).")
@reports_errors
def design_report(out, params, string_path, workers, quick):
    """Answer the paper's robust-speed question and write docs/design.md."""
    from drillid.cli.common import REPOSITORY_ROOT
    from drillid.reports.design_report import write_design_report
    from drillid.sweep.executors import SerialExecutor, make_executor

    out = out or REPOSITORY_ROOT / "docs" / "design.md"
    executor = SerialExecutor() if workers == 1 else make_executor(workers)
    try:
        path = write_design_report(out, params, string_path, executor, quick=quick,
                                   progress=lambda message: click.echo(message, err=True))
    finally:
        executor.close()
    click.echo(f"wrote {path}")
