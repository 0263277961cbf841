"""WOB coupling: the torque on bit scales with the measured weight on bit.

Physics
-------
In the drag-bit model of Detournay & Defourny (1992) both the cutting and the frictional
components of the torque grow with the weight on bit (WOB); in the frictional regime, which
dominates for worn bits, torque and weight are proportional (``T = mu gamma a W / 2``). Field
WOB varies by tens of percent as the driller feeds the string and as axial vibrations come and
go, and the torque follows. The effect scales the total torque on bit by

    scale = (W / W_ref) ^ k

with ``W`` the measured ``wob_N``, ``W_ref`` a data-derived reference (the record's median
WOB, set by :meth:`guess` and held fixed) and ``k`` the exponent: 1 for the proportional
(frictional) regime, 0 for no coupling. The ratio is floored at 1e-3 so a bit lifted off bottom
(W <= 0) gives a tiny, finite torque instead of a complex number.

Identifiability
---------------
``k`` is identifiable only if WOB varies over the record independently of the bit speed; a WOB
that trends steadily is partly confounded with ``rock_drift``. ``W_ref`` is not a free
parameter: it only fixes where the scale is 1, which the base law's ``b0`` already sets.
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
import numpy as np

from drillid.model.effects._data import column_of
from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet

DETOURNAY_DEFOURNY = (
    "Detournay E., Defourny P. (1992), A phenomenological model for the drilling action of drag "
    "bits, Int. J. Rock Mech. Min. Sci. 29(1):13-23 (torque proportional to WOB in the "
    "frictional regime)"
)
#: Floor of W / W_ref (bit off bottom).
RATIO_FLOOR = 1e-3


@register_effect
class WobCoupling(Effect):
    """Total torque scaled by ``(wob / wob_ref) ^ k``."""

    name = "wob_coupling"
    prefix = "wob_"
    summary = (
        "torque on bit scales with the measured weight on bit, (W / W_ref)^k "
        "(Detournay & Defourny 1992)"
    )
    parameters = ParameterSet.of(
        [
            parameter("exponent", "1", 1.0, 0.0, 3.0, DETOURNAY_DEFOURNY,
                      "exponent k of the WOB ratio: 1 proportional (frictional), 0 no coupling"),
            parameter("reference_N", "N", 1.0e5, 1.0, 1.0e8,
                      "drillid choice: median WOB of the record, set by guess(), held fixed",
                      "reference weight on bit W_ref at which the scale is 1"),
        ]
    )
    fixed: ClassVar[tuple[str, ...]] = ("reference_N",)
    requires = ("wob_N",)
    varied_channels = ("wob_N",)
    confounded_with = (
        "a WOB that only trends over the record is partly confounded with rock_drift; the "
        "reference WOB trades off exactly with b0 and is therefore held fixed"
    )

    def guess(self, data: Any | None = None) -> dict[str, float]:
        values = self.parameters.defaults()
        if data is not None:
            wob = column_of(data, "wob_N", self.name)
            values["reference_N"] = float(max(np.median(wob), 1.0))
        return values

    def torque_scale(self, inputs, p):
        ratio = ca.fmax(inputs.channels["wob_N"] / p["reference_N"], RATIO_FLOOR)
        return ca.exp(p["exponent"] * ca.log(ratio))
