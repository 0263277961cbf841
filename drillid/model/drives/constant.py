"""The paper's drive: the top turns at the set speed whatever the string does."""

from __future__ import annotations

from drillid.model.drives.base import TopDrive, register_top_drive
from drillid.parameters import PAPER


@register_top_drive
class ConstantSpeed(TopDrive):
    """An infinitely stiff drive: the top node is clamped in the frame rotating at Omega (Eq. 4).

    Its impedance is infinite, so every wave arriving at the top is reflected with R = -1.
    """

    name = "constant"
    summary = "the top turns at the set speed (the paper's clamped top, Eq. 4)"
    citation = f"{PAPER}, Eq. (4)"
    clamped = True

    def impedance(self, s, values):
        return complex("inf")
