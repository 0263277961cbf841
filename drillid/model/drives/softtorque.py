"""Torque feedback: the speed set point yields to the string's torque (soft-torque systems)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drillid.model.drives.base import (
    KYLLINGSTAD_HALSEY_1988,
    KYLLINGSTAD_NESSJOEN_2009,
    DriveParameter,
    LinearController,
    StringProperties,
    TopDrive,
    register_top_drive,
)
from drillid.model.drives.pi import INERTIA, INTEGRAL, PROPORTIONAL, stiff_gains

#: The high-pass corner as a fraction of the string's first frequency: the feedback acts on the
#: stick-slip oscillation (near the first frequency) and leaves the mean speed to the PI loop.
FILTER_PER_FREQUENCY = 0.2

FEEDBACK = DriveParameter(
    "feedback_impedance_N_m_s_rad", "N m s/rad",
    "torque per unit of set-speed reduction: the drive yields like a dashpot of this impedance",
    "Z = J sqrt(G rho) of the top section (a matched dashpot)", KYLLINGSTAD_HALSEY_1988,
    lower=1e-9)
FILTER = DriveParameter(
    "filter_frequency_rad_s", "rad/s", "corner of the high-pass filter on the measured torque",
    f"{FILTER_PER_FREQUENCY:g} omega_1", KYLLINGSTAD_HALSEY_1988, lower=1e-9)


@register_top_drive
class SoftTorque(TopDrive):
    """A stiff PI speed loop whose set point is lowered by the high-passed string torque.

    Set speed ``Omega - HP(T_top) / Z_s`` with ``HP(s) = s / (s + omega_h)``: above the corner
    the top turns slower when the string's torque rises, as a dashpot of impedance ``Z_s``
    would, so the waves coming up the pipe are absorbed instead of reflected; below it the PI
    loop holds the mean speed. One state, the low-passed torque ``l`` (``l' = omega_h (T_top -
    l)``); the integral of the modified speed error is ``-delta - l / (omega_h Z_s)``.
    Impedance: ``Z_d = (s J + K) / (1 + K HP(s) / Z_s)``, ``K = kp + ki / s``.
    """

    name = "softtorque"
    summary = ("stiff PI speed loop with high-passed torque feedback on the set speed "
               "(soft-torque systems)")
    citation = f"{KYLLINGSTAD_HALSEY_1988}; {KYLLINGSTAD_NESSJOEN_2009}"
    parameters = (INERTIA, PROPORTIONAL, INTEGRAL, FEEDBACK, FILTER)

    def defaults(self, string: StringProperties) -> dict[str, float]:
        return {**stiff_gains(string), FEEDBACK.name: string.impedance_N_m_s_rad,
                FILTER.name: FILTER_PER_FREQUENCY * string.first_frequency_rad_s}

    def controller(self, values: Mapping[str, float]) -> LinearController:
        kp, ki = values[PROPORTIONAL.name], values[INTEGRAL.name]
        z_s, corner = values[FEEDBACK.name], values[FILTER.name]
        return LinearController(
            inertia_kg_m2=values[INERTIA.name],
            state_matrix=np.array([[-corner]]),
            input_matrix=np.array([[0.0, 0.0, corner]]),
            output_matrix=np.array([kp / z_s - ki / (corner * z_s)]),
            feedthrough=np.array([-ki, -kp, -kp / z_s]),
        )

    def impedance(self, s: complex, values: Mapping[str, float]) -> complex:
        gain = values[PROPORTIONAL.name] + values[INTEGRAL.name] / s
        high_pass = s / (s + values[FILTER.name])
        return (s * values[INERTIA.name] + gain) / (1 + gain * high_pass / values[FEEDBACK.name])
