"""``drillid sweep``: Monte Carlo stability sweep of the stochastic model over the top speed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from drillid.cli.common import (
    apply_top_drive,
    check_steady_window,
    executor_options,
    format_seconds,
    reports_errors,
    run_options,
    severity_threshold_option,
    speed_range_option,
    start_option,
    step_option,
)

#: A sweep estimated to take longer than this [s] says so before it starts.
LONG_RUN_S = 60.0
#: Longest run timed for the estimate [s]; longer runs are timed on this length and scaled.
PROBE_DURATION_S = 5000.0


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


def estimate_seconds(config: Any, realizations: int, workers: int) -> tuple[float, float]:
    """Wall time of ``realizations`` runs of ``config`` on ``workers`` workers, by timing one.

    Two realizations (at the grid's middle speed, their full duration up to
    :data:`PROBE_DURATION_S`, scaled beyond) are run in this process after a warm-up that
    loads the compiled kernels, and the faster counts; nothing is stored.

    Parameters
    ----------
    config
        The :class:`~drillid.sweep.plan.SweepConfig` (its step already chosen).
    realizations
        Realizations still to run.
    workers
        Workers sharing them.

    Returns
    -------
    tuple of float
        (the estimate [s], the measured time of one realization [s]).
    """
    import dataclasses
    import time

    from drillid.model.gaussian import realization_seed

    spec = config.simulation_spec()
    probe = min(float(config.duration), PROBE_DURATION_S)
    scale = float(config.duration) / probe
    if scale > 1.0:
        spec = dataclasses.replace(spec, duration=probe, steady_from=spec.steady_from / scale)
    simulator = spec.build()
    omega = config.omegas[len(config.omegas) // 2]
    simulator.simulator.run(omega, min(probe, 1.0), simulator.values)  # loads the kernels
    times = []
    for sample in range(2):  # the faster of two: the less disturbed by other processes
        started = time.perf_counter()
        simulator.realization(omega, probe, realization_seed(config.root_seed, 0, sample))
        times.append(time.perf_counter() - started)
    each = min(times) * scale
    return realizations * each / max(workers, 1), each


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

    Checked before it starts: --duration must leave a steady-state window of at least one
    period of the string's first torsional mode, and a sweep expected to take over a minute
    prints its estimated time. Ctrl-C stops it at once, keeping what is stored.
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
    check_steady_window(string, duration, steady_from)
    config = SweepConfig.from_parameters(model, string, omega_grid(start, stop, step), samples,
                                         duration=duration, steady_from=steady_from,
                                         root_seed=seed, dt=dt, start=initial)
    executor = (DaskExecutor(scheduler, connect_timeout).connect() if scheduler
                else LocalExecutor(workers))
    _announce(config, out, int(getattr(executor, "workers", 1)))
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


def _announce(config: Any, out: Path, workers: int) -> None:
    """Print (on stderr) how long the sweep is expected to take, when that is long."""
    from drillid.sweep.store import CONFIG_FILE, ResultStore

    total = config.samples * len(config.omegas)
    stored = len(ResultStore(out).done()) if (out / CONFIG_FILE).is_file() else 0
    remaining = max(total - stored, 0)
    if remaining == 0:
        return
    seconds, each = estimate_seconds(config, remaining, workers)
    if seconds < LONG_RUN_S:
        return
    resumed = f" ({stored:,} already stored)" if stored else ""
    click.echo(f"estimated {format_seconds(seconds)}: {remaining:,} realizations{resumed} of "
               f"{config.duration:g} s, {each * 1e3:.0f} ms each, on {workers} worker"
               f"{'s' if workers != 1 else ''}. Results are stored as they arrive: Ctrl-C "
               f"stops, and the same command resumes", err=True)
