"""The effect library: one module per physical effect, registered by name.

Import :func:`get_effect` to instantiate one by name; :data:`EFFECTS` is the registry.
"""

from drillid.model.effects import (  # noqa: F401  (each module registers its effect)
    hysteresis,
    rock_drift,
    sensor_lag,
    stiction,
    top_drive,
    viscous,
    wob_coupling,
)
from drillid.model.effects.base import (
    EFFECTS,
    Effect,
    LawInputs,
    available_effects,
    get_effect,
    load_effect_file,
    register_effect,
)

__all__ = [
    "EFFECTS",
    "Effect",
    "LawInputs",
    "available_effects",
    "get_effect",
    "load_effect_file",
    "register_effect",
]
