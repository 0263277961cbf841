"""Stiction: a static friction peak at low bit speed (Stribeck effect).

Physics
-------
Dry friction between cutters and rock is larger at rest than in sliding; as the bit speeds up the
friction torque falls from its static value to the sliding (Coulomb) level over a characteristic
*Stribeck speed*. This velocity weakening at low speed is what makes a bit stop and stay stopped
(full stick phases): the string must wind up past the static peak before the bit breaks free.
The paper's law has none of it — its speed term rises from zero as ``w^b4`` — and, with the
printed parameters, the simulated bit never truly sticks, while field records show long stick
phases. This effect adds the classical exponential Stribeck peak (Armstrong-Helouvry, Dupont &
Canudas de Wit 1994) with the Gaussian exponent 2:

    extra torque = s * exp(-(w / ws)^2) * tanh(b1_ref w)

``s`` [N m] is the height of the peak above the law's Coulomb level ``-b0`` at w -> 0+, ``ws``
[rad/s] its width. The ``tanh`` makes the peak odd in ``w`` (it opposes motion both ways) and
switches it with the same steepness as the law's Coulomb term at the paper's ``b1``; it is a
regularisation, not a physical parameter, so it is fixed rather than fitted.

Identifiability
---------------
The peak is a bump that *decays* with speed, which neither the Coulomb term (a step) nor the
speed term ``b2 w^b4 / (1 + b3 w^b5)`` (zero at rest, rising) can produce. It is identifiable
when the data hold slipping samples at speeds below and around ``ws`` (the acceleration out of
stick and the deceleration into stick). If ``ws`` is much smaller than the slowest slipping
samples the peak is invisible; if ``ws`` is large compared with the measured range, the peak
and a lower ``b2`` with a higher Coulomb level ``-b0`` trade off. During stick the law does not
set the torque at all (static equilibrium), so stick samples carry no information on ``s``.
"""

from __future__ import annotations

import casadi as ca

from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet

STRIBECK = (
    "Armstrong-Helouvry B., Dupont P., Canudas de Wit C. (1994), A survey of models, analysis "
    "tools and compensation methods for the control of machines with friction, Automatica "
    "30(7):1083-1138 (exponential Stribeck friction model)"
)

#: Steepness [s/rad] of the sign regularisation, the paper's b1 (Eq. 11), so the peak switches
#: on exactly where the law's Coulomb term does.
SIGN_STEEPNESS_S_RAD = 938.0


@register_effect
class Stiction(Effect):
    """Stribeck peak ``s exp(-(w/ws)^2) tanh(938 w)`` added to the torque on bit."""

    name = "stiction"
    summary = (
        "static friction peak at low bit speed that decays to the sliding level over a Stribeck "
        "speed (Armstrong-Helouvry et al. 1994)"
    )
    parameters = ParameterSet.of(
        [
            parameter("gain", "N m", 1000.0, 0.0, 5.0e4, STRIBECK,
                      "height of the static peak above the Coulomb level at w -> 0+"),
            parameter("speed", "rad/s", 1.0, 0.02, 20.0, STRIBECK,
                      "Stribeck speed: the peak falls to 1/e of its height at w = speed"),
        ]
    )
    confounded_with = (
        "with a Stribeck speed larger than about a third of the measured speed range the peak "
        "trades off against a higher Coulomb level (-b0) and a lower gain b2; with a Stribeck "
        "speed below the slowest slipping samples it is not identifiable at all"
    )

    def extra_torque(self, inputs, p):
        w = inputs.speed
        return p["gain"] * ca.exp(-((w / p["speed"]) ** 2)) * ca.tanh(SIGN_STEEPNESS_S_RAD * w)

    def switch_widths(self, inputs, p):
        return {"speed": ca.fmin(1.0 / SIGN_STEEPNESS_S_RAD, p["speed"])}
