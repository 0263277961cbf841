"""``drillid robust-speed`` and ``drillid robust-design``: design under the stochastic law."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from click.core import ParameterSource

from drillid.cli.common import (
    apply_top_drive,
    check_steady_window,
    executor_options,
    json_option,
    out_file_option,
    page_default,
    params_option,
    parse_range,
    quick_option,
    renamed_option,
    report_option,
    reports_errors,
    run_options,
    severity_threshold_option,
    speed_range_option,
    start_option,
    string_option,
    write_json,
)

#: Spacing of robust-speed's coarse scan when ``--omega`` gives no STEP [rad/s].
DEFAULT_GRID_STEP = 1.0


def _posterior_draws(path: Path, params: Path, accept_unconverged: bool) -> Any:
    """The draws of ``path``, checked against the law of ``params`` and their convergence."""
    from drillid.errors import DesignError
    from drillid.model.draws import read_draws
    from drillid.model.params_io import ModelParameters

    draws = read_draws(path, ModelParameters.read(params).law)
    if not draws.converged and not accept_unconverged:
        details = "; ".join(draws.metadata.get("warnings", [])) or "no diagnostics recorded"
        raise DesignError(f"the posterior draws in {path} are flagged as not converged "
                          f"({details}): draw again with more steps, or pass "
                          "--accept-unconverged to use them anyway")
    if not draws.converged:
        click.echo(f"warning: using posterior draws flagged as not converged ({path})",
                   err=True)
    return draws


def _sampler(params: Path, string_path: Path, duration: float, seed: int,
             workers: int | None, scheduler: str | None, psd_scale: float = 1.0,
             top_drive: tuple[str, dict[str, float]] | None = None, start: str = "rest",
             step_speeds: tuple[float, ...] | None = None) -> tuple[Any, Any]:
    """A common-random-numbers sampler of the stochastic model and the executor it runs on.

    The string takes the parameter file's string-level values (its ``[string]`` table: modal
    damping from a cycle-level calibration), as ``simulate`` and ``sweep`` do; ``start`` is the
    initial state of every run, ``step_speeds`` where the time step is checked (default the
    sampler's).
    """
    from drillid.design.sampler import CommonRandomSampler
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.sweep.executors import SerialExecutor, make_executor

    parameters = ModelParameters.read(params)
    string = parameters.apply_to_string(
        apply_top_drive(StringDescription.from_toml(string_path), top_drive))
    check_steady_window(string, duration)
    options = {} if step_speeds is None else {"step_speeds": tuple(step_speeds)}
    executor = SerialExecutor() if workers == 1 and not scheduler else make_executor(
        workers, scheduler)
    return CommonRandomSampler(parameters, string, duration=duration, root_seed=seed,
                               executor=executor, psd_scale=psd_scale, start=start,
                               **options), executor


def _common(function: Callable) -> Callable:
    """The options robust-speed and robust-design share (the model, the risk, where to run)."""
    options = [
        run_options("Length of each run [s] (steady state: its second half)."),
        severity_threshold_option(),
        click.option("--risk", type=float, default=0.05, show_default=True,
                     help="Acceptable P(gamma > threshold)."),
        click.option("--confidence", type=float, default=0.95, show_default=True,
                     help="One-sided confidence of the bound on that probability."),
        start_option("Initial state of every run; with steady, speeds where steady rotation "
                     "and stick-slip coexist (bistable) may be called safe, otherwise never"),
        executor_options(),
        json_option("Write the result as JSON."),
        report_option("Folder for figures."),
        click.option("--posterior", "posterior_path",
                     type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="Posterior draws of the law's and the PSD's parameters (written by "
                          "calibrate --posterior N --posterior-out FILE): each realization "
                          "draws a parameter set and an eta; the answer is compared with the "
                          "point estimate's (--params)."),
        click.option("--etas-per-draw", "etas_per_draw", type=click.IntRange(min=2), default=5,
                     show_default=True,
                     help="Realizations of eta per parameter draw (--posterior): what splits "
                          "the risk into the parameters' part and eta's."),
        click.option("--accept-unconverged", "accept_unconverged", is_flag=True,
                     help="Use posterior draws whose sampler did not converge."),
    ]
    for option in reversed(options):
        function = option(function)
    return function


@click.command("robust-speed")
@_common
@speed_range_option(f"6:27:{DEFAULT_GRID_STEP:g}", "Searched speeds LOW:HIGH[:STEP] [rad/s]; "
                    f"STEP is the spacing of the coarse scan (default {DEFAULT_GRID_STEP:g}).",
                    single=False, aliases=("--omega-range",))
@click.option("--grid-step", type=float, default=None, hidden=True,
              help="Old spelling of the STEP of --omega LOW:HIGH:STEP.")
@click.option("--resolution", type=float, default=0.25, show_default=True,
              help="Width to which each boundary is bisected [rad/s].")
@click.option("--max-samples", type=int, default=500, show_default=True,
              help="Largest number of realizations at one speed.")
@click.option("--psd-scales", default="", help="Also report Omega* with eta's std scaled by "
              "these factors, e.g. 1,5,14 (the paper's text suggests std 20 %, 14x its PSD).")
@reports_errors
def robust_speed(params: Path, string_path: Path, top_drive: tuple[str, dict[str, float]] | None,
                 duration: float, seed: int, threshold: float,
                 risk: float, confidence: float, workers: int | None, scheduler: str | None,
                 json_path: Path | None, report_dir: Path | None,
                 omega: tuple[float, float, float | None], grid_step: float | None,
                 resolution: float, max_samples: int, psd_scales: str,
                 start: str = "rest", posterior_path: Path | None = None,
                 etas_per_draw: int = 5, accept_unconverged: bool = False) -> None:
    """The lowest top speed whose upper confidence bound on P(gamma > THRESHOLD) <= RISK."""
    from drillid.design.robust_speed import RobustSpeed, deterministic_threshold

    draws = (None if posterior_path is None
             else _posterior_draws(posterior_path, params, accept_unconverged))

    low, high, step = omega
    if grid_step is not None:
        if step is not None and click.get_current_context().get_parameter_source(
                "omega") is ParameterSource.COMMANDLINE:
            raise click.UsageError("--grid-step is the old spelling of the STEP of --omega "
                                   "LOW:HIGH:STEP: give --omega only")
        click.echo("warning: --grid-step is deprecated, use --omega LOW:HIGH:STEP (the old "
                   "spelling will be removed)", err=True)
        step = grid_step
    grid_step = step if step is not None else DEFAULT_GRID_STEP
    scales = [float(s) for s in psd_scales.split(",") if s.strip()] if psd_scales else []
    # The step is checked across the searched range (its ends and middle).
    speeds = (low, 0.5 * (low + high), high)
    sampler, executor = _sampler(params, string_path, duration, seed, workers, scheduler,
                                 top_drive=top_drive, start=start, step_speeds=speeds)
    allow_bistable = start == "steady"
    try:
        search = RobustSpeed(threshold=threshold, risk=risk, confidence=confidence,
                             omega_range=(low, high), grid_step=grid_step,
                             resolution=resolution, max_samples=max_samples,
                             allow_bistable=allow_bistable)
        search.fit(sampler, progress=lambda message: click.echo(message, err=True))
        grid = sorted({round(w, 9) for w in search.decisions_})
        deterministic = deterministic_threshold(sampler, grid, threshold)
        result = search.to_dict(deterministic_threshold=deterministic["falls_below_at"])
        result["deterministic"] = deterministic
        result["start"] = start
        result["deterministic_start"] = sampler.deterministic_start
        robustness = []
        for scale in scales:
            scaled, _ = _sampler(params, string_path, duration, seed, 1, None, psd_scale=scale,
                                 top_drive=top_drive, start=start, step_speeds=speeds)
            scaled.executor = executor
            other = RobustSpeed(threshold=threshold, risk=risk, confidence=confidence,
                                omega_range=(low, high), grid_step=grid_step,
                                resolution=resolution, max_samples=max_samples,
                                allow_bistable=allow_bistable).fit(scaled)
            robustness.append({"psd_std_scale": scale, "omega_star": other.omega_star_,
                               "omega_star_low": other.omega_star_low_,
                               "omega_star_high": other.omega_star_high_,
                               "status": other.status_, "message": other.message(),
                               "realizations": other.realizations_})
        result["psd_scale_study"] = robustness
        if draws is not None:
            result = _posterior_speed(result, draws, posterior_path, etas_per_draw, sampler,
                                      RobustSpeed(
                                          threshold=threshold, risk=risk, confidence=confidence,
                                          omega_range=(low, high), grid_step=grid_step,
                                          resolution=resolution, max_samples=max_samples,
                                          allow_bistable=allow_bistable))
    finally:
        executor.close()
    if json_path is not None:
        write_json(json_path, result)
    if report_dir is not None:
        from drillid.plots.design import risk_curve

        risk_curve(result, report_dir / "risk_curve.png")
    click.echo(result["message"])
    if draws is not None:
        click.echo(describe_posterior(result))
    click.echo(f"realizations: {result['realizations']} (against {result['grid_realizations']} "
               f"for {result['grid_description']})")
    click.echo(describe_deterministic(deterministic, threshold, high)
               + f" (deterministic runs from {result['deterministic_start']})")
    line = describe_bistable(result)
    if line:
        click.echo(line)
    for entry in result["psd_scale_study"]:
        click.echo(f"eta std x{entry['psd_std_scale']:g}: {entry['message']}")


@click.command("robust-design")
@_common
@speed_range_option("4:9", "Bounds LOW:HIGH of Omega [rad/s].", single=False, step=False,
                    aliases=("--omega-range",))
@click.option("--wob-scale", "wob_scale", default="0.6:1.2", show_default=True,
              metavar="LOW:HIGH",
              callback=lambda _context, param, value: _interval(value, param.opts[0]),
              help="Bounds LOW:HIGH of the weight-on-bit scale on b0.")
@renamed_option("--wob-scale-range", "--wob-scale", "wob_scale",
                callback=lambda _context, param, value: _interval(value, param.opts[0]))
@click.option("--gamma-max", type=float, default=0.4, show_default=True,
              help="Bound on the mean severity.")
@click.option("--objective", type=click.Choice(["min-omega", "max-rop"]), default="min-omega",
              show_default=True, help="Lowest speed, or the largest Omega x WOB scale.")
@click.option("--samples", type=int, default=30, show_default=True,
              help="Realizations per design point.")
@click.option("--vars", "variables", default="omega,wob_scale", show_default=True,
              help="Design variables: omega first, then wob_scale and/or parameters of the "
                   "--top-drive (e.g. omega,kp_N_m_s_rad,ki_N_m_rad).")
@click.option("--bounds", default=None, metavar="NAME=LOW:HIGH,...",
              help="Bounds of the top-drive parameters among --vars, the settings a driller "
                   "could choose (e.g. kp_N_m_s_rad=100:5000).")
@click.option("--grid", default=None,
              help="Design-grid levels per variable, NxMx... in the order of --vars "
                   "(default 6x4 for omega,wob_scale, 5 then 4 per variable otherwise).")
@reports_errors
def robust_design(params: Path, string_path: Path,
                  top_drive: tuple[str, dict[str, float]] | None, duration: float, seed: int,
                  threshold: float, risk: float, confidence: float, workers: int | None,
                  scheduler: str | None, json_path: Path | None, report_dir: Path | None,
                  omega: tuple[float, float, None], wob_scale: tuple[float, float],
                  gamma_max: float, objective: str, samples: int, variables: str,
                  bounds: str | None, grid: str | None, start: str = "rest",
                  posterior_path: Path | None = None, etas_per_draw: int = 5,
                  accept_unconverged: bool = False) -> None:
    """Optimise Omega with other design variables (a WOB scale, the top drive's gains) on a
    surrogate with Ipopt, under risk and mean-gamma bounds, and verify the answer."""
    from drillid.design.design_vector import DesignVectorStudy

    draws = (None if posterior_path is None
             else _posterior_draws(posterior_path, params, accept_unconverged))
    sampler, executor = _sampler(params, string_path, duration, seed, workers, scheduler,
                                 top_drive=top_drive, start=start)
    try:
        design = _design_variables(variables, bounds, grid, omega, wob_scale, sampler.string)

        def new_study() -> DesignVectorStudy:
            return DesignVectorStudy(threshold=threshold, risk=risk, confidence=confidence,
                                     gamma_max=gamma_max, samples=samples, objective=objective,
                                     variables=design, allow_bistable=start == "steady")

        study = new_study()
        study.fit(sampler, progress=lambda message: click.echo(message, err=True))
        result = study.to_dict()
        if draws is not None:
            result = _posterior_design(result, draws, posterior_path, etas_per_draw, sampler,
                                       new_study())
            study = result.pop("_study")
    finally:
        executor.close()
    if json_path is not None:
        write_json(json_path, result)
    if report_dir is not None:
        from drillid.plots.design import design_map

        design_map(study, report_dir / "design_map.png")
    click.echo(result["message"])
    verification = result["verification"]
    if verification:
        click.echo(f"verified with {verification['samples']} fresh realizations: "
                   f"{verification['severe']} severe, P <= {verification['p_high']:.3f}, "
                   f"mean gamma {verification['gamma_mean']:.3f}")
        if verification.get("bistable"):
            click.echo("the optimum is bistable (steady rotation and stick-slip coexist): "
                       + ("accepted (--start steady)" if start == "steady" else
                          "its risk is not met from a hard disturbance; --start steady "
                          "accepts it"))
    if draws is not None:
        click.echo(describe_posterior(result))


def _posterior_design(point: dict[str, Any], draws: Any, path: Path, etas_per_draw: int,
                      sampler: Any, study: Any) -> dict[str, Any]:
    """robust-design over the posterior draws and eta; ``point`` is the point estimate's."""
    from drillid.design.posterior import PosteriorSampler, risk_sources

    drawn = PosteriorSampler.like(draws, sampler, etas_per_draw)
    study.fit(drawn, progress=lambda message: click.echo(f"posterior: {message}", err=True))
    result = study.to_dict()
    moved = None
    sources = None
    if study.x_ is not None:
        n = study.samples + study.verify_samples
        sources = risk_sources(study.gammas(drawn, study.x_, n), drawn.groups(n),
                               study.threshold)
        if point["design"] is not None:
            moved = {name: result["design"][name] - point["design"][name]
                     for name in result["design"]}
    result["point_estimate"] = {key: point[key] for key in (
        "status", "message", "design", "verification", "realizations")}
    result["posterior"] = {
        **drawn.describe(str(path)), "moved": moved,
        "moved_rad_s": None if moved is None else moved["omega"],
        "risk_sources": sources,
    }
    result["_study"] = study
    return result


def _design_variables(variables: str, bounds: str | None, grid: str | None,
                      omega: tuple[float, float, None], wob_scale: tuple[float, float],
                      string: Any) -> tuple[Any, ...]:
    """The ``--vars``, ``--bounds`` and ``--grid`` of robust-design as design variables."""
    from drillid.design.design_vector import SPEED, WOB_SCALE, DesignVariable

    names = [name.strip() for name in variables.split(",") if name.strip()]
    if not names or names[0] != SPEED:
        raise click.BadParameter(f"{variables!r}: the first design variable must be {SPEED}",
                                 param_hint="--vars")
    ranges: dict[str, tuple[float, float]] = {SPEED: omega[:2], WOB_SCALE: wob_scale}
    for item in filter(None, (part.strip() for part in (bounds or "").split(","))):
        name, equals, interval = item.partition("=")
        if not equals:
            raise click.BadParameter(f"{item!r}: give NAME=LOW:HIGH", param_hint="--bounds")
        ranges[name.strip()] = _interval(interval, "--bounds")
    drive_names = [name for name in names if name not in (SPEED, WOB_SCALE)]
    known = [parameter.name for parameter in string.top_drive.drive.parameters]
    for name in drive_names:
        if name not in known:
            raise click.BadParameter(
                f"{name!r} is neither omega, wob_scale nor a parameter of the "
                f"{string.top_drive.name} top drive"
                + (f" ({', '.join(known)})" if known else " (give one with --top-drive)"),
                param_hint="--vars")
        if name not in ranges:
            raise click.BadParameter(f"the drive parameter {name} needs its bounds: "
                                     f"--bounds {name}=LOW:HIGH", param_hint="--bounds")
    if grid is None:
        levels = [6, 4] if names == [SPEED, WOB_SCALE] else [5] + [4] * (len(names) - 1)
    else:
        try:
            levels = [int(v) for v in grid.lower().split("x")]
        except ValueError:
            levels = []
        if len(levels) != len(names):
            raise click.BadParameter(
                f"--grid must look like 6x4, one level count per variable of --vars "
                f"({len(names)}: e.g. {'x'.join(['5'] * len(names))}), got {grid!r}",
                param_hint="--grid")
    return tuple(DesignVariable(name, *ranges[name], count)
                 for name, count in zip(names, levels, strict=True))


def _interval(text: str | None, name: str) -> tuple[float, float] | None:
    """``LOW:HIGH`` -> (low, high), a search interval (HIGH > LOW, no step)."""
    if text is None:
        return None
    low, high, step = parse_range(text, name, single=False)
    if step is not None:
        raise click.BadParameter(f"{text!r}: give LOW:HIGH, a search interval (no STEP)",
                                 param_hint=name)
    return low, high


def describe_bistable(result: dict[str, Any]) -> str:
    """One line on the bistable speeds among those whose realizations were safe ('' if none)."""
    speeds = result.get("bistable_speeds") or []
    if not speeds:
        return ""
    checks = {d["omega"]: d["bistability"] for d in result["decisions"] if d.get("bistability")}
    first = checks[speeds[0]]
    runs = ", ".join(f"from {name} gamma = {g:.3g}" for name, g in first["gamma"].items())
    listed = ", ".join(f"{w:g}" for w in speeds)
    verdict = ("accepted as safe (--start steady)" if result.get("bistable_allowed") else
               "not called safe (--start steady accepts them)")
    return (f"bistable at {listed} rad/s: steady rotation and stick-slip coexist (at "
            f"{speeds[0]:g} rad/s {runs}); {verdict}")


def _posterior_speed(point: dict[str, Any], draws: Any, path: Path, etas_per_draw: int,
                     sampler: Any, search: Any) -> dict[str, Any]:
    """robust-speed over the posterior draws and eta; ``point`` is the point estimate's."""
    from drillid.design.posterior import PosteriorSampler, risk_sources

    drawn = PosteriorSampler.like(draws, sampler, etas_per_draw)
    search.fit(drawn, progress=lambda message: click.echo(f"posterior: {message}", err=True))
    result = search.to_dict(deterministic_threshold=point["deterministic_threshold"])
    for key in ("deterministic", "psd_scale_study", "start", "deterministic_start"):
        result[key] = point[key]
    low, high = search.omega_range
    at = search.omega_star_ if search.omega_star_ is not None else high
    n = (search.p_at_omega_star_ or {}).get("samples") or search.max_samples
    moved = (None if search.omega_star_ is None or point["omega_star"] is None
             else search.omega_star_ - point["omega_star"])
    result["point_estimate"] = {key: point[key] for key in (
        "omega_star", "omega_star_low", "omega_star_high", "p_at_omega_star", "status",
        "message", "realizations")}
    result["posterior"] = {
        **drawn.describe(str(path)), "moved_rad_s": moved,
        "risk_sources": {"omega": at, **risk_sources(drawn.gammas(at, int(n)),
                                                     drawn.groups(int(n)), search.threshold)},
    }
    return result


def describe_posterior(result: dict[str, Any]) -> str:
    """Lines on the point estimate's answer, how far the posterior moved it, and where the
    risk at the answer comes from."""
    posterior, point = result["posterior"], result["point_estimate"]
    sources = posterior["risk_sources"]
    lines = [f"with the point estimate alone (eta only): {point['message']}"]
    if posterior["moved_rad_s"] is not None:
        lines.append(f"the parameters' uncertainty moves the answer by "
                     f"{posterior['moved_rad_s']:+.3g} rad/s")
    if sources is None:
        return "\n".join([*lines, "the posterior design found no answer to split the risk at"])
    severe = sources["severe"]
    if severe["parameters"] is None:
        share = "cannot be split (" + severe["note"] + ")"
    else:
        share = (f"{100 * severe['parameters']:.0f} % of its variance comes from the "
                 f"parameters, {100 * severe['eta']:.0f} % from eta")
    gamma = sources["gamma"]
    gamma_share = ("" if gamma["parameters"] is None else
                   f"; of gamma's variance {100 * gamma['parameters']:.0f} % from the parameters")
    where = (f"at {sources['omega']:g} rad/s" if "omega" in sources
             else "at the answer")
    lines.append(f"{where}: P(severe) {sources['p_hat']:.3f} over "
                 f"{sources['realizations']} realizations ({sources['draws']} draws x "
                 f"{sources['etas_per_draw']} etas); {share}{gamma_share}")
    return "\n".join(lines)


def describe_deterministic(deterministic: dict[str, Any], threshold: float, high: float) -> str:
    """One line on the deterministic model's threshold speed (or why it has none)."""
    if deterministic["falls_below_at"] is not None:
        return (f"deterministic threshold: gamma < {threshold:g} above "
                f"{deterministic['falls_below_at']:.3f} rad/s")
    if deterministic["rises_above_at"] is not None:
        return (f"deterministic: gamma rises with the speed and exceeds {threshold:g} above "
                f"{deterministic['rises_above_at']:.3f} rad/s (no falling threshold)")
    return f"deterministic: gamma exceeds {threshold:g} at every speed up to {high:g} rad/s"


@click.command("design-report")
@out_file_option("Page to write; its figures go to figures/ beside it (default: "
                 "docs/design.md of the drillid checkout holding the working folder; required "
                 "elsewhere).")
@params_option(help="Parameter file.")
@string_option(help="String description.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: every available core).")
@quick_option("Short runs and few samples (for tests).")
@reports_errors
def design_report(out: Path | None, params: Path, string_path: Path, workers: int | None,
                  quick: bool) -> None:
    """Answer the paper's robust-speed question and write docs/design.md."""
    from drillid.reports.design_report import write_design_report
    from drillid.sweep.executors import SerialExecutor, make_executor

    out = page_default(out, "--out", "docs/design.md")
    executor = SerialExecutor() if workers == 1 else make_executor(workers)
    try:
        path = write_design_report(out, params, string_path, executor, quick=quick,
                                   progress=lambda message: click.echo(message, err=True))
    finally:
        executor.close()
    click.echo(f"wrote {path}")


@click.command("control-report")
@out_file_option("Page to write; its figures go to figures/ beside it (default: "
                 "docs/control.md of the drillid checkout holding the working folder; required "
                 "elsewhere).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: every available core).")
@quick_option("Short runs and few samples (for tests).")
@reports_errors
def control_report(out: Path | None, workers: int | None, quick: bool) -> None:
    """Run every top drive on the paper's case and write docs/control.md (resumable)."""
    from drillid.reports.control_report import write_control_report
    from drillid.sweep.executors import SerialExecutor, make_executor

    out = page_default(out, "--out", "docs/control.md")
    executor = SerialExecutor() if workers == 1 else make_executor(workers)
    try:
        path = write_control_report(out, executor, quick=quick,
                                    progress=lambda message: click.echo(message, err=True))
    finally:
        executor.close()
    click.echo(f"wrote {path}")
