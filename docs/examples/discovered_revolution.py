"""Discovered effect ``discovered``: a relative torque modulation once per revolution.

Found by ``drillid diagnose field_data/open_world_record.toml --law paper --discover
--write-effect discovered_revolution.py --json diagnosis.json`` on
field_data/open_world_record.toml (2026-12-21, drillid 0.1.0).

What the residual of the model depended on (variance explained out of sample,
family-wise p-value):

- the torque is modulated once per bit revolution: explains 49.8% of the residual's variance out
  of sample (p = 0.005)

The form (sparse regression of the residual; values with 95 % intervals):

    T = T_law x (1 + (-0.03368 +/- 0.0015) sin(1 theta) + (0.001965 +/- 0.0011) cos(1 theta))

This is an ordinary drillid effect: edit it freely (the defaults are the values
found, the bounds 10 times their size). Score it like a library effect:

    drillid diagnose DATA --law paper --effect-file THIS_FILE --effects discovered --json OUT
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from drillid.model.effects.base import Effect, parameter, register_effect
from drillid.parameters import ParameterSet

FOUND_BY = 'drillid diagnose --discover on field_data/open_world_record.toml (2026-12-21): drillid diagnose field_data/open_world_record.toml --law paper --discover --write-effect discovered_revolution.py --json diagnosis.json'


@register_effect
class Discovered(Effect):
    """A relative torque modulation once per revolution (found by drillid diagnose --discover)."""

    name = 'discovered'
    prefix = 'discovered_'
    discovered = True
    summary = 'found by drillid diagnose --discover: a relative torque modulation once per revolution'
    requires = ('bit_angle_rad',)
    confounded_with = (
        "a form found in one record's residual: the law's own parameters may "
        "take up part of it when refitted jointly, which the diagnosis's "
        "identifiability check reports"
    )
    parameters = ParameterSet.of([
        parameter(
            'order1_sin',
            '1',
            -0.03367884806246493,
            -0.5,
            0.5,
            FOUND_BY,
            'a relative torque modulation once per revolution (torque_scale)',
        ),
        parameter(
            'order1_cos',
            '1',
            0.0019647802179934195,
            -0.5,
            0.5,
            FOUND_BY,
            'a relative torque modulation once per revolution (torque_scale)',
        ),
    ])
    fixed: ClassVar[tuple[str, ...]] = ()

    def torque_scale(self, inputs: Any, p: Any) -> Any:
        # The whole torque scales by 1 + the terms.
        w, a, t = inputs.speed, inputs.acceleration, inputs.time
        ch = inputs.channels
        return 1.0 + (p['order1_sin'] * (ca.sin(1 * ch['bit_angle_rad'])) +
                      p['order1_cos'] * (ca.cos(1 * ch['bit_angle_rad'])))
