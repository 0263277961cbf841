"""``drillid sweep``: Monte Carlo stability sweep of the stochastic model over the top speed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from drillid.cli.common import (
    apply_top_drive,
    executor_options,
    reports_errors,
    run_options,
    severity_threshold_option,
    speed_range_option,
    start_option,
    step_option,
)


def load_model(params: Path, string_path: Path,
               top_drive: tuple[str, dict[str, float]] | None = None) -> tuple[Any, Any]:
    """The parameter file and the string (driven by ``top_drive``, the ``--top-drive`` choice,
    when given), with string-level values of a calibrated file.

    Returns
    -------
    tuple
        (:class:`~drillid.model.params_io.ModelParameters`,
        :class:`~drillid.model.string.StringDescription`).
    """
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription

    model = ModelParameters.read(params)
    string = apply_top_drive(StringDescription.from_toml(string_path), top_drive)
    return model, model.apply_to_string(string)


@click.command()
@run_options()
@speed_range_option("6:27:1", "Top speeds START:STOP:STEP in rad/s (STOP included; 10:10:1 is "
                    "the one speed 10).")
@click.option("--samples", type=int, default=500, show_default=True,
              help="Realizations per speed (the paper: 500).")
@click.option("--steady-from", type=float, default=None,
              help="Start of the steady-state window [s]; default the second half of each run.")
@severity_threshold_option()
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Results folder (created; an existing sweep there is resumed).")
@executor_options()
@click.option("--connect-timeout", type=float, default=10.0, show_default=True,
              help="Seconds to wait for the Dask scheduler.")
@click.option("--chunk", type=int, default=None,
              help="Realizations per task (default: about 8 tasks per worker, at most 25).")
@step_option()
@start_option("Initial state of every realization.", destination="initial")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show a progress bar with the ETA.")
@reports_errors
def sweep(params: Path, string_path: Path, top_drive: tuple[str, dict[str, float]] | None,
          duration: float, seed: int,
          omega: tuple[float, float, float | None], samples: int, steady_from: float | None,
          threshold: float, out: Path, workers: int | None, scheduler: str | None,
          connect_timeout: float, chunk: int | None, dt: float | str, progress: bool,
          initial: str = "rest") -> None:
    """Estimate the statistics of the stick-slip severity over a range of top speeds.

    Per speed: mean severity, its 5-95 % band and P(gamma > threshold) with a Wilson interval,
    plus the convergence function of Eq. (17). Results are stored as they arrive in
    OUT/results (Parquet, one row per realization); rerunning the same command resumes an
    interrupted sweep. Writes OUT/summary.json, OUT/summary.csv, OUT/envelope.png and
    OUT/convergence.png.
    """
    from drillid.errors import SweepError
    from drillid.plots.stochastic import plot_convergence, plot_envelope
    from drillid.sweep.executors import DaskExecutor, LocalExecutor
    from drillid.sweep.plan import SweepConfig, omega_grid
    from drillid.sweep.run import run_sweep

    start, stop, step = omega
    if step is None:
        raise SweepError(f"--omega {start:g}:{stop:g} needs a step, START:STOP:STEP (e.g. "
                         "6:27:1, or 10:10:1 for one speed)")
    if scheduler and workers is not None:
        raise click.UsageError("--workers sets the local pool; with --scheduler the cluster's "
                               "workers are used: give one or the other")
    model, string = load_model(params, string_path, top_drive)
    config = SweepConfig.from_parameters(model, string, omega_grid(start, stop, step), samples,
                                         duration=duration, steady_from=steady_from,
                                         root_seed=seed, dt=dt, start=initial)
    executor = (DaskExecutor(scheduler, connect_timeout).connect() if scheduler
                else LocalExecutor(workers))
    try:
        outcome = run_sweep(config, out, executor, threshold=threshold, chunk=chunk,
                            progress=progress)
    except KeyboardInterrupt:
        click.echo(f"interrupted: the results stored in {out} are kept; run the same command "
                   "again to resume", err=True)
        raise SystemExit(130) from None
    outcome.summary.to_csv(out / "summary.csv", index=False)
    plot_envelope(outcome.summary, out / "envelope.png", threshold)
    if outcome.convergence.size:
        plot_convergence(outcome.convergence, out / "convergence.png")
    click.echo(f"{outcome.computed} realizations computed, {outcome.already_stored} already "
               f"stored, {outcome.n_failed} failed; {outcome.wall_s:.1f} s on {outcome.executor}"
               f" ({outcome.workers} workers)")
    columns = ["omega", "n", "gamma_mean", "gamma_q05", "gamma_q95", "p_exceed",
               "p_exceed_low", "p_exceed_high", "gamma_deterministic"]
    click.echo(outcome.summary[columns].to_string(index=False, float_format="%.3f"))
    speed = outcome.document["speed_p_exceed"]
    click.echo(f"speed where P(gamma > {threshold:g}) = 5 %: "
               + (f"{speed['speed']:.2f} rad/s" if speed["speed"] is not None
                  else f"none ({speed['note']})"))
    click.echo(f"wrote {out / 'summary.json'}, {out / 'envelope.png'}")
