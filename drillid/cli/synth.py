"""``drillid synth``: write a synthetic field-like record with one hidden effect."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import out_file_option, parse_assignments, reports_errors, speed_option
from drillid.errors import ConfigError


def _law_values(text: str | None) -> dict[str, float] | None:
    """``--law-values`` as overrides of the paper law's parameters, checked here.

    :func:`drillid.synth.generate` would refuse an unknown name or a value out of bounds too,
    but only after building the record's inputs and without naming the option; checking first
    names ``--law-values`` and the parameter, and lists the names that exist.
    """
    from drillid.model.law import BitRockLaw

    values = parse_assignments(text, "--law-values")
    if values is None:
        return None
    parameters = BitRockLaw.named("paper").parameters
    unknown = sorted(set(values) - set(parameters.names))
    if unknown:
        raise ConfigError(f"--law-values: unknown parameter(s) {', '.join(unknown)} of the "
                          f"paper's law; known: {', '.join(parameters.names)}")
    try:
        parameters.resolve(values)
    except ConfigError as error:
        raise ConfigError(f"--law-values: {error}") from None
    return values


def _top_oscillation(text: str | None) -> dict[str, float] | None:
    """``--top-oscillation AMPLITUDE:PERIOD_S`` as ``generate``'s ``top_speed_oscillation``.

    The bounds (:data:`drillid.synth.TOP_SPEED_OSCILLATION`) are checked here, before the
    simulation and naming the option; whether the hidden effect varies the top speed at all is
    ``generate``'s check, which knows the effect.
    """
    if text is None:
        return None
    from drillid.synth import TOP_SPEED_OSCILLATION

    parts = [part.strip() for part in text.split(":")]
    if len(parts) != 2:
        raise ConfigError(f"--top-oscillation {text!r} must look like AMPLITUDE:PERIOD_S "
                          "(e.g. 0.1:5.4: 10 % of --omega with a 5.4 s period)")
    try:
        amplitude, period = (float(part) for part in parts)
    except ValueError:
        raise ConfigError(f"--top-oscillation {text!r}: AMPLITUDE and PERIOD_S must be numbers "
                          "(e.g. 0.1:5.4)") from None
    oscillation = {"oscillation_amplitude": amplitude, "oscillation_period_s": period}
    try:
        TOP_SPEED_OSCILLATION.resolve(oscillation)
    except ConfigError as error:
        raise ConfigError(f"--top-oscillation: {error}") from None
    return oscillation


@click.command("synth")
@click.option("--hidden", default="none", show_default=True,
              help="Effect hidden in the record (stiction, viscous, rock_drift, "
                   "rock_drift_depth, wob_coupling, sensor_lag, top_drive) or 'none'.")
@out_file_option("Output file, .csv or .parquet; the data card is written next to it (.toml).",
                 required=True)
@click.option("--eta-scale", default=1.0, show_default=True, type=float,
              help="Multiplies the standard deviation of eta (1: the paper's PSD).")
@click.option("--duration", default=600.0, show_default=True, type=float,
              help="Record length [s].")
@speed_option(help="Top-drive speed [rad/s].")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="Seed; the record is a deterministic function of the options.")
@click.option("--sample-rate", default=50.0, show_default=True, type=float,
              help="Sample rate of the record [Hz].")
@click.option("--smoothing", default=0.1, show_default=True, type=float,
              help="Moving-average window [s]; 0 disables smoothing.")
@click.option("--speed-noise", default=None, type=float,
              help="Bit-speed sensor noise std [rad/s] (default 0.05).")
@click.option("--torque-noise", default=None, type=float,
              help="Torque sensor noise std [N m] (default 100).")
@click.option("--law-values", default=None, metavar="NAME=VALUE,...",
              help="Overrides of the paper law's true values (b0, b1, b2, b3, b4, b5, beta1, "
                   "beta2), e.g. 'b2=2.0,b3=2.0,b4=0.3,b5=1.1': a velocity-weakening law whose "
                   "bit fully sticks, which the printed law never does.")
@click.option("--top-oscillation", default=None, metavar="AMPLITUDE:PERIOD_S",
              help="With a hidden effect that varies the top speed (--hidden top_drive): make "
                   "it the pure oscillation omega (1 + AMPLITUDE sin(2 pi t / PERIOD_S + phase)) "
                   "instead of a wander and ripple, e.g. 0.1:5.4.")
@click.option("--no-card", is_flag=True, default=False, help="Do not write the TOML data card.")
@reports_errors
def synth(hidden: str, out: Path, eta_scale: float, duration: float, omega: float, seed: int,
          sample_rate: float, smoothing: float, speed_noise: float | None,
          torque_noise: float | None, law_values: str | None, top_oscillation: str | None,
          no_card: bool) -> None:
    """Simulate the paper's field string and write what a downhole sub would record.

    The record holds bit speed, torque on bit, top speed, weight on bit and depth at 50 Hz with
    sensor noise and window-average smoothing. Its data card says it is synthetic and, in
    [data.how_made], how it was made (including the hidden effect, for people to check) and
    the command that makes it again.
    """
    from drillid.synth import write_record

    # Both are parsed before the simulation, so a typo costs no run.
    overrides = _law_values(law_values)
    oscillation = _top_oscillation(top_oscillation)
    noise: dict[str, float] = {}
    if speed_noise is not None:
        noise["bit_speed_rad_s"] = speed_noise
    if torque_noise is not None:
        noise["torque_on_bit_Nm"] = torque_noise
    data_path, card_path = write_record(
        out, None if hidden.lower() == "none" else hidden, card=not no_card,
        eta_scale=eta_scale, duration=duration, omega=omega, seed=seed,
        sample_rate_hz=sample_rate, smoothing_s=smoothing, sensor_noise=noise,
        law_values=overrides, top_speed_oscillation=oscillation,
    )
    click.echo(f"wrote {data_path}")
    if card_path is not None:
        click.echo(f"wrote {card_path}")
