"""Power spectral density (PSD) models of the bit-torque fluctuation ``eta(t)``.

The stochastic bit-rock law of the paper multiplies the deterministic bit torque by
``1 + eta(t)`` (Eq. 13), with ``eta`` a centred stationary Gaussian process described by its PSD
(Eq. 15). Every model here uses the same convention:

* ``S(f)`` is **one-sided**, in **1/Hz** (``eta`` is dimensionless), defined for ``f >= 0``;
* ``var(eta) = integral of S(f) df from 0 to infinity``;
* "log" means the **natural** logarithm (with it the two branches of Eq. (15) meet at ``f0`` to
  within 0.03 for the printed parameters, which is how we know the paper used it).

Models declare their parameters as :class:`drillid.parameters.Parameter` objects so that fits
read bounds and starting values from them and parameter files record units and sources.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import casadi
import numpy as np
from numpy.typing import ArrayLike, NDArray

from drillid.errors import ConfigError
from drillid.parameters import PAPER, Parameter, ParameterSet

logger = logging.getLogger(__name__)

__all__ = [
    "PSD_MODELS",
    "BandLimitedWhitePSD",
    "PSDModel",
    "PaperPSD",
    "get_psd_model",
    "psd_from_dict",
]


def _as_frequencies(frequencies: ArrayLike) -> NDArray[np.float64]:
    """Frequencies as a float array, rejecting NaN and negative values (S is one-sided)."""
    try:
        f = np.asarray(frequencies, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"frequencies must be numeric, got {frequencies!r}") from error
    if not np.all(np.isfinite(f)):
        raise ConfigError("frequencies contain NaN or infinite values; pass finite frequencies")
    if np.any(f < 0.0):
        raise ConfigError(
            "frequencies must be >= 0 Hz: the PSD models are one-sided; pass |f| for a "
            "two-sided grid"
        )
    return f


class PSDModel(ABC):
    """Base class of the PSD models of ``eta``.

    Subclasses set the class attributes ``name`` (registry key) and ``PARAMETERS`` (a
    :class:`~drillid.parameters.ParameterSet`), and implement :meth:`log_psd`,
    :meth:`variance` and :meth:`log_psd_casadi`. Values are stored as plain floats and are
    checked against the parameter bounds at construction.
    """

    name: ClassVar[str] = ""
    PARAMETERS: ClassVar[ParameterSet] = ParameterSet()

    def __init__(self, values: Mapping[str, Any]) -> None:
        checked: dict[str, float] = {}
        for parameter_name, value in values.items():
            if parameter_name not in self.PARAMETERS:
                raise ConfigError(
                    f"{type(self).__name__}: unknown parameter {parameter_name!r}; known: "
                    f"{', '.join(self.PARAMETERS.names)}"
                )
            try:
                number = float(value)
            except (TypeError, ValueError) as error:
                raise ConfigError(
                    f"{type(self).__name__}: parameter {parameter_name!r} must be a number, "
                    f"got {value!r}"
                ) from error
            checked[parameter_name] = number
        self._values = self.PARAMETERS.resolve(checked)

    # -- parameters ---------------------------------------------------------------------------
    @property
    def parameters(self) -> ParameterSet:
        """The declared parameters (name, unit, bounds, default, citation)."""
        return self.PARAMETERS

    @property
    def values(self) -> dict[str, float]:
        """Current parameter values, in declaration order (a copy)."""
        return {name: self._values[name] for name in self.PARAMETERS.names}

    def vector(self) -> NDArray[np.float64]:
        """Parameter values as an array ordered like ``parameters.names`` (for CasADi)."""
        return np.array([self._values[name] for name in self.PARAMETERS.names])

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> PSDModel:
        """Build the model from a name -> value mapping; missing names take their defaults."""
        unknown = sorted(set(values) - set(cls.PARAMETERS.names))
        if unknown:
            raise ConfigError(
                f"{cls.__name__}: unknown parameter(s) {', '.join(unknown)}; known: "
                f"{', '.join(cls.PARAMETERS.names)}"
            )
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """``{"model": name, "parameters": {...}}``; :func:`psd_from_dict` inverts it."""
        return {"model": self.name, "parameters": self.values}

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self.values.items())
        return f"{type(self).__name__}({inner})"

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self.values == other.values  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self).__name__, tuple(self.values.items())))

    # -- evaluation ---------------------------------------------------------------------------
    @abstractmethod
    def log_psd(self, frequencies: ArrayLike) -> NDArray[np.float64]:
        """Natural log of the one-sided PSD at ``frequencies`` [Hz] (``-inf`` where S = 0)."""

    def __call__(self, frequencies: ArrayLike) -> NDArray[np.float64]:
        """One-sided PSD ``S(f)`` in 1/Hz."""
        return np.exp(self.log_psd(frequencies))

    @abstractmethod
    def variance(self) -> float:
        """``var(eta)``: the integral of ``S(f)`` over ``[0, inf)``, analytic."""

    def std(self) -> float:
        """Standard deviation of ``eta`` (square root of :meth:`variance`)."""
        return math.sqrt(self.variance())

    @classmethod
    @abstractmethod
    def log_psd_casadi(cls, log_frequency: Any, parameters: Any) -> Any:
        """CasADi expression of ``log S`` at ``log_frequency`` (natural log of f in Hz).

        ``parameters`` is a CasADi vector (``SX``/``MX``/``DM``) ordered like
        ``PARAMETERS.names``; the expression is differentiable where the model is.
        """


class PaperPSD(PSDModel):
    """Broken power-law PSD of Eq. (15) of the paper.

    ``log S(f) = A0`` for ``f < f0``; ``log S(f) = a log f + b`` for ``f >= f0``;
    then ``S`` is multiplied by ``scale**2``.

    Convention: natural log, one-sided PSD in 1/Hz, ``var(eta) = int_0^inf S(f) df``. With the
    printed parameters (``f0 = 0.27 Hz, A0 = -7.6, a = -3.13, b = -11.67``) the branches meet
    at ``f0`` (``a ln f0 + b = -7.572`` vs ``A0 = -7.6``) and ``var(eta) = 2.0e-4``
    (``std = 1.41 %``). The paper's text says the torque varies by "plus or minus 20 %"; the
    printed PSD does not give that, and we reproduce the printed numbers faithfully. Use
    ``scale`` (a multiplier of the standard deviation, ``S -> scale**2 S``) for robustness
    studies with larger fluctuations.

    Parameters
    ----------
    f0
        Break frequency [Hz], > 0.
    A0
        Natural log of the flat level below ``f0`` [ln(1/Hz)].
    a
        Log-log slope above ``f0`` (must be < -1 for a finite variance).
    b
        Intercept of the log-log line above ``f0`` [ln(1/Hz) at 1 Hz].
    scale
        Multiplier of the standard deviation of ``eta`` (drillid choice, 1 = paper).
    """

    name: ClassVar[str] = "paper"
    PARAMETERS: ClassVar[ParameterSet] = ParameterSet.of(
        [
            Parameter(
                "f0",
                "Hz",
                0.27,
                1e-4,
                1e3,
                f"Eq. (15), {PAPER}",
                "break frequency between the flat part and the power-law tail",
            ),
            Parameter(
                "A0",
                "ln(1/Hz)",
                -7.6,
                -40.0,
                10.0,
                f"Eq. (15), {PAPER}",
                "natural log of the flat PSD level below f0",
            ),
            Parameter(
                "a",
                "1",
                -3.13,
                -10.0,
                -0.1,
                f"Eq. (15), {PAPER}",
                "log-log slope of the PSD above f0",
            ),
            Parameter(
                "b",
                "ln(1/Hz)",
                -11.67,
                -40.0,
                10.0,
                f"Eq. (15), {PAPER}",
                "natural log of the power-law tail extrapolated to 1 Hz",
            ),
            Parameter(
                "scale",
                "1",
                1.0,
                1e-6,
                1e3,
                "drillid choice (robustness studies)",
                "multiplier of the standard deviation of eta (S is multiplied by scale**2)",
            ),
        ]
    )

    def __init__(
        self,
        f0: float = 0.27,
        A0: float = -7.6,  # noqa: N803 - the paper's symbol
        a: float = -3.13,
        b: float = -11.67,
        scale: float = 1.0,
    ) -> None:
        for label, value in (("f0", f0), ("scale", scale)):
            try:
                number = float(value)
            except (TypeError, ValueError):
                continue  # the base class reports non-numeric values
            if not number > 0.0:
                raise ConfigError(
                    f"PaperPSD: {label} must be > 0, got {value!r}; "
                    + (
                        "f0 is the break frequency in Hz (the paper uses 0.27)"
                        if label == "f0"
                        else "scale multiplies the std of eta; for a deterministic run do not "
                        "apply eta at all"
                    )
                )
        super().__init__({"f0": f0, "A0": A0, "a": a, "b": b, "scale": scale})

    @classmethod
    def continuous(cls, A0: float, a: float, b: float, scale: float = 1.0) -> PaperPSD:  # noqa: N803
        """The model with ``f0`` defined by continuity, ``f0 = exp((A0 - b) / a)``."""
        if not a < 0.0:
            raise ConfigError(f"PaperPSD.continuous: slope a must be < 0, got {a}")
        return cls(f0=math.exp((A0 - b) / a), A0=A0, a=a, b=b, scale=scale)

    @property
    def f0(self) -> float:
        return self._values["f0"]

    @property
    def A0(self) -> float:  # noqa: N802 - the paper's symbol
        return self._values["A0"]

    @property
    def a(self) -> float:
        return self._values["a"]

    @property
    def b(self) -> float:
        return self._values["b"]

    @property
    def scale(self) -> float:
        return self._values["scale"]

    def continuity_gap(self) -> float:
        """``(a ln f0 + b) - A0``: jump of ``log S`` at ``f0`` (0 for a continuous model)."""
        return self.a * math.log(self.f0) + self.b - self.A0

    def log_psd(self, frequencies: ArrayLike) -> NDArray[np.float64]:
        f = _as_frequencies(frequencies)
        # Evaluate the tail only where f >= f0 > 0, so f = 0 never reaches the logarithm.
        tail = np.full(f.shape, self.A0)
        above = f >= self.f0
        tail[above] = self.a * np.log(f[above]) + self.b
        return tail + 2.0 * math.log(self.scale)

    def variance(self) -> float:
        a = self.a
        if a >= -1.0:
            raise ConfigError(
                f"PaperPSD: slope a = {a} >= -1 makes the variance of eta infinite (the tail "
                "f**a is not integrable); use a < -1 or a band-limited model"
            )
        flat = math.exp(self.A0) * self.f0
        tail = math.exp(self.b) * self.f0 ** (a + 1.0) / (-(a + 1.0))
        return self.scale**2 * (flat + tail)

    @classmethod
    def log_psd_casadi(cls, log_frequency: Any, parameters: Any) -> Any:
        f0, A0, a, b, scale = (parameters[i] for i in range(len(cls.PARAMETERS)))  # noqa: N806
        branch = casadi.if_else(log_frequency < casadi.log(f0), A0, a * log_frequency + b)
        return branch + 2.0 * casadi.log(scale)


class BandLimitedWhitePSD(PSDModel):
    """Flat PSD ``S(f) = level`` for ``0 <= f < f_cut`` and 0 above (for tests).

    Same convention as :class:`PaperPSD`: one-sided, 1/Hz, ``var = level * f_cut``.

    Parameters
    ----------
    level
        PSD level [1/Hz], > 0.
    f_cut
        Cut-off frequency [Hz], > 0.
    """

    name: ClassVar[str] = "band_limited_white"
    PARAMETERS: ClassVar[ParameterSet] = ParameterSet.of(
        [
            Parameter(
                "level",
                "1/Hz",
                1e-4,
                0.0,
                math.inf,
                "drillid choice (tests)",
                "PSD level below the cut-off",
            ),
            Parameter(
                "f_cut",
                "Hz",
                5.0,
                0.0,
                math.inf,
                "drillid choice (tests)",
                "cut-off frequency above which the PSD is zero",
            ),
        ]
    )

    def __init__(self, level: float = 1e-4, f_cut: float = 5.0) -> None:
        super().__init__({"level": level, "f_cut": f_cut})
        for label in ("level", "f_cut"):
            if not self._values[label] > 0.0:
                raise ConfigError(
                    f"BandLimitedWhitePSD: {label} must be > 0, got {self._values[label]}"
                )

    @property
    def level(self) -> float:
        return self._values["level"]

    @property
    def f_cut(self) -> float:
        return self._values["f_cut"]

    def log_psd(self, frequencies: ArrayLike) -> NDArray[np.float64]:
        f = _as_frequencies(frequencies)
        return np.where(f < self.f_cut, math.log(self.level), -np.inf)

    def variance(self) -> float:
        return self.level * self.f_cut

    @classmethod
    def log_psd_casadi(cls, log_frequency: Any, parameters: Any) -> Any:
        level, f_cut = parameters[0], parameters[1]
        # -inf above the cut is exact but not usable in a least-squares fit; fit below f_cut.
        return casadi.if_else(log_frequency < casadi.log(f_cut), casadi.log(level), -casadi.inf)


PSD_MODELS: dict[str, type[PSDModel]] = {
    PaperPSD.name: PaperPSD,
    BandLimitedWhitePSD.name: BandLimitedWhitePSD,
}


def get_psd_model(name: str) -> type[PSDModel]:
    """The PSD model class registered under ``name``."""
    try:
        return PSD_MODELS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown PSD model {name!r}; known: {', '.join(sorted(PSD_MODELS))}"
        ) from None


def psd_from_dict(data: Mapping[str, Any]) -> PSDModel:
    """Inverse of :meth:`PSDModel.to_dict`."""
    if "model" not in data:
        raise ConfigError(
            "PSD description lacks the 'model' key; expected {'model': name, 'parameters': {...}}"
        )
    return get_psd_model(data["model"]).from_values(data.get("parameters", {}))
