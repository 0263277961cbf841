"""Top drive: the measured top speed drives the string instead of a constant Omega.

Physics
-------
The paper drives the string at a constant top speed Omega. A real top drive is itself a
controlled motor: its speed ripples with the torque fed back from the string (soft-torque and
speed controllers are designed to do exactly that), and the driller changes the set point. When
the top speed varies, a model driven by its mean mispredicts the timing and amplitude of the
cycles even with the right bit-rock law.

This effect is ``level = "dynamic"``: it changes the string's drive, not the bit-rock law, so it
has no law hooks and no parameters, and a law-level fit (torque against bit speed) is blind to
it. Simulations apply it by passing the measured top speed, resampled at ``input_dt``, as
``Simulator.run(omega, duration, top_speed=frame["top_speed_rad_s"])``; the string then
receives both the measured speed and its derivative (``np.gradient``) as boundary input.

Identifiability
---------------
Needs a top-speed channel whose variation is larger than its noise; glitches of that channel
(common in the lab record) must be masked or filled first, or they are fed into the string.
The diagnosis (:mod:`drillid.diagnose.dynamic`) finds a slowly varying drive in the slow bit
speed, and a top speed oscillating near the stick-slip period, which the slow speed averages
out, by a harmonic F-test on the top-speed channel (:mod:`drillid.diagnose.spectral`).
Synthetic records make either (:func:`drillid.synth.generate`, ``top_speed_oscillation``).
"""

from __future__ import annotations

from drillid.model.effects.base import Effect, register_effect


@register_effect
class TopDrive(Effect):
    """The measured top-drive speed drives the string (simulation-level effect)."""

    name = "top_drive"
    summary = (
        "the measured top-drive speed, not a constant Omega, drives the string (dynamic level: "
        "applied by Simulator.run(top_speed=...))"
    )
    level = "dynamic"
    requires = ("top_speed_rad_s",)
    # A constant top speed would make the effect invisible in a synthetic record.
    varied_channels = ("top_speed_rad_s",)

    def simulation_inputs(self, signals):
        return {"top_speed": signals["top_speed_rad_s"]}
