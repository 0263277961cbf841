"""A complete user effect: turbulent mud drag, a torque growing with the square of bit speed.

Load it with ``drillid ... --effect-file docs/examples/my_effect.py`` or from Python::

    from drillid.model.effects import load_effect_file
    from drillid.model.law import BitRockLaw

    load_effect_file("docs/examples/my_effect.py")          # -> ["turbulent_drag"]
    law = BitRockLaw.named("paper", effects=["turbulent_drag"])
    law.parameters.names[-1]                                # 'turbulent_drag_coefficient'

Physics: in turbulent flow the wall shear stress of the mud grows with the square of the
sliding speed, so the drag torque on the bit and BHA is ``c2 w |w|`` (odd in ``w``: it opposes
motion in both directions). Compare the built-in ``viscous`` effect (laminar, ``c w``).
"""

from __future__ import annotations

import casadi as ca

from drillid.model.effects import Effect, register_effect
from drillid.parameters import Parameter, ParameterSet


@register_effect
class TurbulentDrag(Effect):
    """Quadratic drag ``c2 w |w|`` added to the torque on bit."""

    # Registry name: an identifier, unique among all effects.
    name = "turbulent_drag"
    # One sentence of physical meaning, shown by reports and `drillid effects`.
    summary = "mud drag in turbulent flow: a torque proportional to the square of bit speed"
    # Parameters with local names; the law prefixes them with "turbulent_drag_".
    parameters = ParameterSet.of(
        [
            Parameter(
                "coefficient", "N m s^2/rad^2", 2.0, 0.0, 1.0e3,
                "drillid example: default a guess, not from a source",
                "drag torque per (rad/s)^2 of bit speed",
            ),
        ]
    )
    # Canonical data columns needed beyond time, speed and torque (none here).
    requires = ()
    # What the effect cannot be told apart from; the diagnosis reports it.
    confounded_with = "the viscous effect and the weakening part of the base law's speed term"

    # Hooks (override only what the effect changes): kinematics, speed_factor, extra_torque,
    # torque_scale. `inputs` has .speed, .acceleration, .time, .channels (CasADi symbols);
    # `p` maps the local parameter names to symbols. Use casadi functions (ca.fabs, ca.exp,
    # ca.tanh...), not numpy: the same expression is code-generated into the integrator.
    def extra_torque(self, inputs, p):
        return p["coefficient"] * inputs.speed * ca.fabs(inputs.speed)
