"""Rock drift: rock strength changing slowly during the record, in time or with depth.

Physics
-------
In the drag-bit model of Detournay & Defourny (1992) the torque on bit is proportional to the
rock's intrinsic specific energy (the energy to cut a unit volume), so a bit drilling into a
harder or softer layer sees its whole torque-speed curve scaled up or down. Over a record of
minutes the change is slow and, to first order, linear. The paper attributes part of the
cycle-to-cycle fluctuation of its field data to "the variation of the soil mechanical
properties during the drilling". Two variants scale the total torque on bit:

``rock_drift`` (needs only time)
    ``scale = 1 + k (t - t_ref) / t_scale``
``rock_drift_depth`` (needs ``depth_m``)
    ``scale = 1 + k (d - d_ref) / d_scale``

Use the depth variant when a depth channel exists: strength belongs to the rock, so depth is
the physical coordinate; the time variant is the fallback for records without depth (and the
right one for a drift that is not a rock property, such as bit wear).

Data-derived constants
----------------------
``t_ref, t_scale`` (``d_ref, d_scale``) are the midpoint and half-span of the record's time
(depth), set by :meth:`guess` from the data and listed in ``fixed``: a fit must hold them. Then
``(t - t_ref) / t_scale`` runs from -1 to 1 and ``k`` is the relative change of rock strength
from the middle of the record to either end, a dimensionless number comparable across records.

Identifiability
---------------
At a constant rate of penetration depth is linear in time and the two variants are the same
model; only one of them should be offered to the diagnosis for such a record. A linear drift is
also partly confounded with a slow drift of the weight on bit (``wob_coupling``) when WOB
itself trends, and with the low-frequency part of eta's PSD over records shorter than a few
minutes.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from drillid.model.effects._data import centre_and_half_span, column_of
from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet

DETOURNAY_DEFOURNY = (
    "Detournay E., Defourny P. (1992), A phenomenological model for the drilling action of drag "
    "bits, Int. J. Rock Mech. Min. Sci. 29(1):13-23 (torque proportional to the rock's "
    "intrinsic specific energy)"
)
DATA_DERIVED = "drillid choice: set from the data by guess() (midpoint and half-span), held fixed"


@register_effect
class RockDrift(Effect):
    """Total torque scaled by ``1 + k (t - t_ref) / t_scale``: rock strength drifting in time."""

    name = "rock_drift"
    summary = (
        "rock strength drifting linearly in time over the record, scaling the whole torque "
        "(Detournay & Defourny 1992)"
    )
    parameters = ParameterSet.of(
        [
            parameter("k", "1", 0.0, -0.9, 0.9, DETOURNAY_DEFOURNY,
                      "relative change of rock strength from mid-record to either end"),
            parameter("t_ref", "s", 300.0, -math.inf, math.inf, DATA_DERIVED,
                      "reference time: middle of the record"),
            parameter("t_scale", "s", 300.0, 1e-6, math.inf, DATA_DERIVED,
                      "half-span of the record's time"),
        ]
    )
    #: Data-derived constants (local names): set by guess(data), held fixed by fits.
    fixed: ClassVar[tuple[str, ...]] = ("t_ref", "t_scale")
    #: The reference time is an instant of the record's clock.
    clock_parameters: ClassVar[tuple[str, ...]] = ("t_ref",)
    confounded_with = (
        "identical to rock_drift_depth at a constant rate of penetration; partly confounded "
        "with wob_coupling when the weight on bit trends, and with eta's lowest frequencies on "
        "short records"
    )
    coordinate: ClassVar[str] = "time_s"

    def guess(self, data: Any | None = None) -> dict[str, float]:
        values = self.parameters.defaults()
        if data is not None:
            centre, half_span = centre_and_half_span(column_of(data, self.coordinate, self.name))
            values[self.fixed[0]], values[self.fixed[1]] = centre, half_span
        return values

    def _coordinate(self, inputs):
        return inputs.time

    def torque_scale(self, inputs, p):
        names = self.fixed
        return 1.0 + p["k"] * (self._coordinate(inputs) - p[names[0]]) / p[names[1]]


@register_effect
class RockDriftDepth(RockDrift):
    """Total torque scaled by ``1 + k (d - d_ref) / d_scale``: rock strength varying with depth."""

    name = "rock_drift_depth"
    summary = (
        "rock strength varying linearly with bit depth, scaling the whole torque "
        "(Detournay & Defourny 1992)"
    )
    parameters = ParameterSet.of(
        [
            parameter("k", "1", 0.0, -0.9, 0.9, DETOURNAY_DEFOURNY,
                      "relative change of rock strength from mid-record depth to either end"),
            parameter("d_ref", "m", 1000.0, -math.inf, math.inf, DATA_DERIVED,
                      "reference depth: middle of the record's depth range"),
            parameter("d_scale", "m", 1.0, 1e-9, math.inf, DATA_DERIVED,
                      "half-span of the record's depth range"),
        ]
    )
    fixed = ("d_ref", "d_scale")
    clock_parameters = ()
    requires = ("depth_m",)
    varied_channels = ("depth_m",)
    confounded_with = (
        "identical to rock_drift (time) at a constant rate of penetration; partly confounded "
        "with wob_coupling when the weight on bit trends"
    )
    coordinate = "depth_m"

    def _coordinate(self, inputs):
        return inputs.channels["depth_m"]
