"""Viscous drag: a torque on bit proportional to the bit speed.

Physics
-------
Drilling mud sheared between the bit (and the BHA) and the borehole wall resists rotation with a
torque that grows linearly with speed for a Newtonian fluid in laminar Couette flow; Jansen
(1993), cited by the paper for the string model, carries such viscous damping on the string and
the BHA. Lumped at the bit, the effect adds

    extra torque = c * w

with ``c`` [N m s/rad] the viscous coefficient. It opposes motion in both directions.

Identifiability
---------------
Over a measured speed range the law's own speed term ``b2 w^b4 / (1 + b3 w^b5)`` can absorb a
term linear in speed: changing ``b2..b5`` reproduces ``c w`` to within the noise on most field
records. The diagnosis should then report the effect as *not identifiable* rather than present
or absent; it only becomes separable from the base law with data over a wide speed range (a
clear linear rise at high speed, beyond the weakening part of the speed term).
"""

from __future__ import annotations

from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet

JANSEN = (
    "Jansen J.D. (1993), Nonlinear dynamics of oilwell drillstrings, PhD thesis, TU Delft "
    "(viscous mud damping on string and BHA); default value a drillid choice"
)


@register_effect
class Viscous(Effect):
    """Linear viscous drag ``c w`` added to the torque on bit."""

    name = "viscous"
    summary = "torque proportional to bit speed, from mud shearing between bit/BHA and the wall"
    parameters = ParameterSet.of(
        [
            parameter("coefficient", "N m s/rad", 50.0, 0.0, 1.0e4, JANSEN,
                      "viscous drag coefficient: extra torque per rad/s of bit speed"),
        ]
    )
    confounded_with = (
        "the base law's speed term b2 w^b4 / (1 + b3 w^b5) absorbs a term linear in speed over "
        "the measured range (adjusting b2..b5); report as not identifiable unless the fit with "
        "the effect is clearly better out of sample"
    )

    def extra_torque(self, inputs, p):
        return p["coefficient"] * inputs.speed
