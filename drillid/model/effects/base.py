"""The effect interface and its registry.

An *effect* is one physical mechanism that changes the bit torque: the paper's hysteresis, a
static friction peak, viscous drag, rock strength drifting with depth... Each effect is a small
class with a fixed set of hooks (in the spirit of PyBaMM submodels). The same symbolic
contribution is used by the law-level fit (Ipopt on measured samples), by the compiled
integrator (code-generated) and by the diagnosis (added one at a time and scored).

Torque convention: effects work on the **torque on bit** ``tob``, the resisting torque, positive
for a bit turning forwards, as sensors report it. The string receives ``-tob``.

Hooks, applied in this order by :class:`drillid.model.law.BitRockLaw`:

1. :meth:`Effect.kinematics` may replace the speed and acceleration the law sees (a sensor delay).
2. :meth:`Effect.speed_factor` multiplies the speed-dependent term of the base law (hysteresis).
3. :meth:`Effect.extra_torque` adds a torque in N m (static peak, viscous drag).
4. :meth:`Effect.torque_scale` multiplies the total torque (rock strength, weight on bit).

An effect with ``level = "dynamic"`` acts on the string rather than the law (the measured top
speed driving the string); it has no law hooks and is applied by the simulation through one
hook of its own: :meth:`Effect.simulation_inputs` names the ``Simulator.run`` inputs it sets
from a record's channels.

Synthetic records (:mod:`drillid.synth`) hide one effect in a simulated record; the effect
tells the generator what that takes, declaratively, so the generator never asks for an effect
by name:

* :attr:`Effect.varied_channels`: record channels that must vary for the effect to leave a
  trace (a top-drive effect needs a varying top speed);
* :attr:`Effect.acts_on`: ``"simulation"`` (the effect is physics: simulated in the law, or
  through :meth:`Effect.simulation_inputs` for a dynamic effect) or ``"measurement"`` (an
  artefact of the sensors: the simulation leaves it out and :meth:`Effect.measure` applies it
  to the recorded channels, described by :attr:`Effect.measurement_summary`);
* :attr:`Effect.clock_parameters`: parameters that are instants of the record's clock, shifted
  when the simulation's clock starts earlier (a warm-up before the record).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import logging
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import casadi as ca
import numpy as np

from drillid.errors import ConfigError
from drillid.parameters import Parameter, ParameterSet

logger = logging.getLogger(__name__)

SX = ca.SX


@dataclass
class LawInputs:
    """Symbolic inputs the law is evaluated on.

    Attributes
    ----------
    speed
        Bit speed w [rad/s].
    acceleration
        Bit acceleration a [rad/s^2].
    time
        Time [s].
    channels
        Other measured channels by canonical column name (``wob_N``, ``depth_m``, ...), present
        when an effect declares it needs them.
    """

    speed: Any
    acceleration: Any
    time: Any
    channels: dict[str, Any] = field(default_factory=dict)


class Effect:
    """Base class of every effect. Subclasses set the class attributes and override hooks.

    Class attributes
    ----------------
    name
        Registry name (an identifier), for instance ``"stiction"``.
    summary
        One sentence: the physical meaning, for reports and ``drillid effects``.
    parameters
        The effect's parameters with *local* names; the law prefixes them with ``prefix``.
    prefix
        Prepended to the local parameter names to keep them unique; ``None`` means
        ``name + "_"``.
    requires
        Canonical data columns the effect needs (beyond time, speed and torque).
    level
        ``"law"`` for a change of the bit-rock law, ``"dynamic"`` for a change of the string's
        drive (it then only matters to simulations).
    confounded_with
        Free text naming what the effect cannot be told apart from, reported by the diagnosis.
    fixed
        Local names of *data-derived constants* (a reference time, a median weight on bit):
        :meth:`guess` sets them from the data and fits must hold them, never fit them.
    varied_channels
        Canonical record channels that must vary in a synthetic record for the effect to leave
        a trace there.
    acts_on
        ``"simulation"`` or ``"measurement"``: where a synthetic record applies the effect
        (module docstring).
    measurement_summary
        For ``acts_on = "measurement"``: what :meth:`measure` does to the recorded channels, in
        a few words (written to a synthetic record's data card).
    clock_parameters
        Local names of parameters that are instants of the record's clock (a reference time).
    discovered
        True for an effect written by ``drillid diagnose --discover --write-effect``: a form
        found in one record's residual. The diagnosis names it the verdict only when it beats
        every significant library effect by the significance threshold (a look-alike of a
        library effect loses to the named physics).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    parameters: ClassVar[ParameterSet] = ParameterSet()
    prefix: ClassVar[str | None] = None
    requires: ClassVar[tuple[str, ...]] = ()
    level: ClassVar[Literal["law", "dynamic"]] = "law"
    confounded_with: ClassVar[str] = ""
    fixed: ClassVar[tuple[str, ...]] = ()
    varied_channels: ClassVar[tuple[str, ...]] = ()
    acts_on: ClassVar[Literal["simulation", "measurement"]] = "simulation"
    measurement_summary: ClassVar[str] = ""
    clock_parameters: ClassVar[tuple[str, ...]] = ()
    discovered: ClassVar[bool] = False

    # ------------------------------------------------------------------ names
    @classmethod
    def parameter_prefix(cls) -> str:
        return cls.name + "_" if cls.prefix is None else cls.prefix

    @classmethod
    def prefixed_parameters(cls) -> ParameterSet:
        prefix = cls.parameter_prefix()
        return ParameterSet.of(p.with_prefix(prefix) for p in cls.parameters)

    @classmethod
    def local(cls, values: Mapping[str, Any]) -> dict[str, Any]:
        """The effect's own parameters from a mapping keyed by prefixed names."""
        prefix = cls.parameter_prefix()
        return {p.name: values[prefix + p.name] for p in cls.parameters}

    def guess(self, data: Any | None = None) -> dict[str, float]:
        """Starting values for a fit, local names; data-aware effects may override (they must
        set every name in :attr:`fixed` from ``data``)."""
        return self.parameters.defaults()

    @classmethod
    def fixed_prefixed(cls) -> list[str]:
        """Prefixed names of the data-derived constants."""
        return [cls.parameter_prefix() + name for name in cls.fixed]

    # ------------------------------------------------------------------ hooks
    def kinematics(self, inputs: LawInputs, p: Mapping[str, Any]) -> tuple[Any, Any]:
        return inputs.speed, inputs.acceleration

    def speed_factor(self, inputs: LawInputs, p: Mapping[str, Any]) -> Any:
        return 1.0

    def extra_torque(self, inputs: LawInputs, p: Mapping[str, Any]) -> Any:
        return 0.0

    def torque_scale(self, inputs: LawInputs, p: Mapping[str, Any]) -> Any:
        return 1.0

    def switch_widths(self, inputs: LawInputs, p: Mapping[str, Any]) -> dict[str, Any]:
        """Widths of the sharp switches this effect adds, in ``"speed"`` [rad/s] and
        ``"acceleration"`` [rad/s^2] (a ``tanh(k x)`` has width ``1 / k``); none by default.

        The integrator accepts the root of the torque equation's Taylor model without
        evaluating the law there only while the step moves the bit speed and acceleration by
        less than half of every declared width: a saturated switch looks flat to its
        derivatives, and one step further on it has flipped. An effect whose torque switches
        sharply must declare it.
        """
        return {}

    def simulation_inputs(self, signals: Mapping[str, Any]) -> dict[str, Any]:
        """Dynamic-level hook: ``Simulator.run`` keyword inputs this effect sets from a record.

        ``signals`` maps canonical column names (those in :attr:`requires`) to gap-free numpy
        arrays on the record's time grid; the result maps ``Simulator.run`` keywords (e.g.
        ``top_speed``) to arrays on the same grid. Law-level effects set nothing.
        """
        return {}

    # ------------------------------------------------------------------ synthetic records
    def measure(self, time: np.ndarray, channels: Mapping[str, np.ndarray],
                p: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Measurement hook: the recorded channels, given the true ones.

        Called by the synthetic generator for an effect with ``acts_on = "measurement"``, before
        the sensor noise. ``time`` and ``channels`` (canonical names) cover the whole
        simulation, warm-up included, so a delay can reach back before the record starts;
        ``p`` holds the effect's values (local names). The result holds every channel of
        ``channels``; the default records them unchanged.
        """
        return dict(channels)

    def __repr__(self) -> str:
        return f"<effect {self.name}>"


EFFECTS: dict[str, type[Effect]] = {}
#: The file each effect loaded by :func:`load_effect_file` came from, and the file being loaded.
_SOURCES: dict[str, Path] = {}
_loading: Path | None = None
_registered: list[str] = []


def register_effect(cls: type[Effect]) -> type[Effect]:
    """Class decorator adding an effect to the registry under its validated name."""
    name = getattr(cls, "name", "")
    if not (isinstance(name, str) and name.isidentifier()):
        raise ConfigError(f"effect class {cls.__name__} needs a `name` that is an identifier")
    if not (isinstance(cls, type) and issubclass(cls, Effect)):
        raise ConfigError(f"{cls!r} is not a subclass of drillid.model.effects.Effect")
    if name in EFFECTS and EFFECTS[name] is not cls:
        # Loading the same file again (an edited effect, a second command in one session)
        # replaces what it registered before; another source may not take a name.
        same_file = _loading is not None and _SOURCES.get(name) == _loading
        if not same_file:
            raise ConfigError(f"an effect named {name!r} is already registered "
                              f"({EFFECTS[name]})")
    if cls.level not in ("law", "dynamic"):
        raise ConfigError(f"effect {name!r}: level must be 'law' or 'dynamic'")
    if cls.acts_on not in ("simulation", "measurement"):
        raise ConfigError(f"effect {name!r}: acts_on must be 'simulation' or 'measurement'")
    if not cls.summary:
        raise ConfigError(f"effect {name!r} needs a one-line `summary` of its physical meaning")
    cls.prefixed_parameters()  # validates unique names
    for attribute in ("fixed", "clock_parameters"):
        unknown = [n for n in getattr(cls, attribute) if n not in cls.parameters]
        if unknown:
            raise ConfigError(
                f"effect {name!r}: {attribute} names {unknown} are not among its parameters"
            )
    EFFECTS[name] = cls
    if _loading is not None:
        _SOURCES[name] = _loading
        _registered.append(name)
    return cls


_plugins_loaded = False


def _load_plugins() -> None:
    """Load effects from installed packages (entry-point group ``drillid.effects``)."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for entry_point in importlib.metadata.entry_points(group="drillid.effects"):
        try:
            loaded = entry_point.load()
        except Exception as error:  # a broken plugin must not break drillid
            logger.warning("could not load effect plugin %s: %s", entry_point.name, error)
            continue
        if isinstance(loaded, type) and issubclass(loaded, Effect):
            register_effect(loaded)


def load_effect_file(path: str | Path) -> list[str]:
    """Import a user's Python file and register the effects it defines.

    Effects in the file register themselves with ``@register_effect``. Returns their names.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"effect file not found: {path}")
    spec = importlib.util.spec_from_file_location(f"drillid_user_effect_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"cannot import effect file {path}")
    module = importlib.util.module_from_spec(spec)
    global _loading
    _loading = path.resolve()
    _registered.clear()
    try:
        spec.loader.exec_module(module)
    except ConfigError as error:
        raise ConfigError(f"effect file {path}{_line_of(error, path)}: {error}") from error
    except Exception as error:
        raise ConfigError(f"effect file {path}{_line_of(error, path)} failed to import: "
                          f"{type(error).__name__}: {error}") from error
    finally:
        _loading = None
    added = sorted(set(_registered))
    if not added:
        raise ConfigError(
            f"effect file {path} registered no effect; decorate your Effect subclass with "
            "@drillid.model.effects.register_effect"
        )
    return added


def _line_of(error: BaseException, path: Path) -> str:
    """``", line N"`` of the user's file where ``error`` arose (a syntax error's own line, else
    the innermost frame of the traceback in that file), or ``""``."""
    if isinstance(error, SyntaxError) and error.lineno is not None:
        return f", line {error.lineno}"
    target = str(path.resolve())
    line = None
    for frame in traceback.extract_tb(error.__traceback__):
        try:
            if str(Path(frame.filename).resolve()) == target:
                line = frame.lineno
        except OSError:
            continue
    return f", line {line}" if line is not None else ""


def get_effect(name: str) -> Effect:
    """An instance of the registered effect ``name`` (clear error listing known names)."""
    _load_plugins()
    try:
        return EFFECTS[name]()
    except KeyError:
        raise ConfigError(
            f"unknown effect {name!r}; known effects: {', '.join(sorted(EFFECTS))}. "
            "Add your own with --effect-file FILE.py or an installed plugin "
            "(entry-point group 'drillid.effects')"
        ) from None


def available_effects() -> list[str]:
    _load_plugins()
    return sorted(EFFECTS)


def parameter(name: str, unit: str, default: float, lower: float, upper: float,
              citation: str, description: str) -> Parameter:
    """Shorthand used by effect modules."""
    return Parameter(name, unit, default, lower, upper, citation, description)
