"""Named physical parameters with unit, bounds, default and citation.

Every model in drillid (the bit-rock law, each effect, each PSD model) declares its parameters as
:class:`Parameter` objects. Fits read bounds and defaults from them; parameter files write their
units and sources from them; the documentation lists them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace

from drillid.errors import ConfigError

PAPER = (
    "Stochastic modelling for hysteretic bit-rock interaction of a drill string under "
    "torsional vibrations"
)


@dataclass(frozen=True)
class Parameter:
    """A scalar model parameter.

    Parameters
    ----------
    name
        Unique name within its model, for instance ``"b0"`` or ``"stiction_gain"``.
    unit
        Unit of the value as a plain string (``"N m"``, ``"s/rad"``, ``"1"`` for dimensionless).
    default
        Default value (the paper's value where the paper gives one).
    lower, upper
        Bounds used by fits; ``-inf``/``inf`` for unbounded.
    citation
        Where the default comes from (equation number, paper, or "drillid choice").
    description
        One line saying what the parameter means physically.
    """

    name: str
    unit: str
    default: float
    lower: float = -math.inf
    upper: float = math.inf
    citation: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ConfigError(f"parameter name {self.name!r} is not a valid identifier")
        if not self.lower <= self.upper:
            raise ConfigError(
                f"parameter {self.name!r}: lower bound {self.lower} exceeds upper bound "
                f"{self.upper}"
            )
        if not (self.lower <= self.default <= self.upper):
            raise ConfigError(
                f"parameter {self.name!r}: default {self.default} lies outside its bounds "
                f"[{self.lower}, {self.upper}]"
            )

    def with_prefix(self, prefix: str) -> Parameter:
        """Return a copy named ``prefix + name`` (keeps names unique when models compose)."""
        return replace(self, name=prefix + self.name)

    def check(self, value: float) -> float:
        """Return ``value`` as float after checking it is finite and within bounds."""
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"parameter {self.name!r} must be finite, got {value}")
        if not (self.lower <= value <= self.upper):
            raise ConfigError(
                f"parameter {self.name!r} = {value} [{self.unit}] lies outside its bounds "
                f"[{self.lower}, {self.upper}]; fix the value or widen the bounds"
            )
        return value


@dataclass(frozen=True)
class ParameterSet:
    """An ordered collection of :class:`Parameter` with unique names."""

    parameters: tuple[Parameter, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for parameter in self.parameters:
            if parameter.name in seen:
                raise ConfigError(f"parameter name {parameter.name!r} is declared twice")
            seen.add(parameter.name)

    @classmethod
    def of(cls, parameters: Iterable[Parameter]) -> ParameterSet:
        return cls(tuple(parameters))

    def __iter__(self) -> Iterator[Parameter]:
        return iter(self.parameters)

    def __len__(self) -> int:
        return len(self.parameters)

    def __contains__(self, name: object) -> bool:
        return any(p.name == name for p in self.parameters)

    def __getitem__(self, name: str) -> Parameter:
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        raise KeyError(name)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def __add__(self, other: ParameterSet) -> ParameterSet:
        return ParameterSet(self.parameters + other.parameters)

    def defaults(self) -> dict[str, float]:
        return {p.name: p.default for p in self.parameters}

    def resolve(self, values: Mapping[str, float] | None = None) -> dict[str, float]:
        """Defaults overridden by ``values``; unknown names and out-of-bound values are errors."""
        values = dict(values or {})
        unknown = sorted(set(values) - set(self.names))
        if unknown:
            raise ConfigError(
                f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(self.names)}"
            )
        resolved = self.defaults()
        for name, value in values.items():
            resolved[name] = self[name].check(value)
        return resolved
