"""``drillid synth``: write a synthetic field-like record with one hidden effect."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import out_file_option, reports_errors, speed_option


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
@click.option("--no-card", is_flag=True, default=False, help="Do not write the TOML data card.")
@reports_errors
def synth(hidden: str, out: Path, eta_scale: float, duration: float, omega: float, seed: int,
          sample_rate: float, smoothing: float, speed_noise: float | None,
          torque_noise: float | None, no_card: bool) -> None:
    """Simulate the paper's field string and write what a downhole sub would record.

    The record holds bit speed, torque on bit, top speed, weight on bit and depth at 50 Hz with
    sensor noise and window-average smoothing. Its data card says it is synthetic and, in
    [data.how_made], how it was made (including the hidden effect, for people to check).
    """
    from drillid.synth import write_record

    noise: dict[str, float] = {}
    if speed_noise is not None:
        noise["bit_speed_rad_s"] = speed_noise
    if torque_noise is not None:
        noise["torque_on_bit_Nm"] = torque_noise
    data_path, card_path = write_record(
        out, None if hidden.lower() == "none" else hidden, card=not no_card,
        eta_scale=eta_scale, duration=duration, omega=omega, seed=seed,
        sample_rate_hz=sample_rate, smoothing_s=smoothing, sensor_noise=noise,
    )
    click.echo(f"wrote {data_path}")
    if card_path is not None:
        click.echo(f"wrote {card_path}")
