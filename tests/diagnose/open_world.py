"""Hidden effects that no effect of drillid's library holds, for the open-world discovery tests.

Each is a modifier of the independent generator (:mod:`tests.twins.generator`, which shares no
code with drillid): a torque modulated once per bit revolution, a torque in weight on bit
times speed, a delay of the speed channel, a torque step at a depth. None is a registered
effect; the tests check that the discovery finds where each lives, writes a term that removes
most of what it adds, and finds nothing on records without one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from tests.twins import TwinSpec, make_record

#: Once-per-revolution modulation: relative amplitude and phase (a bit that bites harder on one
#: side, a bent collar).
REVOLUTION_AMPLITUDE = 0.05
REVOLUTION_PHASE = 0.7
#: Torque in WOB times speed [N m per (N rad/s)]: 1.2 kN m at 100 kN and 12 rad/s.
WOB_SPEED = 1.0e-3
#: Delay of the speed channel [s] (a gyro behind the strain gauges).
SPEED_DELAY_S = 0.1
#: Torque step at a depth: relative size, and where (record's start depth + this) [m].
STEP_SIZE = 0.04
STEP_AFTER_M = 1.2


def revolution(state: Mapping[str, float]) -> tuple[float, float]:
    """The torque modulated once per bit revolution."""
    return 1.0 + REVOLUTION_AMPLITUDE * math.sin(state["angle"] + REVOLUTION_PHASE), 0.0


def wob_speed(state: Mapping[str, float]) -> tuple[float, float]:
    """A torque in weight on bit times bit speed."""
    return 1.0, WOB_SPEED * state["wob_N"] * max(state["w"], 0.0)


def speed_delay(time_s: np.ndarray, channels: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The speed channel recorded ``SPEED_DELAY_S`` late."""
    speed = channels["bit_speed_rad_s"]
    return {**channels, "bit_speed_rad_s": np.interp(time_s - SPEED_DELAY_S, time_s, speed)}


def depth_step(start_m: float) -> Callable[[Mapping[str, float]], tuple[float, float]]:
    """The torque ``STEP_SIZE`` higher past ``start_m + STEP_AFTER_M`` (a harder formation)."""
    boundary = start_m + STEP_AFTER_M

    def modifier(state: Mapping[str, float]) -> tuple[float, float]:
        return (1.0 + STEP_SIZE if state["depth_m"] > boundary else 1.0), 0.0

    return modifier


#: name -> (spec changes, expected (variable, kind) of the first finding, the variables that
#: count as right for it).
HIDDEN: dict[str, dict[str, Any]] = {
    "revolution": {"torque_modifier": revolution,
                   "expected": [("bit_angle_rad", "order 1")]},
    "wob_speed": {"torque_modifier": wob_speed, "wob_rel_std": 0.15,
                  "expected": [("wob_N x bit_speed_rad_s", "interaction")]},
    "speed_delay": {"measurement_modifier": speed_delay,
                    "expected": [("bit_speed_rad_s", "lag")]},
    # Depth grows with time on a record (ROP follows WOB), so a step in depth is also a step
    # in time: either coordinate names it.
    "depth_step": {"depth_step": True,
                   "expected": [("depth_m", "step"), ("time_s", "step")]},
}


def hidden_record(name: str, seed: int = 3, duration_s: float = 600.0,
                  **changes: Any) -> tuple[Any, Any, list[tuple[str, str]]]:
    """(frame, truth, expected first findings) of a record with the hidden effect ``name``."""
    entry = dict(HIDDEN[name])
    expected = entry.pop("expected")
    base = TwinSpec(regime="paper", duration_s=duration_s, seed=seed, **changes)
    if entry.pop("depth_step", False):
        entry["torque_modifier"] = depth_step(base.depth_start_m)
    frame, truth = make_record(replace(base, **entry))
    return frame, truth, expected


def null_record(seed: int, duration_s: float = 600.0, **changes: Any) -> tuple[Any, Any]:
    """A record with nothing hidden: the paper's law, eta and the sensor noise."""
    return make_record(TwinSpec(regime="paper", duration_s=duration_s, seed=seed, **changes))


# ------------------------------------------------------------------------------ oracles
# The hidden effects' exact forms as drillid effects (test code, registered by the tests that
# use them): the model a user would have if they knew what was missing. The error an effect
# adds to a model that lacks it is the baseline's cross-validated MSE minus this oracle's on
# the same record. A record without the effect is not that reference when the effect changes
# the dynamics: the stick-slip cycle itself differs (other turning points, other stick
# phases), and part of that difference is error no term of the law can remove.
ORACLE_CITATION = "tests/diagnose/open_world.py: the form the twin hides, its value fitted"


def register_oracles() -> dict[str, str]:
    """Register the oracle effects; hidden name -> oracle effect name (measurement artefacts,
    which leave the dynamics alone, have none: their reference is the record without them)."""
    import casadi as ca

    from drillid.model.effects._data import column_of
    from drillid.model.effects.base import Effect, parameter, register_effect
    from drillid.parameters import ParameterSet

    @register_effect
    class OracleRevolution(Effect):
        name = "oracle_revolution"
        summary = "the hidden once-per-revolution modulation, exact form"
        requires = ("bit_angle_rad",)
        parameters = ParameterSet.of([
            parameter("sin", "1", 0.0, -0.5, 0.5, ORACLE_CITATION, "sin(theta) amplitude"),
            parameter("cos", "1", 0.0, -0.5, 0.5, ORACLE_CITATION, "cos(theta) amplitude"),
        ])

        def torque_scale(self, inputs, p):
            angle = inputs.channels["bit_angle_rad"]
            return 1.0 + p["sin"] * ca.sin(angle) + p["cos"] * ca.cos(angle)

    @register_effect
    class OracleWobSpeed(Effect):
        name = "oracle_wob_speed"
        summary = "the hidden torque in WOB times speed, exact form"
        requires = ("wob_N",)
        parameters = ParameterSet.of([
            parameter("coefficient", "N m/(N rad/s)", 0.0, -1e-2, 1e-2, ORACLE_CITATION,
                      "torque per unit WOB times bit speed"),
        ])

        def extra_torque(self, inputs, p):
            return p["coefficient"] * inputs.channels["wob_N"] * ca.fmax(inputs.speed, 0.0)

    @register_effect
    class OracleDepthStep(Effect):
        name = "oracle_depth_step"
        summary = "the hidden torque step at a depth, exact form (the boundary known)"
        requires = ("depth_m",)
        parameters = ParameterSet.of([
            parameter("size", "1", 0.0, -0.5, 0.5, ORACLE_CITATION, "relative step"),
            parameter("boundary_m", "m", 0.0, -1e5, 1e5, ORACLE_CITATION, "step depth"),
        ])
        fixed = ("boundary_m",)

        def guess(self, data=None):
            values = self.parameters.defaults()
            if data is not None:
                values["boundary_m"] = float(np.min(column_of(data, "depth_m", self.name))
                                             + STEP_AFTER_M)
            return values

        def torque_scale(self, inputs, p):
            return 1.0 + p["size"] * ca.if_else(inputs.channels["depth_m"] > p["boundary_m"],
                                                 1.0, 0.0)

    return {"revolution": "oracle_revolution", "wob_speed": "oracle_wob_speed",
            "depth_step": "oracle_depth_step"}
