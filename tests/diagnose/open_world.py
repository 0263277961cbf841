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
