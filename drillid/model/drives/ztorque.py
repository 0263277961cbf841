"""Impedance matching: the drive absorbs the waves coming up the pipe (Z-Torque)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drillid.model.drives.base import (
    DWARS_2015,
    DriveParameter,
    LinearController,
    StringProperties,
    TopDrive,
    register_top_drive,
)
from drillid.model.drives.pi import DEFAULT_INERTIA, INERTIA

#: The slow integral's corner ki / Z as a fraction of the string's first frequency.
INTEGRAL_PER_FREQUENCY = 0.1

MATCHED = DriveParameter(
    "impedance_N_m_s_rad", "N m s/rad", "motor torque per unit of speed error (the dashpot)",
    "Z = J sqrt(G rho) of the top section (matched: no reflection)", DWARS_2015)
COMPENSATION = DriveParameter(
    "inertia_compensation", "1",
    "fraction of the drive inertia its controller cancels by top-acceleration feedback",
    "1 (fully cancelled)", DWARS_2015, upper=1.0)
SLOW_INTEGRAL = DriveParameter(
    "ki_N_m_rad", "N m/rad", "slow integral gain holding the mean speed",
    f"{INTEGRAL_PER_FREQUENCY:g} omega_1 Z", DWARS_2015)


@register_top_drive
class ImpedanceMatching(TopDrive):
    """Motor torque ``Z_m (Omega - w_top) + ki integral(Omega - w_top) + c J w_top'``.

    With ``Z_m`` equal to the pipe's impedance and the inertia cancelled (``c = 1``), the top is
    a matched dashpot: a wave arriving from below leaves without reflection (R = 0) at every
    frequency above the slow integral's corner. Impedance: ``Z_d = Z_m + ki / s + s J (1 - c)``.
    """

    name = "ztorque"
    summary = "impedance matching: the drive is a dashpot of the pipe's impedance (Z-Torque)"
    citation = DWARS_2015
    parameters = (INERTIA, MATCHED, COMPENSATION, SLOW_INTEGRAL)

    def defaults(self, string: StringProperties) -> dict[str, float]:
        z = string.impedance_N_m_s_rad
        return {INERTIA.name: DEFAULT_INERTIA, MATCHED.name: z, COMPENSATION.name: 1.0,
                SLOW_INTEGRAL.name: INTEGRAL_PER_FREQUENCY * string.first_frequency_rad_s * z}

    def controller(self, values: Mapping[str, float]) -> LinearController:
        inertia, fraction = values[INERTIA.name], values[COMPENSATION.name]
        return LinearController(
            inertia_kg_m2=inertia * (1.0 - fraction),
            compensated_inertia_kg_m2=inertia * fraction,
            feedthrough=np.array([-values[SLOW_INTEGRAL.name], -values[MATCHED.name], 0.0]))

    def impedance(self, s: complex, values: Mapping[str, float]) -> complex:
        return (values[MATCHED.name] + values[SLOW_INTEGRAL.name] / s
                + s * values[INERTIA.name] * (1.0 - values[COMPENSATION.name]))
