"""The bit-rock interaction law as a symbolic CasADi expression, Eq. (11)-(12) of the paper.

The base law gives the torque on bit (the resisting torque, positive for a bit turning forwards)

    tob(w) = -b0 * ( tanh(b1 w) + b2 w^b4 / (1 + b3 w^b5) )

and effects (see :mod:`drillid.model.effects`) modify it; the paper's law is the base law plus
the ``hysteresis`` effect, which multiplies the speed term by ``1 + beta1 tanh(beta2 a)``.
The paper writes the torque applied to the string, ``T = b0 (...)`` with ``b0 < 0``; drillid
keeps the paper's ``b0`` (negative) and its sign, so ``T = -tob``.

Negative bit speed: the paper defines Eq. (11) for w > 0 only, and ``w^b4`` has no real value
for w < 0. drillid sets the speed term to exactly zero for w <= 0 (``w^b`` is evaluated as
``exp(b log(max(w, w_floor)))`` for w > 0, ``w_floor = 1e-9`` rad/s, which keeps every
derivative finite). A bit turning backwards therefore meets the smooth Coulomb
term alone, ``tob = -b0 tanh(b1 w) < 0``: the torque always opposes the motion, and the law is
continuous at w = 0.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from drillid.channels import STATE_CHANNELS
from drillid.errors import ConfigError
from drillid.model.effects import Effect, LawInputs, get_effect
from drillid.parameters import PAPER, Parameter, ParameterSet

SPEED_FLOOR_RAD_S = 1e-9

BASE_PARAMETERS = ParameterSet.of(
    [
        Parameter("b0", "N m", -3478.0, -1e7, -1e-9, f"{PAPER}, Eq. (11)",
                  "torque scale (negative: the torque on the string opposes rotation)"),
        Parameter("b1", "s/rad", 938.0, 1e-2, 1e5, f"{PAPER}, Eq. (11)",
                  "steepness of the smooth Coulomb term at zero speed"),
        Parameter("b2", "(rad/s)^-b4", 2.56, 0.0, 1e3, f"{PAPER}, Eq. (11)",
                  "gain of the speed-dependent term"),
        Parameter("b3", "(rad/s)^-b5", 0.38, 0.0, 1e3, f"{PAPER}, Eq. (11)",
                  "velocity weakening of the speed-dependent term"),
        Parameter("b4", "1", 0.78, 1e-3, 5.0, f"{PAPER}, Eq. (11)",
                  "exponent of the rising part (0 < b4 < b5)"),
        Parameter("b5", "1", 1.1, 1e-3, 5.0, f"{PAPER}, Eq. (11)",
                  "exponent of the weakening part (0 < b4 < b5)"),
    ]
)

#: Named starting structures: the paper's law is the base law plus hysteresis.
LAWS: dict[str, tuple[str, ...]] = {"base": (), "paper": ("hysteresis",)}


def floored_log(w: Any) -> Any:
    """``log(max(w, w_floor))``: the logarithm :func:`positive_power` raises to a power."""
    return ca.log(ca.fmax(w, SPEED_FLOOR_RAD_S))


def positive_power(w: Any, exponent: Any, log_w: Any = None) -> Any:
    """``w^exponent`` for w > 0 and exactly zero for w <= 0, with finite derivatives everywhere.

    The logarithm is taken of ``max(w, w_floor)`` so that neither branch produces NaN (CasADi
    evaluates both branches of ``if_else``). Pass ``log_w`` (:func:`floored_log`) to share one
    logarithm between several powers of the same speed: CasADi's code generation does not merge
    two separately built ``log(fmax(w, ...))`` nodes, and every residual evaluation of the
    compiled step pays for each.
    """
    if log_w is None:
        log_w = floored_log(w)
    power = ca.exp(exponent * log_w)
    return ca.if_else(w > 0, power, 0.0)


@dataclass(frozen=True)
class BitRockLaw:
    """A bit-rock law: the base law of Eq. (11) plus an ordered list of effects.

    Parameters
    ----------
    effects
        Effect names (see :func:`drillid.model.effects.available_effects`) or instances.

    Examples
    --------
    >>> law = BitRockLaw.named("paper")
    >>> law.parameters.names
    ['b0', 'b1', 'b2', 'b3', 'b4', 'b5', 'beta1', 'beta2']
    """

    effects: tuple[Effect, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        resolved = tuple(get_effect(e) if isinstance(e, str) else e for e in self.effects)
        names = [e.name for e in resolved]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ConfigError(f"effect(s) listed twice: {', '.join(duplicates)}")
        object.__setattr__(self, "effects", resolved)
        self.parameters  # noqa: B018 - validates that names are unique across effects

    @classmethod
    def named(cls, law: str = "paper", effects: Iterable[str | Effect] = ()) -> BitRockLaw:
        """The starting structure ``law`` (``"base"`` or ``"paper"``) plus extra effects."""
        if law not in LAWS:
            raise ConfigError(f"unknown law {law!r}; choose one of {', '.join(LAWS)}")
        extra = [e for e in effects if (e if isinstance(e, str) else e.name) not in LAWS[law]]
        return cls(tuple(LAWS[law]) + tuple(extra))

    # ------------------------------------------------------------------ description
    @property
    def effect_names(self) -> list[str]:
        return [e.name for e in self.effects]

    @property
    def law_effects(self) -> list[Effect]:
        return [e for e in self.effects if e.level == "law"]

    @property
    def dynamic_effects(self) -> list[Effect]:
        return [e for e in self.effects if e.level == "dynamic"]

    @property
    def label(self) -> str:
        return "+".join(["base", *self.effect_names])

    @cached_property
    def parameters(self) -> ParameterSet:
        combined = BASE_PARAMETERS
        for effect in self.effects:
            combined = combined + effect.prefixed_parameters()
        return combined

    @property
    def channels(self) -> list[str]:
        """Measured channels (canonical columns) the law-level effects need, sorted."""
        return sorted({c for e in self.law_effects for c in e.requires})

    @property
    def measured_channels(self) -> list[str]:
        """The :attr:`channels` a simulation must be given as inputs: all but those it makes
        from its own state (the bit's angle, :data:`drillid.channels.STATE_CHANNELS`)."""
        return [c for c in self.channels if c not in STATE_CHANNELS]

    @property
    def required_columns(self) -> list[str]:
        return sorted({c for e in self.effects for c in e.requires})

    def with_effects(self, *names: str) -> BitRockLaw:
        return BitRockLaw(self.effects + tuple(get_effect(n) for n in names))

    def structure_key(self) -> str:
        payload = json.dumps({"effects": self.effect_names, "params": self.parameters.names})
        return hashlib.sha256(payload.encode()).hexdigest()[:12]

    # ------------------------------------------------------------------ symbolic
    def torque_on_bit(self, inputs: LawInputs, values: Mapping[str, Any]) -> Any:
        """Symbolic (or numeric) torque on bit [N m] for ``inputs`` and parameter ``values``.

        ``values`` maps every name of :attr:`parameters` to a number or a CasADi symbol.
        """
        missing = [n for n in self.parameters.names if n not in values]
        if missing:
            raise ConfigError(f"missing parameter value(s): {', '.join(missing)}")
        effects = self.law_effects
        local = [e.local(values) for e in effects]
        for effect, p in zip(effects, local, strict=True):
            speed, acceleration = effect.kinematics(inputs, p)
            inputs = LawInputs(speed, acceleration, inputs.time, inputs.channels)
        w = inputs.speed
        factor = 1.0
        for effect, p in zip(effects, local, strict=True):
            factor = factor * effect.speed_factor(inputs, p)
        log_w = floored_log(w)
        speed_term = (
            values["b2"] * positive_power(w, values["b4"], log_w)
            / (1.0 + values["b3"] * positive_power(w, values["b5"], log_w))
        )
        tob = -values["b0"] * (ca.tanh(values["b1"] * w) + speed_term * factor)
        for effect, p in zip(effects, local, strict=True):
            tob = tob + effect.extra_torque(inputs, p)
        for effect, p in zip(effects, local, strict=True):
            tob = tob * effect.torque_scale(inputs, p)
        return tob

    def switch_widths(self, w: Any, a: Any, t: Any, channels: Any, p: Any) -> tuple[Any, Any]:
        """(speed width [rad/s], acceleration width [rad/s^2]): the narrowest sharp switch of
        the law in each, symbolic, with the parameter vector ``p`` (order of
        :attr:`parameters`); infinite where nothing switches.

        The base law switches at zero speed with width ``1 / b1`` (the Coulomb ``tanh``); its
        kink there (``w^b4``) is stated by the distance to zero speed, which the integrator
        adds. Effects declare theirs (:meth:`Effect.switch_widths`).
        """
        values = {name: p[i] for i, name in enumerate(self.parameters.names)}
        named_channels = {name: channels[i] for i, name in enumerate(self.channels)}
        inputs = LawInputs(w, a, t, named_channels)
        speed = 1.0 / ca.fabs(values["b1"])
        acceleration = ca.inf
        for effect in self.law_effects:
            widths = effect.switch_widths(inputs, effect.local(values))
            unknown = set(widths) - {"speed", "acceleration"}
            if unknown:
                raise ConfigError(f"effect {effect.name} declares switch widths in "
                                  f"{', '.join(sorted(unknown))}; use speed or acceleration")
            speed = ca.fmin(speed, widths.get("speed", ca.inf))
            acceleration = ca.fmin(acceleration, widths.get("acceleration", ca.inf))
        return speed, acceleration

    def symbols(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """Fresh SX symbols ``(w, a, t, channels, p)`` in the order of :attr:`parameters`."""
        return (
            ca.SX.sym("w"),
            ca.SX.sym("a"),
            ca.SX.sym("t"),
            ca.SX.sym("channels", len(self.channels)),
            ca.SX.sym("p", len(self.parameters)),
        )

    def expression(self, w: Any, a: Any, t: Any, channels: Any, p: Any) -> Any:
        """The torque on bit with the parameter vector ``p`` (order of :attr:`parameters`)."""
        values = {name: p[i] for i, name in enumerate(self.parameters.names)}
        named_channels = {name: channels[i] for i, name in enumerate(self.channels)}
        return self.torque_on_bit(LawInputs(w, a, t, named_channels), values)

    @cached_property
    def function(self) -> ca.Function:
        """CasADi Function ``tob(w, a, t, channels, p)``."""
        w, a, t, channels, p = self.symbols()
        return ca.Function(
            "tob", [w, a, t, channels, p], [self.expression(w, a, t, channels, p)],
            ["w", "a", "t", "channels", "p"], ["tob"],
        )

    # ------------------------------------------------------------------ numeric
    def vector(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector (defaults overridden by ``values``, bounds checked)."""
        resolved = self.parameters.resolve(values)
        return np.array([resolved[n] for n in self.parameters.names], dtype=float)

    def evaluate(
        self,
        speed: Sequence[float] | np.ndarray,
        acceleration: Sequence[float] | np.ndarray | float = 0.0,
        values: Mapping[str, float] | None = None,
        time: Sequence[float] | np.ndarray | float = 0.0,
        channels: Mapping[str, Any] | None = None,
    ) -> np.ndarray:
        """Torque on bit [N m] at arrays of speed and acceleration (numbers, not symbols)."""
        speed = np.atleast_1d(np.asarray(speed, dtype=float))
        n = speed.size
        acceleration = np.broadcast_to(np.asarray(acceleration, dtype=float), (n,))
        time = np.broadcast_to(np.asarray(time, dtype=float), (n,))
        channels = dict(channels or {})
        missing = [c for c in self.channels if c not in channels]
        if missing:
            raise ConfigError(f"the law needs channel(s) {', '.join(missing)} to be evaluated")
        channel_matrix = np.vstack(
            [np.broadcast_to(np.asarray(channels[c], dtype=float), (n,)) for c in self.channels]
        ) if self.channels else np.zeros((0, n))
        p = self.vector(values)
        mapped = self.function.map(n, "serial")
        result = mapped(speed[None, :], acceleration[None, :], time[None, :], channel_matrix,
                        np.repeat(p[:, None], n, axis=1))
        return np.asarray(result).ravel()
