"""Channels a record implies without recording them: the bit's angle.

A rotating machine's faults repeat once per revolution (a worn or unbalanced bit, a bent
collar, a cutter that bites harder than the others), so a torque that depends on where the bit
points is a physical effect no downhole channel shows directly. The bit's angle is the integral
of its speed; every record with a bit speed implies it. Effects may ``require`` a derived
channel like a measured one: :func:`drillid.data.prepared.prepare_data` computes it from the
record, and a simulation computes it from its own state (the integrator integrates the bit
speed it solves for; :data:`STATE_CHANNELS`).

The angle starts at zero at the record's first sample: only its increments are physical (a
once-per-revolution modulation ``sin(theta + phase)`` carries its own phase), and a simulation
starts its angle at zero at its own first step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drillid.errors import DataError

__all__ = ["BIT_ANGLE", "DERIVED_CHANNELS", "STATE_CHANNELS", "DerivedChannel", "bit_angle",
           "derivable", "derive"]

#: Name of the bit-angle channel [rad].
BIT_ANGLE = "bit_angle_rad"


def bit_angle(time: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """The bit's angle [rad]: the bit speed integrated by the trapezoidal rule, 0 at the start.

    Parameters
    ----------
    time
        Sample times [s], increasing.
    speed
        Bit speed [rad/s], gap-free (fill masked samples first).
    """
    time = np.asarray(time, dtype=float)
    speed = np.asarray(speed, dtype=float)
    if time.shape != speed.shape or time.ndim != 1:
        raise DataError(f"time {time.shape} and speed {speed.shape} must be 1-D of one length")
    if not np.all(np.isfinite(speed)):
        raise DataError("the bit speed has gaps: fill them before integrating the angle")
    increments = 0.5 * (speed[1:] + speed[:-1]) * np.diff(time)
    return np.concatenate([[0.0], np.cumsum(increments)])


@dataclass(frozen=True)
class DerivedChannel:
    """A channel computed from a record's own columns.

    Attributes
    ----------
    name
        Canonical name (what an effect ``requires``).
    unit
        SI unit.
    description
        One line: what it is and how it is computed.
    sources
        The columns it is computed from.
    compute
        ``compute(time, columns) -> values`` with ``columns`` the gap-free source columns by
        name.
    """

    name: str
    unit: str
    description: str
    sources: tuple[str, ...]
    compute: Callable[[np.ndarray, dict[str, np.ndarray]], np.ndarray]


DERIVED_CHANNELS: dict[str, DerivedChannel] = {
    BIT_ANGLE: DerivedChannel(
        BIT_ANGLE, "rad", "the bit's angle: its speed integrated (trapezoid), 0 at the start",
        ("bit_speed_rad_s",),
        lambda time, columns: bit_angle(time, columns["bit_speed_rad_s"]),
    ),
}

#: Derived channels a simulation makes from its own state (the driver integrates the bit
#: speed), so a law that needs them can be simulated without any input series.
STATE_CHANNELS: frozenset[str] = frozenset({BIT_ANGLE})


def derivable(name: str, columns: object) -> bool:
    """Whether the channel ``name`` is derived and its sources are among ``columns``."""
    channel = DERIVED_CHANNELS.get(name)
    return channel is not None and all(source in columns for source in channel.sources)


def derive(name: str, time: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    """The derived channel ``name`` from the gap-free source ``columns`` on ``time``."""
    if name not in DERIVED_CHANNELS:
        raise DataError(f"{name!r} is not a derived channel; derived: "
                        f"{', '.join(DERIVED_CHANNELS)}")
    channel = DERIVED_CHANNELS[name]
    missing = [source for source in channel.sources if source not in columns]
    if missing:
        raise DataError(f"the channel {name} is computed from {', '.join(missing)}, which the "
                        "record lacks")
    return np.asarray(channel.compute(np.asarray(time, dtype=float), columns), dtype=float)
