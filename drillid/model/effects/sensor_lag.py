"""Sensor lag: the torque channel is delayed relative to the speed channel.

Physics
-------
Downhole subs measure speed (gyro, magnetometer) and torque (strain gauges) with different
sensors and filters; each anti-alias filter and the recording pipeline delay their channel, and
the delays need not match. If the torque channel lags the speed channel by ``tau`` seconds, the
torque recorded at time ``t`` belongs to the speed at ``t - tau``:

    T_measured(t) = tob( w(t - tau), a(t - tau) ).

The law sees that speed through the ``kinematics`` hook, to first order in ``tau``:

    w(t - tau) ~= w(t) - tau a(t).

The acceleration is left as measured: its first-order correction needs the jerk, which the law
does not receive. It enters the paper's law only through the hysteresis switch
``tanh(beta2 a)``, which is saturated (``beta2 |a| > 3``) through most of the slip phase, where a
small shift of ``a`` changes nothing. Where the acceleration crosses zero (at the speed peak and
around stick) the switch is sharp and a lag moves it in time by ``tau``; there this first-order
form does not capture the lag (the test suite measures both regimes).

Validity
--------
The expansion holds while ``tau`` is much shorter than the time over which the acceleration
changes, i.e. ``tau << `` the slip rise time (about 1 s in field stick-slip; the break-away from
stick is the sharpest event). The neglected term is ``tau^2 j / 2`` with ``j`` the jerk, so the
speed error stays below ``0.01 w_max`` when ``tau < sqrt(0.02 w_max / j_max)``. Measured on
synthetic records of the field string at 12.6 rad/s (``drillid.synth``, 50 Hz): with the
paper's law ``w_max`` = 26 rad/s and ``j_max`` = 59 rad/s^3, so ``tau`` up to about 100 ms;
with a stiction peak the break-away from stick is sharper (``j_max`` = 550 rad/s^3) and the
bound drops to about 30 ms. Longer delays should be corrected in the data (shift the
channel) before fitting. Beyond the bound the effect still detects a lag but underestimates it:
hidden lags of 60 ms (paper's eta) and 150 ms (5 times it) come out between half the true
value and the true value (asserted in ``tests/diagnose/test_hidden_effects.py``).

``tau > 0``: torque lags speed; ``tau < 0``: speed lags torque.

In a simulation this hook makes the *physical* bit-rock torque respond to a delayed speed,
which is not what a sensor lag is; the effect therefore ``acts_on`` the measurement: synthetic
records (:mod:`drillid.synth`) simulate the plain law and :meth:`SensorLag.measure` shifts the
recorded torque channel, exactly (interpolated), not to first order.
"""

from __future__ import annotations

import numpy as np

from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet


@register_effect
class SensorLag(Effect):
    """Law evaluated at ``w - tau a``: the torque channel lags the speed channel by ``tau``."""

    name = "sensor_lag"
    summary = (
        "the torque channel is delayed by tau relative to the speed channel (different sensor "
        "filters); first order, valid for tau much shorter than the slip rise time"
    )
    prefix = "lag_"
    parameters = ParameterSet.of(
        [
            parameter("tau", "s", 0.0, -0.2, 0.2,
                      "drillid choice: bounds from the first-order validity limit (tau << slip "
                      "rise time, about 1 s)",
                      "delay of the torque channel behind the speed channel"),
        ]
    )
    confounded_with = (
        "partly confounded with hysteresis: a lag also opens a loop in the torque-speed plane, "
        "but one whose width grows with acceleration linearly (tau a) instead of saturating "
        "(tanh(beta2 a))"
    )

    acts_on = "measurement"
    measurement_summary = "torque channel delayed by lag_tau"

    def kinematics(self, inputs, p):
        return inputs.speed - p["tau"] * inputs.acceleration, inputs.acceleration

    def measure(self, time, channels, p):
        # The torque recorded at t is the torque at t - tau.
        torque = channels["torque_on_bit_Nm"]
        return {**channels, "torque_on_bit_Nm": np.interp(time - p["tau"], time, torque)}
