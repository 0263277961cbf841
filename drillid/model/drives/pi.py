"""A stiff PI speed controller: the conventional drive."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drillid.model.drives.base import (
    AARSNES_SHOR_2018,
    KYLLINGSTAD_NESSJOEN_2009,
    DriveParameter,
    LinearController,
    StringProperties,
    TopDrive,
    register_top_drive,
)

#: Motor and gearbox inertia referred to the string when none is given [kg m^2]: of the order of
#: the paper's whole string (894 kg m^2), the value of the issue's independent check.
DEFAULT_INERTIA = 1000.0
#: A stiff speed loop: P gain this many times the pipe's impedance reflects (100 - 1) / (100 + 1)
#: = 98 % of a wave at the top (conventional speed controllers are stiff).
STIFF_GAIN_PER_IMPEDANCE = 100.0
#: The integral's corner ki / kp as a fraction of the string's first frequency: well below it,
#: so the integral holds the mean speed and leaves the oscillation to the P term.
INTEGRAL_CORNER_PER_FREQUENCY = 0.2

INERTIA = DriveParameter(
    "inertia_kg_m2", "kg m^2", "motor and gearbox inertia referred to the string",
    f"{DEFAULT_INERTIA:g} kg m^2", "drillid choice (of the order of the string's own inertia)")
PROPORTIONAL = DriveParameter(
    "kp_N_m_s_rad", "N m s/rad", "proportional gain: motor torque per unit of speed error",
    f"{STIFF_GAIN_PER_IMPEDANCE:g} Z (Z = J sqrt(G rho) of the top section)",
    KYLLINGSTAD_NESSJOEN_2009)
INTEGRAL = DriveParameter(
    "ki_N_m_rad", "N m/rad", "integral gain: motor torque per radian of lag behind the set angle",
    f"{INTEGRAL_CORNER_PER_FREQUENCY:g} omega_1 kp (omega_1: the string's first frequency)",
    AARSNES_SHOR_2018)


def stiff_gains(string: StringProperties) -> dict[str, float]:
    """The default stiff speed loop on ``string`` (used by ``pi`` and by ``softtorque``)."""
    kp = STIFF_GAIN_PER_IMPEDANCE * string.impedance_N_m_s_rad
    return {INERTIA.name: DEFAULT_INERTIA, PROPORTIONAL.name: kp,
            INTEGRAL.name: INTEGRAL_CORNER_PER_FREQUENCY * string.first_frequency_rad_s * kp}


@register_top_drive
class ProportionalIntegral(TopDrive):
    """Motor torque ``kp (Omega - w_top) + ki integral(Omega - w_top)`` on the drive inertia.

    The integral of the speed error is minus the top's lag behind the set angle, so the drive
    needs no state of its own. Impedance seen by the pipe: ``Z_d(s) = kp + ki / s + s J``; a
    stiff loop (kp >> Z) reflects the waves like the clamped top, a zero loop is a free end.
    """

    name = "pi"
    summary = "PI speed controller on the motor inertia (the conventional, stiff drive)"
    citation = f"{AARSNES_SHOR_2018}; {KYLLINGSTAD_NESSJOEN_2009}"
    parameters = (INERTIA, PROPORTIONAL, INTEGRAL)

    def defaults(self, string: StringProperties) -> dict[str, float]:
        return stiff_gains(string)

    def controller(self, values: Mapping[str, float]) -> LinearController:
        return LinearController(
            inertia_kg_m2=values[INERTIA.name],
            feedthrough=np.array([-values[INTEGRAL.name], -values[PROPORTIONAL.name], 0.0]))

    def impedance(self, s: complex, values: Mapping[str, float]) -> complex:
        return values[PROPORTIONAL.name] + values[INTEGRAL.name] / s + s * values[INERTIA.name]
