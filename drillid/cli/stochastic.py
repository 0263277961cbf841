"""``drillid stochastic``: one speed of the stochastic model, Figs 7-10 of the paper."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    check_steady_window,
    report_option,
    reports_errors,
    run_options,
    speed_option,
    write_json,
)


@click.command()
@run_options()
@speed_option(help="Top speed [rad/s] (the field record: 12.6).")
@click.option("--cycles", type=click.IntRange(min=1), default=750, show_default=True,
              help="Stick-slip cycles to collect for the densities (the paper: 750).")
@click.option("--max-realizations", type=click.IntRange(min=1), default=50, show_default=True,
              help="Upper bound on the runs used to collect the cycles.")
@report_option("Folder for the figures and stochastic.json.", required=True, aliases=("--out",))
@reports_errors
def stochastic(params: Path, string_path: Path, top_drive: tuple[str, dict[str, float]] | None,
               duration: float, seed: int, omega: float,
               cycles: int, max_realizations: int, report_dir: Path) -> None:
    """Make the paper's Figs 7-10 for one top speed of the stochastic model.

    Two realizations of eta (Fig. 7), torque against bit speed for one realization (Fig. 8),
    deterministic against stochastic steady state (Fig. 9) and the densities of the stick and
    slip durations over at least --cycles cycles (Fig. 10), plus REPORT/stochastic.json.
    """
    from drillid.cli.sweep import load_model
    from drillid.errors import ConfigError
    from drillid.model.gaussian import realization_seed
    from drillid.plots import stochastic as plots
    from drillid.simulate.stochastic import StochasticSimulator, stick_slip_statistics

    model, string = load_model(params, string_path, top_drive)
    check_steady_window(string, duration)
    if model.psd is None:
        raise ConfigError(f"{params} has no [psd] table: the stochastic model needs the PSD of "
                          "eta (see calibration/paper.toml)")
    simulator = StochasticSimulator(string, model.law, model.values, model.psd)
    times, etas = simulator.process(duration).times, simulator.process(duration).sample_many(
        [realization_seed(seed, 0, 0), realization_seed(seed, 0, 1)])
    figure_7 = plots.plot_eta_realizations(times, etas, report_dir / "fig07_eta.png")
    stochastic_run = simulator.run(omega, duration, realization_seed(seed, 0, 0))
    deterministic_run = simulator.run(omega, duration, None)
    figure_8 = plots.plot_torque_speed(stochastic_run, report_dir / "fig08_torque_speed.png")
    window = (0.6 * duration, 0.65 * duration)  # 1200-1300 s of a 2000-s run, as Fig. 9
    figure_9 = plots.plot_steady_state(deterministic_run, stochastic_run,
                                       report_dir / "fig09_steady_state.png", window)
    statistics = stick_slip_statistics(simulator, omega, min_cycles=cycles, duration=duration,
                                       root_seed=seed, max_realizations=max_realizations,
                                       progress=True)
    figure_10 = plots.plot_stick_slip_densities(statistics, report_dir / "fig10_stick_slip.png")
    summary = {
        "omega_rad_s": omega,
        "eta_std_psd": model.psd.std(),
        "eta_std_realizations": [float(e.std()) for e in etas],
        "gamma_stochastic": simulator.metrics(stochastic_run).gamma,
        "gamma_deterministic": simulator.metrics(deterministic_run).gamma,
        "stick_slip": statistics.summary(),
        "figures": [figure_7, figure_8, figure_9, figure_10],
        "params": str(params),
    }
    write_json(report_dir / "stochastic.json", summary)
    if not statistics.sticks:
        click.echo(f"the bit never sticks at {omega:g} rad/s with these parameters (minimum "
                   "speed above the stick threshold): no stick phase, Fig. 10 is empty")
    else:
        click.echo(f"{statistics.n_cycles} cycles from {statistics.n_realizations} realizations:"
                   f" mean stick {statistics.stick_durations_s.mean():.2f} s, mean slip "
                   f"{statistics.slip_durations_s.mean():.2f} s")
    click.echo(f"wrote {report_dir}")
