"""Starting values of a law fit: from the data, perturbed, or near an effect's "off" value.

Ipopt finds the optimum nearest its start, so every fit of the law starts from values the data
suggest rather than from the parameter defaults alone: the torque level ``b0`` is the
closed-form least-squares scale (:func:`least_squares_b0`; the law is linear in ``b0``), the
hysteresis switch ``beta2`` acts over the record's accelerations, and effects guess their own
parameters (:meth:`drillid.model.effects.Effect.guess`). :func:`perturbed_starts` spreads
further deterministic starts around the first (the law fit's multi-start) and
:func:`weak_effect_start` starts a new effect weak (the diagnosis' second start).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drillid.data.prepared import PreparedData
from drillid.identify.problem import EXPONENT_GAP
from drillid.model.law import BitRockLaw

__all__ = ["least_squares_b0", "perturbed_starts", "starting_values", "weak_effect_start"]


def least_squares_b0(law: BitRockLaw, prepared: PreparedData,
                     values: Mapping[str, float]) -> float:
    """The ``b0`` that fits the usable torque best with every other parameter at ``values``.

    The law is linear in ``b0``, so this is a closed-form least-squares scale; it follows the
    record's torque level whether that is 3 N m (lab rig) or 10 kN m (field). Clipped to the
    bounds; the default when the law's shape vanishes on the samples.
    """
    used = prepared.used
    unit = law.evaluate(prepared.speed[used], prepared.acceleration[used],
                        {**values, "b0": -1.0}, prepared.time[used],
                        {c: v[used] for c, v in prepared.channels.items()})
    denominator = float(np.dot(unit, unit))
    if denominator <= 0 or not math.isfinite(denominator):
        return law.parameters["b0"].default
    b0 = -float(np.dot(unit, prepared.torque[used])) / denominator
    lower, upper = law.parameters["b0"].lower, law.parameters["b0"].upper
    return float(np.clip(b0, lower, upper))


def starting_values(law: BitRockLaw, prepared: PreparedData,
                    fixed: Mapping[str, float] | None = None,
                    base: Mapping[str, float] | None = None) -> dict[str, float]:
    """Starting values of a law fit: defaults, effect guesses, ``base``, then ``fixed``.

    Without ``base`` two parameters are guessed from the data: ``beta2 = 3 / median |a|`` (so
    the switch ``tanh(beta2 a)`` acts over the record's accelerations), or, when the record's
    turning points are left out (the switch is sharper than the record resolves),
    ``beta2 = atanh(0.999) / min |a|`` (saturated on every sample kept); and ``b0`` by
    :func:`least_squares_b0`. ``base`` (e.g. a fitted parent model) replaces the defaults and
    nothing is re-guessed. Effects supply their own guesses (:meth:`Effect.guess`).
    """
    used = prepared.used
    values = law.parameters.defaults()
    for effect in law.effects:
        for name, value in effect.guess(prepared.frame[used]).items():
            values[effect.parameter_prefix() + name] = float(value)
    if base is None and "beta2" in values:
        magnitude = np.abs(prepared.acceleration[used])
        typical = float(np.median(magnitude))
        parameter = law.parameters["beta2"]
        if prepared.reasons.get("turning_point", 0) and float(np.min(magnitude)) > 0:
            # The turning points are left out (drillid.identify.preprocessing): the record says
            # the switch is sharper than it resolves, so it starts saturated on every sample
            # kept; a start that spreads it over the accelerations lies in the basin of a soft
            # switch, which fits the kept samples nearly as well and the curve worse.
            values["beta2"] = float(np.clip(math.atanh(0.999) / float(np.min(magnitude)),
                                            parameter.lower, parameter.upper))
        elif typical > 0:
            values["beta2"] = float(np.clip(3.0 / typical, parameter.lower, parameter.upper))
    if base is not None:
        values.update({k: float(v) for k, v in base.items() if k in values})
    values.update({k: float(v) for k, v in (fixed or {}).items()})
    if base is None:
        values["b0"] = least_squares_b0(law, prepared, values)
    return values


def perturbed_starts(law: BitRockLaw, prepared: PreparedData, first: Mapping[str, float],
                     fixed: Mapping[str, float], bounds: Mapping[str, tuple[float, float]],
                     count: int, seed: int) -> list[dict[str, float]]:
    """``count`` deterministic starts around ``first`` (``first`` itself not included).

    Each free parameter but ``b0`` is perturbed log-normally (sigma 0.5) when positive, by a
    normal step of a tenth of its size otherwise, and clipped to ``bounds``; ``b4 < b5`` is
    restored (Eq. 11 needs it) and ``b0`` is re-scaled to the data by :func:`least_squares_b0`
    unless fixed. The perturbations are drawn from ``numpy.random.default_rng(seed)`` in the
    order of the law's parameters, so the starts are a function of the seed.
    """
    names = law.parameters.names
    starts = []
    rng = np.random.default_rng(seed)
    for _ in range(count):
        values = dict(first)
        for name in names:
            if name in fixed or name == "b0":
                continue
            lower, upper = bounds[name]
            value = values[name]
            if value > 0:
                value *= float(np.exp(rng.normal(0.0, 0.5)))
            else:
                value += float(rng.normal(0.0, 0.1 * max(abs(value), 1.0)))
            values[name] = float(np.clip(value, lower, upper))
        if "b4" in values and "b5" in values and values["b4"] >= values["b5"] - EXPONENT_GAP:
            values["b4"], values["b5"] = sorted((values["b4"], values["b5"]))
            values["b5"] = max(values["b5"], values["b4"] + 0.1)
        if "b0" not in fixed:
            values["b0"] = least_squares_b0(law, prepared, values)
        starts.append(values)
    return starts


def weak_effect_start(law: BitRockLaw, first: Mapping[str, float], parent: Mapping[str, float],
                      fixed: Mapping[str, float]) -> dict[str, float]:
    """``first`` with the free parameters new to ``law`` (not in ``parent``) started weak.

    Each such parameter starts a tenth of the way from its "off" value (zero when its range
    holds zero, else its default) to its default, so a weak effect is not forced to start
    strong.
    """
    second = dict(first)
    for effect in law.effects:
        for p in effect.prefixed_parameters():
            if p.name in parent or p.name in fixed:
                continue
            off = 0.0 if p.lower <= 0.0 <= p.upper else p.default
            second[p.name] = off + 0.1 * (p.default - off)
    return second
