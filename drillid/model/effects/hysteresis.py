"""The paper's hysteresis: the speed term is larger while the bit accelerates, Eq. (11)-(12)."""

from __future__ import annotations

import casadi as ca

from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import PAPER, ParameterSet


@register_effect
class Hysteresis(Effect):
    """Forward and backward branches of the torque-speed loop.

    The speed-dependent term of the law is multiplied by ``1 + beta1 tanh(beta2 a)`` (Eq. 12):
    while the bit accelerates the torque sits up to ``beta1`` above the mean curve, while it
    decelerates up to ``beta1`` below, so the loop is bounded by ``1 +/- beta1``.
    """

    name = "hysteresis"
    summary = (
        "torque on the speed term is higher while the bit accelerates than while it decelerates "
        "(Real et al. 2018; Eq. 11-12)"
    )
    prefix = ""  # keep the paper's names beta1, beta2
    parameters = ParameterSet.of(
        [
            parameter("beta1", "1", 0.14, 0.0, 0.9, f"{PAPER}, Eq. (12)",
                      "half-height of the hysteresis loop relative to the speed term"),
            parameter("beta2", "s^2/rad", 10.6, 1e-3, 1e3, f"{PAPER}, Eq. (12)",
                      "sharpness of the switch between branches with bit acceleration"),
        ]
    )

    def speed_factor(self, inputs, p):
        return 1.0 + p["beta1"] * ca.tanh(p["beta2"] * inputs.acceleration)

    def switch_widths(self, inputs, p):
        return {"acceleration": 1.0 / p["beta2"]}
