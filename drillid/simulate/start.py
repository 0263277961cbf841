"""The initial state of a run, in one place: named starts and the test for bistability.

Stick-slip oscillators are often **bistable**: over a range of top speeds a stable steady
rotation and a stick-slip limit cycle coexist, and which one a run ends on depends on where it
starts. Every run of drillid (``simulate``, the sweep, the deterministic threshold and
``robust-speed``) therefore starts from a named state of :data:`STARTS`:

``rest`` (the default, Eq. 10 of the paper)
    The string at rest when the top drive starts at Omega: the bit at rest, the top turning.
``spin-up``
    String and top at rest; the set speed ramps linearly from 0 to Omega over
    :data:`SPIN_UP_S` seconds, as a driller brings a drive up to speed.
``steady``
    Steady rotation at Omega: every node turns at Omega, the string twisted statically by the
    law's torque at Omega (``q_i = phi_i T(Omega) / omega_i^2``, ``q' = 0``).
``kicked``
    Steady rotation plus a kick: the bit's speed lowered by :data:`KICK_FRACTION` of Omega (a
    disturbance). A run from here ends in steady rotation where that is stable. Deterministic
    runs standing for ``steady`` (the deterministic threshold) start here: without eta nothing
    would move the bit off an exact equilibrium, even an unstable one.

:func:`bistability` runs the deterministic model from ``rest`` and from ``kicked`` and reports a
speed as bistable when the two runs end in different regimes (gamma on either side of the
severity threshold): a speed that is only safe from a gentle start is not safe, since a driller
meets the limit cycle after one hard disturbance.

``steady`` and ``kicked`` need the paper's clamped top (a top drive's controller has states of
its own whose steady values are not computed here): with a drive they raise
:class:`~drillid.errors.ConfigError`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription


class SimulatorLike(Protocol):
    """What a start needs of :class:`drillid.simulate.runner.Simulator` (named here, not
    imported: the runner imports this module)."""

    string: StringDescription
    law: BitRockLaw
    driven: Any
    kernels: Any

logger = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_START",
    "KICK_FRACTION",
    "SPIN_UP_S",
    "STARTS",
    "Bistability",
    "Start",
    "bistability",
    "get_start",
    "start_for",
]

#: Time [s] over which ``spin-up`` ramps the set speed from 0 to Omega.
SPIN_UP_S = 20.0
#: The kick of ``kicked``: the bit's speed is lowered by this fraction of Omega. Small, so that
#: a run from ``kicked`` tests the stability of steady rotation itself (a larger kick can
#: cross the unstable cycle that bounds its basin, which shrinks to nothing at the linear
#: stability limit).
KICK_FRACTION = 0.05


@dataclass(frozen=True)
class Start:
    """A named initial state.

    Attributes
    ----------
    name
        The name used by ``--start``.
    summary
        One line for help texts and reports.
    steady
        Start from steady rotation at Omega (the static twist under the law's torque).
    kick
        Fraction of Omega taken off the bit's speed at t = 0 (0: none).
    ramp_s
        Time [s] over which the set speed ramps from 0 to Omega (0: the top starts at Omega).
    """

    name: str
    summary: str
    steady: bool = False
    kick: float = 0.0
    ramp_s: float = 0.0

    @property
    def deterministic(self) -> str:
        """The start of a run without eta standing for this one: ``kicked`` for ``steady``
        (without a disturbance the deterministic model never leaves an exact equilibrium,
        stable or not), the start itself otherwise."""
        return "kicked" if self.steady and not self.kick else self.name

    def top_speed(self, omega: float, duration: float, input_dt: float) -> np.ndarray | None:
        """The set speed in time for a ramped start (None: constant ``omega``)."""
        if self.ramp_s <= 0:
            return None
        t = np.arange(int(math.ceil(duration / input_dt + 1e-9)) + 1) * input_dt
        return float(omega) * np.minimum(t / self.ramp_s, 1.0)

    def state(self, simulator: SimulatorLike, omega: float, params: Mapping[str, float] | None,
              inputs: np.ndarray) -> np.ndarray:
        """The initial state vector of ``simulator`` for this start at top speed ``omega``.

        Parameters
        ----------
        simulator
            The simulator (its string, law and scheme fix the state's layout).
        omega
            Set top speed [rad/s].
        params
            Law parameter values (the steady twist needs the law's torque at ``omega``).
        inputs
            The run's input table (:func:`drillid.simulate.inputs.input_table`); its first
            row gives the set speed and channel values at t = 0.

        Raises
        ------
        ConfigError
            For ``steady`` or ``kicked`` with a top drive, or a law torque that is not finite
            at ``omega``.
        """
        x0 = np.zeros(simulator.kernels.n_state)
        model = simulator.string.reduced
        top0 = float(inputs[0, 1])
        if not self.steady:
            if simulator.driven is not None:
                x0[:] = simulator.driven.initial_state(top0, model)
            else:
                x0[: 2 * model.modes] = model.initial_state(top0)
            return x0
        if simulator.driven is not None:
            raise ConfigError(
                f"--start {self.name} needs the paper's clamped top: with the "
                f"{simulator.string.top_drive.name!r} top drive the controller's steady state "
                "is not computed; use --start rest or spin-up"
            )
        law = simulator.law
        channels = {name: float(inputs[0, 3 + k]) for k, name in enumerate(law.channels)}
        tob = float(law.evaluate([omega], 0.0, params, 0.0, channels)[0])
        if not math.isfinite(tob):
            raise ConfigError(f"the law's torque at Omega = {omega:g} rad/s is not finite "
                              f"({tob}): no steady rotation to start from")
        phi = model.bit_shape
        # q'' + 2 zeta omega q' + omega^2 q = phi T with T = -tob: the static twist.
        x0[: model.modes] = -phi * tob / model.omega_rad_s**2
        if self.kick:
            # The smallest modal velocity that changes the bit's speed (phi . q') by the kick.
            x0[model.modes: 2 * model.modes] = -self.kick * omega * phi / float(phi @ phi)
        return x0


STARTS: dict[str, Start] = {
    start.name: start
    for start in (
        Start("rest", "the string at rest, the top drive starting at Omega (Eq. 10)"),
        Start("spin-up", f"string and top at rest, the set speed ramped to Omega over "
                         f"{SPIN_UP_S:g} s", ramp_s=SPIN_UP_S),
        Start("steady", "steady rotation at Omega (the string twisted by the law's torque)",
              steady=True),
        Start("kicked", f"steady rotation with the bit's speed lowered by "
                        f"{100 * KICK_FRACTION:g} % of Omega", steady=True, kick=KICK_FRACTION),
    )
}
#: The start of every run unless told otherwise.
DEFAULT_START = "rest"


def get_start(start: str | Start) -> Start:
    """The :class:`Start` of a name (a :class:`Start` is returned as it is).

    Raises
    ------
    ConfigError
        For an unknown name, listing the known ones.
    """
    if isinstance(start, Start):
        return start
    try:
        return STARTS[start]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown start {start!r}; known: {', '.join(STARTS)}") from None


def start_for(start: str | Start, clamped_top: bool, top_drive_name: str = "") -> str:
    """The name of ``start`` after checking it fits the string's top.

    Raises
    ------
    ConfigError
        For an unknown name, or a start from steady rotation (``steady``, ``kicked``) with a
        top drive (its controller's steady state is not computed).
    """
    resolved = get_start(start)
    if resolved.steady and not clamped_top:
        raise ConfigError(f"--start {resolved.name} needs the clamped top; the string's "
                          f"{top_drive_name!r} top drive starts from rest or spin-up only")
    return resolved.name


@dataclass(frozen=True)
class Bistability:
    """Whether the deterministic model ends in different regimes from two starts at a speed.

    Attributes
    ----------
    omega
        Top speed [rad/s].
    threshold
        Severity threshold separating the regimes.
    gamma
        Steady-state gamma of the deterministic run from each start (NaN: the run failed).
    """

    omega: float
    threshold: float
    gamma: dict[str, float]

    @property
    def bistable(self) -> bool:
        """True when the runs end on different sides of the threshold (a failed run decides
        nothing)."""
        values = list(self.gamma.values())
        if any(not math.isfinite(g) for g in values):
            return False
        return len({g > self.threshold for g in values}) > 1

    def to_dict(self) -> dict[str, Any]:
        return {"omega": self.omega, "threshold": self.threshold, "gamma": dict(self.gamma),
                "bistable": self.bistable}

    def describe(self) -> str:
        """One line for the terminal."""
        runs = ", ".join(f"from {name} gamma = {g:.3g}" for name, g in self.gamma.items())
        verdict = "bistable" if self.bistable else "one regime"
        return f"{self.omega:g} rad/s: {verdict} ({runs}; threshold {self.threshold:g})"


#: The starts :func:`bistability` compares.
BISTABILITY_STARTS = ("rest", "kicked")


def bistability(gamma_from: Callable[[str], float], omega: float, threshold: float = 0.5,
                starts: tuple[str, ...] = BISTABILITY_STARTS) -> Bistability:
    """Run the deterministic model from each of ``starts`` and compare the regimes.

    Parameters
    ----------
    gamma_from
        ``gamma_from(start_name)``: steady-state gamma of the deterministic run at ``omega``
        from that start (NaN when it failed).
    omega
        Top speed [rad/s].
    threshold
        Severity threshold on gamma separating steady rotation from stick-slip.
    starts
        Names of the starts compared (default: from rest and from steady rotation with a kick).
    """
    if not (math.isfinite(threshold) and threshold > 0):
        raise ConfigError(f"threshold must be a positive severity, got {threshold}")
    gammas = {name: float(gamma_from(get_start(name).name)) for name in starts}
    result = Bistability(float(omega), float(threshold), gammas)
    if result.bistable:
        logger.info("bistable at Omega = %g rad/s: %s", omega, result.describe())
    return result
