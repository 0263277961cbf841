"""Top-drive models: the interface every drive implements, its parameters, and the registry.

The paper drives the string at a constant top speed (its rotating frame, Eq. 4): the top node
is clamped to the set speed Omega. A real top drive is a motor with a speed controller: the
top is then an inertia (motor and gearbox, referred to the string) driven by the controller's
motor torque, and the controller sets how the top reflects the torsional waves coming up the
pipe. Drillers fight stick-slip first with that setting (soft-torque and impedance-matching
systems).

Every drive here is **linear**: its motor torque is the output of a linear controller whose
inputs are

    delta        the top angle minus the set angle (the integral of the set speed) [rad]
    delta_dot    the top speed minus the set speed Omega [rad/s]
    top_torque   the torque in the string's first element below the top (a torque sub) [N m]

so the string and the drive together are one linear system, propagated exactly over each step
by the exponential scheme (:mod:`drillid.model.drives.system`). A drive declares its parameters
(name, unit, bounds, the rule that derives the default from the string, citation), gives its
controller as state-space matrices, and states its impedance ``Z_d(s)`` in closed form: the
pipe at the top sees ``top_torque = -Z_d(s) delta_dot``, and a torsional wave arriving from
below is reflected with ``R = (Z - Z_d) / (Z + Z_d)`` (Z = J sqrt(G rho), the pipe's
characteristic impedance), the analytic check of the assembled system.

Register a drive with :func:`register_top_drive`; choose one by name (``[top_drive]`` table of a
string file, ``--top-drive NAME``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from drillid.errors import ConfigError

#: The controller's inputs, in order (see the module docstring).
CONTROLLER_INPUTS = ("delta_rad", "delta_dot_rad_s", "top_torque_Nm")

KYLLINGSTAD_HALSEY_1988 = (
    "Halsey, Kyllingstad & Kylling (1988), Torque feedback used to cure slip-stick motion, "
    "SPE 18049"
)
KYLLINGSTAD_NESSJOEN_2009 = (
    "Kyllingstad & Nessjoen (2009), A new stick-slip prevention system, SPE/IADC 119660"
)
DWARS_2015 = "Dwars (2015), Recent advances in soft torque rotary systems, SPE/IADC 173037"
AARSNES_SHOR_2018 = (
    "Aarsnes & Shor (2018), Torsional vibrations with bit off bottom: modeling, "
    "characterization and field data validation, J. Petroleum Sci. Eng. 163"
)


@dataclass(frozen=True)
class StringProperties:
    """What a drive's default parameters are derived from.

    Attributes
    ----------
    impedance_N_m_s_rad
        Characteristic torsional impedance of the top section, ``J sqrt(G rho)`` [N m s/rad]
        (about 465 for the paper's drill pipe).
    first_frequency_rad_s
        First natural frequency of the string with its top clamped [rad/s] (0.83 for the
        paper's string): stick-slip oscillates near it.
    string_inertia_kg_m2
        Rotary inertia of the whole string [kg m^2].
    """

    impedance_N_m_s_rad: float
    first_frequency_rad_s: float
    string_inertia_kg_m2: float


@dataclass(frozen=True)
class DriveParameter:
    """A parameter of a top drive.

    Attributes
    ----------
    name, unit
        Name (a key of the ``[top_drive]`` table) and unit.
    description
        What it means physically.
    default_rule
        How the default is derived from the string (documentation; :meth:`TopDrive.defaults`
        computes it).
    citation
        Where the rule comes from.
    lower, upper
        Bounds a value must lie within (a driller's settings are non-negative).
    """

    name: str
    unit: str
    description: str
    default_rule: str
    citation: str
    lower: float = 0.0
    upper: float = math.inf

    def check(self, value: object, drive: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"top drive {drive!r}: {self.name} must be a number of {self.unit}, got "
                f"{value!r}"
            )
        value = float(value)
        if not math.isfinite(value) or not (self.lower <= value <= self.upper):
            bounds = f">= {self.lower:g}" if self.upper == math.inf else \
                f"in [{self.lower:g}, {self.upper:g}]"
            raise ConfigError(
                f"top drive {drive!r}: {self.name} = {value:g} {self.unit} is not allowed; it "
                f"must be {bounds} ({self.description})"
            )
        return value


@dataclass(frozen=True)
class LinearController:
    """A drive's motor torque as a linear state-space system.

    ``xi' = F xi + G sigma``, ``T_motor = H xi + D sigma``, with ``sigma`` the
    :data:`CONTROLLER_INPUTS`. ``inertia_kg_m2`` is the inertia the top carries in the
    equations: the drive's physical inertia minus ``compensated_inertia_kg_m2``, the part its
    controller cancels by feeding back the top acceleration (that feedback is algebraic, so it
    is folded into the inertia; the motor torque reported adds it back).
    """

    inertia_kg_m2: float
    compensated_inertia_kg_m2: float = 0.0
    state_matrix: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    input_matrix: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    output_matrix: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feedthrough: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def states(self) -> int:
        return int(self.state_matrix.shape[0])

    def transfer(self, s: complex) -> np.ndarray:
        """``H (s I - F)^-1 G + D``: the motor torque per unit of each input at ``s``."""
        if self.states == 0:
            return np.asarray(self.feedthrough, dtype=complex)
        resolvent = np.linalg.solve(s * np.eye(self.states) - self.state_matrix,
                                    self.input_matrix)
        return self.output_matrix @ resolvent + self.feedthrough

    def impedance(self, s: complex) -> complex:
        """The drive's impedance from its matrices: ``top_torque = -Z_d(s) delta_dot``.

        From the top's equation ``s J v = T_motor - top_torque`` with ``T_motor = h_delta v / s
        + h_v v + h_T top_torque``: ``Z_d = (s J - h_delta / s - h_v) / (1 - h_T)``.
        """
        h_delta, h_speed, h_torque = self.transfer(s)
        return (s * self.inertia_kg_m2 - h_delta / s - h_speed) / (1.0 - h_torque)


class TopDrive:
    """Base class of a top-drive model.

    Subclasses set ``name``, ``summary``, ``citation``, ``parameters`` and implement
    :meth:`defaults`, :meth:`controller` and :meth:`impedance`. ``clamped = True`` (only the
    ``constant`` drive) keeps the paper's clamped top: no controller, no top inertia.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    citation: ClassVar[str] = ""
    parameters: ClassVar[tuple[DriveParameter, ...]] = ()
    clamped: ClassVar[bool] = False

    def defaults(self, string: StringProperties) -> dict[str, float]:
        """Default parameter values derived from the string (every name of ``parameters``)."""
        return {}

    def controller(self, values: Mapping[str, float]) -> LinearController:
        raise NotImplementedError

    def impedance(self, s: complex, values: Mapping[str, float]) -> complex:
        """The drive's impedance ``Z_d(s)`` in closed form (the documented formula)."""
        raise NotImplementedError

    def reflection(self, frequency_rad_s: np.ndarray, values: Mapping[str, float],
                   pipe_impedance: float) -> np.ndarray:
        """``|R(i w)| = |(Z - Z_d) / (Z + Z_d)|`` of a wave arriving at the top from below."""
        if self.clamped:
            return np.ones_like(np.asarray(frequency_rad_s, dtype=float))
        z_drive = np.array([self.impedance(1j * w, values)
                            for w in np.atleast_1d(frequency_rad_s)])
        return np.abs((pipe_impedance - z_drive) / (pipe_impedance + z_drive))

    def parameter(self, name: str) -> DriveParameter:
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        raise ConfigError(
            f"top drive {self.name!r} has no parameter {name!r}; its parameters: "
            f"{', '.join(p.name for p in self.parameters) or 'none'}"
        )

    def resolve(self, given: Mapping[str, float], string: StringProperties) -> dict[str, float]:
        """Every parameter's value: ``given`` ones checked, the others derived from ``string``."""
        values = self.defaults(string)
        for name, value in given.items():
            values[name] = self.parameter(name).check(value, self.name)
        return values

    def __repr__(self) -> str:
        return f"<top drive {self.name}>"


TOP_DRIVES: dict[str, type[TopDrive]] = {}


def register_top_drive(cls: type[TopDrive]) -> type[TopDrive]:
    """Class decorator adding a drive to the registry under its validated name."""
    name = getattr(cls, "name", "")
    if not (isinstance(name, str) and name.isidentifier()):
        raise ConfigError(f"top-drive class {cls.__name__} needs a `name` that is an identifier")
    if not (isinstance(cls, type) and issubclass(cls, TopDrive)):
        raise ConfigError(f"{cls!r} is not a subclass of drillid.model.drives.TopDrive")
    if name in TOP_DRIVES and TOP_DRIVES[name] is not cls:
        raise ConfigError(f"a top drive named {name!r} is already registered")
    if not cls.summary:
        raise ConfigError(f"top drive {name!r} needs a one-line `summary`")
    names = [p.name for p in cls.parameters]
    if len(set(names)) != len(names):
        raise ConfigError(f"top drive {name!r} declares a parameter twice: {names}")
    TOP_DRIVES[name] = cls
    return cls


def get_top_drive(name: str) -> TopDrive:
    """An instance of the registered drive ``name`` (clear error listing the known names)."""
    try:
        return TOP_DRIVES[name]()
    except KeyError:
        raise ConfigError(
            f"unknown top drive {name!r}; choose one of {', '.join(sorted(TOP_DRIVES))}"
        ) from None


@dataclass(frozen=True)
class TopDriveSpec:
    """The drive a string file asks for: a name and the parameter values it gives.

    Values not given are derived from the string when the model is built
    (:meth:`TopDrive.defaults`). Checked here, so a bad file fails when it is read.
    """

    name: str = "constant"
    given: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        drive = get_top_drive(self.name)
        for key, value in self.given:
            drive.parameter(key).check(value, self.name)

    @property
    def drive(self) -> TopDrive:
        return get_top_drive(self.name)

    @property
    def clamped(self) -> bool:
        return self.drive.clamped

    def values(self, string: StringProperties) -> dict[str, float]:
        return self.drive.resolve(dict(self.given), string)

    @classmethod
    def from_table(cls, table: Mapping[str, object], where: str) -> TopDriveSpec:
        """Read a ``[top_drive]`` table: ``name = "pi"`` and any of the drive's parameters."""
        if "name" not in table:
            raise ConfigError(
                f"{where}: [top_drive] needs name = one of {', '.join(sorted(TOP_DRIVES))}"
            )
        name = table["name"]
        if not isinstance(name, str):
            raise ConfigError(f"{where}: [top_drive] name must be a string, got {name!r}")
        try:
            return cls(name, tuple(sorted((k, v) for k, v in table.items() if k != "name")))
        except ConfigError as error:
            raise ConfigError(f"{where}: [top_drive]: {error}") from error

    def with_values(self, **values: float) -> TopDriveSpec:
        """A copy with some parameter values set (the rest as before)."""
        merged = {**dict(self.given), **values}
        return TopDriveSpec(self.name, tuple(sorted(merged.items())))

    def describe(self, string: StringProperties) -> str:
        values = self.values(string)
        given = dict(self.given)
        parts = [f"{name} = {value:.4g}{'' if name in given else ' (default)'}"
                 for name, value in values.items()]
        return f"{self.name}" + (f" ({', '.join(parts)})" if parts else "")
