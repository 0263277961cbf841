"""The input table of a run: eta, top speed, its derivative and the law's channels in time.

The C driver interpolates this table linearly at every step (clamped at both ends); a table of
one row means constant inputs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drillid.channels import STATE_CHANNELS
from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw

__all__ = ["input_table"]


def input_table(
    law: BitRockLaw,
    omega: float,
    duration: float,
    eta: np.ndarray | None = None,
    top_speed: np.ndarray | None = None,
    channels: Mapping[str, np.ndarray | float] | None = None,
    input_dt: float = 0.02,
) -> tuple[np.ndarray, float]:
    """Rows of ``[eta, omega, omega_dot, channels...]`` on a uniform grid from t = 0.

    Parameters
    ----------
    law
        The bit-rock law; its ``channels`` name the extra columns, in order.
    omega
        Constant top speed [rad/s], used when ``top_speed`` is None.
    duration
        Simulated time [s]; series must cover it.
    eta, top_speed, channels
        Series sampled every ``input_dt`` from t = 0 (channels may be constants); see
        :meth:`drillid.simulate.runner.Simulator.run`.
    input_dt
        Spacing of the series [s].

    Returns
    -------
    table, input_dt
        The contiguous table and its row spacing (1 s for a single row of constants).

    Raises
    ------
    ConfigError
        For unknown or missing channels, series of different lengths or too short, non-finite
        values, or eta at or below -1.
    """
    channels = dict(channels or {})
    unknown = sorted(set(channels) - set(law.channels))
    if unknown:
        raise ConfigError(
            f"channel(s) {', '.join(unknown)} are not used by the law "
            f"(it uses: {', '.join(law.channels) or 'none'})"
        )
    given_state = sorted(set(channels) & STATE_CHANNELS)
    if given_state:
        raise ConfigError(
            f"channel(s) {', '.join(given_state)} are made by the run from its own state (the "
            "bit's angle is its integrated speed); do not pass them"
        )
    # The run fills its state channels itself (the driver's angle_slot); their columns of the
    # table stay zero.
    channels.update({c: 0.0 for c in law.channels if c in STATE_CHANNELS})
    missing = [c for c in law.channels if c not in channels]
    if missing:
        raise ConfigError(
            f"the law's effects need the channel(s) {', '.join(missing)}: pass them as "
            "channels={name: value or series}"
        )
    series = {"eta": eta, "top_speed": top_speed, **channels}
    lengths = {n: np.asarray(v).size for n, v in series.items()
               if v is not None and np.ndim(v) > 0}
    if lengths:
        if len(set(lengths.values())) > 1:
            raise ConfigError(f"input series have different lengths: {lengths}")
        n_rows = next(iter(lengths.values()))
        if not (math.isfinite(input_dt) and input_dt > 0):
            raise ConfigError(f"input_dt must be positive, got {input_dt}")
        if (n_rows - 1) * input_dt < duration - 1e-9:
            raise ConfigError(
                f"input series cover {(n_rows - 1) * input_dt:g} s but the run lasts "
                f"{duration:g} s; supply at least {math.ceil(duration / input_dt) + 1} samples"
            )
    else:
        n_rows, input_dt = 1, 1.0
    table = np.zeros((n_rows, 3 + len(law.channels)))
    table[:, 0] = 0.0 if eta is None else np.asarray(eta, dtype=float)
    if top_speed is None:
        table[:, 1] = omega
    else:
        speed = np.asarray(top_speed, dtype=float)
        table[:, 1] = speed
        table[:, 2] = np.gradient(speed, input_dt) if n_rows > 1 else 0.0
    for k, name in enumerate(law.channels):
        table[:, 3 + k] = np.asarray(channels[name], dtype=float)
    if not np.all(np.isfinite(table)):
        raise ConfigError("input series contain NaN or inf; clean or mask them first")
    if eta is not None and np.min(table[:, 0]) <= -1.0:
        raise ConfigError("eta must stay above -1 (the fluctuation would reverse the torque)")
    return np.ascontiguousarray(table), float(input_dt)
