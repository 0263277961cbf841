"""Synthetic field-like measurement records with one hidden effect.

The generator simulates the paper's field string at the field operating point with the paper's
law plus (optionally) one *hidden* effect, and turns the simulation into what a downhole sub
would record: a 50 Hz record of bit speed, torque on bit, top-drive speed, weight on bit and
depth, with sensor noise and the window-average smoothing the paper applied to its field data
(section 3: "a window average smoothing was used to filter measurements noise"). An analysis
given the record is not told which effect, if any, is hidden; the data card written next to
it says it for humans, in its ``[data.how_made]`` table.

Pipeline (:func:`generate`)
---------------------------
The hidden effect says what it needs through its hooks (:mod:`drillid.model.effects.base`);
the generator never asks for an effect by name.

1. Input signals on a 50 Hz grid (``input_dt`` 0.02 s), each from its own child of the seed
   (:func:`eta_signal`, :func:`input_signals`): ``eta`` from
   :class:`~drillid.model.gaussian.GaussianProcess` with ``PaperPSD(scale=eta_scale)``; a slowly
   varying weight on bit (mean 100 kN, a sum of random-phase sinusoids with periods of 1-5
   minutes, 8 % standard deviation); depth from a rate of penetration proportional to WOB
   (15 m/h at the mean WOB) starting at the string length; the top-drive speed, constant
   ``omega`` unless the hidden effect's ``varied_channels`` names it (then ``omega`` with a 5 %
   slow set-point wander and a 0.25 Hz controller ripple, or, with ``top_speed_oscillation``,
   a pure oscillation ``omega (1 + A sin(2 pi t / P + phi))`` without wander:
   :func:`oscillating_top_speed`, :data:`TOP_SPEED_OSCILLATION`).
2. True values (:func:`record_laws`, :func:`true_values`, :func:`simulation_values`): the
   paper's law plus the hidden effect; the string is simulated with the effects that act on the
   simulation (``acts_on``), a dynamic effect through its ``simulation_inputs``, and the
   effects' ``clock_parameters`` in simulation time.
3. A simulation (:class:`~drillid.simulate.runner.Simulator`, default scheme) of ``warmup_s +
   duration`` seconds from rest; the first ``warmup_s`` are dropped (the start-up transient) and
   the record's time restarts at 0 (:func:`record_window`).
4. Measurement (:func:`measured_channels`, :func:`sensor_record`): an effect that acts on the
   measurement transforms the recorded channels (``measure``: the sensor lag delays the torque
   channel by ``tau``, interpolated); independent Gaussian white noise is added to every channel
   (:data:`DEFAULT_NOISE`); then every channel but time is smoothed by a centred moving average
   over ``smoothing_s`` (an odd number of samples, so the smoothing adds no lag between
   channels).

:func:`law_record` is the other twin: no string, a prescribed bit speed and the law's torque
(the law fit's twin experiments).

Field-likeness
--------------
With the paper's printed parameters the bit never actually sticks (minimum speed about
0.9 rad/s at Omega = 12.6 rad/s), while the field record shows full stick phases. The hidden
``stiction`` effect at its default truth (:data:`HIDDEN_TRUTH`: a 6 kN m Stribeck peak of width
1 rad/s) is what makes the synthetic record stick: about 0.9 s of stick in cycles of about 9 s
at 12.6 rad/s. Records with another hidden effect, or none, inherit the printed law's behaviour
(deep oscillations without full stick).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from drillid import __version__
from drillid.channels import STATE_CHANNELS
from drillid.data.columns import COLUMNS
from drillid.data.preprocess import moving_average, smoothing_window
from drillid.errors import ConfigError
from drillid.model.effects import Effect, get_effect
from drillid.model.gaussian import GaussianProcess, realization_seed
from drillid.model.law import BitRockLaw
from drillid.model.psd import PaperPSD
from drillid.model.string import StringDescription
from drillid.parameters import Parameter, ParameterSet
from drillid.resources import FIELD_STRING as FIELD_STRING_FILE
from drillid.resources import resource_path
from drillid.serialize import toml_ready, write_toml
from drillid.simulate.result import SimulationResult
from drillid.simulate.runner import Simulator

logger = logging.getLogger(__name__)

FIELD_STRING = resource_path(FIELD_STRING_FILE)

#: The paper's field operating point: top-drive speed of its field record (section 5).
FIELD_OMEGA_RAD_S = 12.6

#: True parameter values of each effect when it is the hidden one (local names). Chosen so the
#: effect visibly changes the record while staying within what drilling reports; "data"
#: constants (reference time, depth, WOB) are filled in from the generated channels.
HIDDEN_TRUTH: dict[str, dict[str, float]] = {
    # A 6 kN m Stribeck peak over the 3.5 kN m Coulomb level, gone by 2 rad/s: puts the record
    # into full stick-slip (about 0.9 s stick per 9-s cycle), as the field data shows.
    "stiction": {"gain": 6000.0, "speed": 1.0},
    # 100 N m per rad/s: 1.3 kN m at the mean speed, about 12 % of the mean torque.
    "viscous": {"coefficient": 100.0},
    # Rock 10 % softer at the start and 10 % harder at the end of the record than mid-record.
    "rock_drift": {"k": 0.10},
    "rock_drift_depth": {"k": 0.10},
    # Torque proportional to WOB (the frictional regime of Detournay & Defourny 1992).
    "wob_coupling": {"exponent": 1.0},
    # Torque channel 60 ms (3 samples at 50 Hz) behind the speed channel.
    "sensor_lag": {"tau": 0.06},
    # No parameters: the top speed varies (see :func:`top_speed_signal`).
    "top_drive": {},
}

#: Standard deviation of the white sensor noise added to each channel at the record's rate,
#: before smoothing (drillid choice: a gyro at 0.05 rad/s, a strain-gauge torque at 100 N m).
DEFAULT_NOISE: dict[str, float] = {
    "bit_speed_rad_s": 0.05,
    "torque_on_bit_Nm": 100.0,
    "top_speed_rad_s": 0.02,
    "wob_N": 1000.0,
    "depth_m": 0.0,
}

#: Window of the moving-average smoothing [s] (drillid choice: the paper does not give its window).
DEFAULT_SMOOTHING_S = 0.1
DEFAULT_WARMUP_S = 100.0

WOB_MEAN_N = 1.0e5
WOB_RELATIVE_STD = 0.08
WOB_PERIODS_S = (60.0, 300.0)
ROP_M_PER_H = 15.0
TOP_SPEED_WANDER = 0.05
TOP_SPEED_RIPPLE = 0.02
TOP_SPEED_RIPPLE_HZ = 0.25

#: The periodic form of a varied top speed (:func:`oscillating_top_speed`), an alternative to
#: the wander and ripple of :func:`top_speed_signal`: a top drive whose speed oscillates, e.g.
#: a speed controller hunting around its set point, with no slow wander. Pass values as
#: ``generate(..., top_speed_oscillation={...})``; the defaults are a mid-range case.
TOP_SPEED_OSCILLATION = ParameterSet.of([
    Parameter("oscillation_amplitude", "1", 0.10, 0.0, 0.5,
              "drillid choice (the 5-15 % top-speed oscillations a top-drive diagnosis must "
              "find)",
              "amplitude of the top-speed oscillation as a fraction of omega"),
    Parameter("oscillation_period_s", "s", 9.0, 0.1, 3600.0,
              "drillid choice (about the field string's stick-slip period at 12.6 rad/s)",
              "period of the top-speed oscillation"),
])

# Seed children: one independent stream per random ingredient, so changing e.g. the noise level
# leaves eta and the channels unchanged.
_STREAM_ETA, _STREAM_NOISE, _STREAM_WOB, _STREAM_TOP = range(4)

RECORD_COLUMNS = (
    "time_s", "bit_speed_rad_s", "torque_on_bit_Nm", "top_speed_rad_s", "wob_N", "depth_m",
)
#: The channels the generator makes (:func:`input_signals`); the others are simulated.
GENERATED_CHANNELS = ("top_speed_rad_s", "wob_N", "depth_m")


@dataclass
class SyntheticRecord:
    """A generated record and everything needed to check it.

    Attributes
    ----------
    frame
        The measurement record (:data:`RECORD_COLUMNS`, canonical names, SI units): what an
        analysis gets.
    truth
        The noise-free simulation over the record window (time restarted at 0), torque including
        ``1 + eta`` and *before* any sensor lag.
    law
        The true law (paper law plus the hidden effect, when it is a law-level effect).
    values
        Its parameter values (prefixed names), in the record's time.
    channels
        Noise-free channel signals on the record's time grid (``wob_N``, ``depth_m``,
        ``top_speed_rad_s``).
    eta
        The fluctuation on the record's time grid.
    how_made
        Plain-value description of the generation (written to the data card).
    """

    frame: pd.DataFrame
    truth: SimulationResult
    law: BitRockLaw
    values: dict[str, float]
    channels: dict[str, np.ndarray]
    eta: np.ndarray
    how_made: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------------- signals
def slow_signal(
    time: np.ndarray, rng: np.random.Generator, periods_s: tuple[float, float], count: int = 4
) -> np.ndarray:
    """Sum of ``count`` sinusoids, periods log-uniform in ``periods_s``, random phases, unit std.

    The standard deviation is normalised on ``time`` itself, so the requested variation is the
    variation actually present in the record.
    """
    periods = np.exp(rng.uniform(np.log(periods_s[0]), np.log(periods_s[1]), count))
    phases = rng.uniform(0.0, 2.0 * np.pi, count)
    signal = np.sum(np.sin(2.0 * np.pi * time[:, None] / periods + phases), axis=1)
    signal -= signal.mean()
    return signal / signal.std()


def wob_signal(time: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Weight on bit [N]: the mean WOB with an 8 % slow variation."""
    return WOB_MEAN_N * (1.0 + WOB_RELATIVE_STD * slow_signal(time, rng, WOB_PERIODS_S))


def depth_signal(time: np.ndarray, wob: np.ndarray, start_m: float) -> np.ndarray:
    """Bit depth [m]: rate of penetration proportional to WOB, 15 m/h at the mean WOB."""
    rate = ROP_M_PER_H / 3600.0 * wob / WOB_MEAN_N
    steps = 0.5 * (rate[1:] + rate[:-1]) * np.diff(time)
    return start_m + np.concatenate([[0.0], np.cumsum(steps)])


def top_speed_signal(time: np.ndarray, omega: float, rng: np.random.Generator) -> np.ndarray:
    """Measured top speed [rad/s] for the hidden ``top_drive`` effect.

    ``omega`` with a 5 % set-point wander (periods 40-200 s) and a 2 % ripple at 0.25 Hz, near
    the string's second mode, as a speed controller fed back by the string's torque produces.
    """
    wander = TOP_SPEED_WANDER * slow_signal(time, rng, (40.0, 200.0))
    ripple = TOP_SPEED_RIPPLE * np.sin(2.0 * np.pi * TOP_SPEED_RIPPLE_HZ * time
                                       + rng.uniform(0.0, 2.0 * np.pi))
    return omega * (1.0 + wander + ripple)


def oscillating_top_speed(time: np.ndarray, omega: float, rng: np.random.Generator,
                          oscillation: Mapping[str, float]) -> np.ndarray:
    """Measured top speed [rad/s] oscillating as ``omega (1 + A sin(2 pi t / P + phi))``.

    ``oscillation`` holds ``oscillation_amplitude`` (A, a fraction of ``omega``) and
    ``oscillation_period_s`` (P), see :data:`TOP_SPEED_OSCILLATION`; the phase ``phi`` is drawn
    from ``rng`` (so the record does not start on a node of the oscillation by construction).
    There is no slow wander: the slow speed is ``omega`` up to a fraction of one period.
    """
    amplitude = float(oscillation["oscillation_amplitude"])
    period = float(oscillation["oscillation_period_s"])
    phase = rng.uniform(0.0, 2.0 * np.pi)
    return omega * (1.0 + amplitude * np.sin(2.0 * np.pi * time / period + phase))


# ---------------------------------------------------------------------------------- checks
def _check_number(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float that is positive (or zero when ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be {bound}, got {value}")
    return value


def _noise_levels(sensor_noise: Mapping[str, float] | None) -> dict[str, float]:
    levels = dict(DEFAULT_NOISE)
    if sensor_noise is None:
        return levels
    unknown = sorted(set(sensor_noise) - set(levels))
    if unknown:
        raise ConfigError(
            f"sensor_noise: unknown channel(s) {', '.join(unknown)}; noise can be set for "
            f"{', '.join(levels)}"
        )
    for name, value in sensor_noise.items():
        levels[name] = _check_number(f"sensor_noise[{name!r}]", value, allow_zero=True)
    return levels


def hidden_effects() -> list[str]:
    """Effects the generator knows true values for (any other needs ``hidden_values``)."""
    return sorted(HIDDEN_TRUTH)


# ---------------------------------------------------------------------------------- generator
def _hidden_effect(hidden: str | None,
                   hidden_values: Mapping[str, float] | None) -> tuple[Effect | None,
                                                                        dict[str, float]]:
    """The hidden effect and its true values (local names), checked against what the
    generator can make."""
    if hidden is None:
        return None, {}
    effect = get_effect(hidden)  # clear error for an unknown name
    if hidden in BitRockLaw.named("paper").effect_names:
        raise ConfigError(
            f"{hidden} is part of the paper's law already; hide another effect "
            f"({', '.join(hidden_effects())})"
        )
    truth = {**HIDDEN_TRUTH.get(hidden, {}), **(hidden_values or {})}
    free = [p.name for p in effect.parameters if p.name not in effect.fixed]
    missing = [name for name in free if name not in truth]
    if missing:
        raise ConfigError(
            f"no true value for parameter(s) {', '.join(missing)} of the hidden effect "
            f"{hidden!r}; pass hidden_values={{...}}"
        )
    # The bit's angle is the simulation's own (drillid.channels.STATE_CHANNELS).
    unknown = sorted((set(effect.requires) | set(effect.varied_channels))
                     - set(GENERATED_CHANNELS) - STATE_CHANNELS)
    if unknown:
        raise ConfigError(
            f"the hidden effect {hidden!r} needs channel(s) {', '.join(unknown)}, which the "
            f"generator does not make (it makes {', '.join(GENERATED_CHANNELS)})"
        )
    return effect, truth


def input_signals(time: np.ndarray, omega: float, start_depth_m: float, seed: int,
                  varied: Sequence[str] = (),
                  oscillation: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """The generated channels on the simulation grid ``time`` (pipeline step 1).

    Weight on bit and depth always vary, as a field record's do (:func:`wob_signal`,
    :func:`depth_signal`); the top speed is the constant ``omega`` unless ``varied`` (the hidden
    effect's :attr:`~drillid.model.effects.Effect.varied_channels`) names it: then it wanders
    and ripples (:func:`top_speed_signal`), or oscillates when ``oscillation`` is given
    (:func:`oscillating_top_speed`). Each random channel draws from its own child of ``seed``.
    """
    wob = wob_signal(time, np.random.default_rng(realization_seed(seed, _STREAM_WOB)))
    depth = depth_signal(time, wob, start_depth_m)
    if "top_speed_rad_s" in varied:
        top_rng = np.random.default_rng(realization_seed(seed, _STREAM_TOP))
        if oscillation is not None:
            top_speed = oscillating_top_speed(time, omega, top_rng, oscillation)
        else:
            top_speed = top_speed_signal(time, omega, top_rng)
    else:
        top_speed = np.full(time.size, omega)
    return {"wob_N": wob, "depth_m": depth, "top_speed_rad_s": top_speed}


def eta_signal(seed: int, eta_scale: float, dt: float, duration: float, n: int) -> np.ndarray:
    """``n`` samples of eta at ``dt`` from ``PaperPSD(scale=eta_scale)`` (zero for scale 0)."""
    if eta_scale == 0:
        return np.zeros(n)
    process = GaussianProcess(PaperPSD(scale=eta_scale), dt=dt, duration=duration)
    return process.sample(realization_seed(seed, _STREAM_ETA))[:n]


def record_laws(effect: Effect | None) -> tuple[BitRockLaw, BitRockLaw]:
    """The record's true law and the law the string is simulated with.

    The true law is the paper's law plus the hidden effect. The simulated law leaves out a
    dynamic effect (it acts through the simulation's inputs) and an effect that acts on the
    measurement (applied to the recorded channels afterwards).
    """
    if effect is None:
        return BitRockLaw.named("paper"), BitRockLaw.named("paper")
    simulated = effect.level == "law" and effect.acts_on == "simulation"
    return (BitRockLaw.named("paper", effects=[effect.name]),
            BitRockLaw.named("paper", effects=[effect.name] if simulated else []))


def true_values(law: BitRockLaw, effect: Effect | None, truth: Mapping[str, float],
                law_values: Mapping[str, float] | None,
                window_signals: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Every parameter of the true ``law`` (prefixed names), in the record's time.

    The paper's parameters (with ``law_values``), then the hidden effect's: its ``truth``, and
    its data-derived constants from ``window_signals`` (the clean channels over the record
    window), as an analysis would compute them from the record.
    """
    values = BitRockLaw.named("paper").parameters.resolve(law_values)
    if effect is not None and len(effect.parameters):
        constants = effect.guess(window_signals)
        prefix = effect.parameter_prefix()
        for parameter in effect.parameters:
            values[prefix + parameter.name] = truth.get(parameter.name, constants[parameter.name])
    return law.parameters.resolve(values)


def simulation_values(law: BitRockLaw, values: Mapping[str, float],
                      warmup_s: float) -> dict[str, float]:
    """The simulated ``law``'s values in simulation time, which runs ``warmup_s`` ahead of the
    record's (the effects' :attr:`~drillid.model.effects.Effect.clock_parameters` shift)."""
    shifted = {name: values[name] for name in law.parameters.names}
    for effect in law.effects:
        for name in effect.clock_parameters:
            shifted[effect.parameter_prefix() + name] += warmup_s
    return shifted


def _simulator(simulator: Simulator | None, string: StringDescription, law: BitRockLaw,
               dt: float) -> Simulator:
    if simulator is None:
        return Simulator(string, law, output_dt=dt)
    if simulator.law.structure_key() != law.structure_key():
        raise ConfigError(
            f"the simulator's law ({simulator.law.label}) is not the law to simulate "
            f"({law.label}); pass simulator=None or one built for that law"
        )
    return simulator


def record_window(result: SimulationResult, warmup_s: float) -> tuple[SimulationResult,
                                                                       np.ndarray]:
    """The simulation without its first ``warmup_s`` (time restarted at 0), and the mask of
    the kept samples of ``result``."""
    keep = result.time >= warmup_s - 1e-9
    data = result.data[keep].copy()
    data[:, 0] -= warmup_s
    window = SimulationResult(
        data=data, omega=result.omega, scheme=result.scheme, dt_s=result.dt_s,
        wall_s=result.wall_s, backend=result.backend, stats=result.stats,
    )
    return window, keep


def measured_channels(result: SimulationResult, signals: Mapping[str, np.ndarray],
                      effect: Effect | None, values: Mapping[str, float]) -> dict[str, np.ndarray]:
    """The noise-free channels as the sensors record them, over the whole simulation.

    The simulated bit speed and torque and the generated channels; a hidden effect that acts on
    the measurement transforms them (:meth:`~drillid.model.effects.Effect.measure`), over the
    whole run so that a delay reaches back into the warm-up.
    """
    n = result.time.size
    channels = {"bit_speed_rad_s": result.bit_speed, "torque_on_bit_Nm": result.torque_on_bit,
                **{name: signal[:n] for name, signal in signals.items()}}
    if effect is not None and effect.acts_on == "measurement":
        channels = effect.measure(result.time, channels, effect.local(values))
    return channels


def sensor_record(time: np.ndarray, clean: Mapping[str, np.ndarray], noise: Mapping[str, float],
                  rng: np.random.Generator, window: int) -> pd.DataFrame:
    """The record: each channel of :data:`RECORD_COLUMNS` with white noise, then the moving
    average over ``window`` samples."""
    frame = pd.DataFrame({"time_s": time})
    for name in RECORD_COLUMNS[1:]:
        # Draw every channel's noise even at level 0, so each channel's noise does not depend
        # on the other channels' levels.
        draw = rng.standard_normal(time.size)
        frame[name] = moving_average(clean[name] + noise[name] * draw, window)
    return frame


def generate(
    hidden: str | None = None,
    eta_scale: float = 1.0,
    duration: float = 600.0,
    omega: float = FIELD_OMEGA_RAD_S,
    seed: int = 0,
    sample_rate_hz: float = 50.0,
    smoothing_s: float = DEFAULT_SMOOTHING_S,
    sensor_noise: Mapping[str, float] | None = None,
    law_values: Mapping[str, float] | None = None,
    hidden_values: Mapping[str, float] | None = None,
    warmup_s: float = DEFAULT_WARMUP_S,
    string: StringDescription | None = None,
    simulator: Simulator | None = None,
    top_speed_oscillation: Mapping[str, float] | None = None,
) -> SyntheticRecord:
    """Generate a synthetic record of the field string with at most one hidden effect.

    Parameters
    ----------
    hidden
        Name of the hidden effect (see :func:`hidden_effects`; any registered effect works with
        ``hidden_values``), or None for the paper's law alone.
    eta_scale
        Multiplies the standard deviation of eta (1: the paper's PSD, std 1.4 %; 5: std 7 %).
    duration
        Length of the record [s] (after the warm-up).
    omega
        Top-drive speed [rad/s] (mean of the top speed when the hidden effect varies it).
    seed
        Non-negative int; the record is a deterministic function of all arguments.
    sample_rate_hz
        Rate of the record (the simulator's output rate, also the rate of eta and the channels).
    smoothing_s
        Moving-average window [s]; 0 disables smoothing.
    sensor_noise
        Noise standard deviation per channel in SI units, overriding :data:`DEFAULT_NOISE`
        (``{}`` keeps the defaults; set entries to 0 for a noise-free channel).
    law_values
        Overrides of the paper's law parameters (``b0``..``beta2``).
    hidden_values
        Overrides of the hidden effect's true values (local names, as in :data:`HIDDEN_TRUTH`).
    warmup_s
        Simulated time dropped at the start (start-up transient from rest).
    string
        The drill string; default the paper's field string.
    simulator
        A ready :class:`Simulator` for the right law (reuse it across calls to save the kernel
        load); built when None.
    top_speed_oscillation
        For a hidden effect that varies the top speed (``top_drive``): make it the pure
        oscillation ``omega (1 + A sin(2 pi t / P + phi))`` instead of the wander and ripple;
        keys of :data:`TOP_SPEED_OSCILLATION` (``oscillation_amplitude``,
        ``oscillation_period_s``), missing ones at their defaults. None: wander and ripple.

    Returns
    -------
    SyntheticRecord

    Raises
    ------
    ConfigError
        For an unknown hidden effect, missing true values or an invalid number, or a
        ``top_speed_oscillation`` for a record whose top speed is constant.
    """
    eta_scale = _check_number("eta_scale", eta_scale, allow_zero=True)
    duration = _check_number("duration", duration)
    omega = _check_number("omega", omega)
    sample_rate_hz = _check_number("sample_rate_hz", sample_rate_hz)
    smoothing_s = _check_number("smoothing_s", smoothing_s, allow_zero=True)
    warmup_s = _check_number("warmup_s", warmup_s, allow_zero=True)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    noise = _noise_levels(sensor_noise)
    dt = 1.0 / sample_rate_hz
    string = string if string is not None else StringDescription.from_toml(FIELD_STRING)
    effect, truth = _hidden_effect(hidden, hidden_values)

    # Inputs on the simulation grid (t = 0 is the start of the warm-up).
    total = warmup_s + duration
    n_total = int(math.ceil(total / dt - 1e-9)) + 1
    sim_time = np.arange(n_total) * dt
    # The record window on this grid, as the simulator's output and record_window give it: a
    # warm-up that is not a whole number of samples starts the record at the next sample, and
    # the grid may run one sample past the last output.
    start = int(math.ceil(warmup_s / dt - 1e-9))
    end = int(math.floor(total / dt + 1e-9)) + 1
    eta = eta_signal(seed, eta_scale, dt, total, n_total)
    varied = effect.varied_channels if effect is not None else ()
    oscillation = None
    if top_speed_oscillation is not None:
        if "top_speed_rad_s" not in varied:
            raise ConfigError(
                "top_speed_oscillation needs a hidden effect that varies the top speed (e.g. "
                f"top_drive); the hidden effect {hidden!r} keeps it constant"
            )
        oscillation = TOP_SPEED_OSCILLATION.resolve(top_speed_oscillation)
    signals = input_signals(sim_time, omega, float(string.length_m), seed, varied, oscillation)

    model_law, simulated_law = record_laws(effect)
    window_signals = {"time_s": sim_time[start:end] - warmup_s,
                      **{name: signal[start:end] for name, signal in signals.items()}}
    values = true_values(model_law, effect, truth, law_values, window_signals)
    drive = ({} if effect is None or effect.level != "dynamic" else
             effect.simulation_inputs({name: signals[name] for name in effect.requires}))

    simulator = _simulator(simulator, string, simulated_law, dt)
    logger.info("simulating %.0f s of the field string at %.3g rad/s (%s)", total, omega,
                simulated_law.label)
    result = simulator.run(
        omega, total, simulation_values(simulated_law, values, warmup_s), eta=eta, input_dt=dt,
        channels={name: signals[name] for name in simulated_law.measured_channels}, **drive,
    )
    truth_result, keep = record_window(result, warmup_s)

    def windowed(signal: np.ndarray) -> np.ndarray:
        # The record window of a signal on the simulation grid.
        return signal[:keep.size][keep]

    clean = {name: windowed(channel) for name, channel in
             measured_channels(result, signals, effect, values).items()}
    window = smoothing_window(smoothing_s, sample_rate_hz)
    frame = sensor_record(truth_result.time, clean, noise,
                          np.random.default_rng(realization_seed(seed, _STREAM_NOISE)), window)
    how_made = _how_made(
        effect, seed=seed, eta_scale=eta_scale, duration=duration, omega=omega,
        sample_rate_hz=sample_rate_hz, smoothing_s=smoothing_s, window=window, noise=noise,
        warmup_s=warmup_s, string=string, simulator=simulator, law=model_law, values=values,
        varied_top_speed="top_speed_rad_s" in varied, driven="top_speed" in drive,
        python_only=bool(hidden_values), oscillation=oscillation, law_values=law_values,
    )
    return SyntheticRecord(
        frame=frame, truth=truth_result, law=model_law, values=values,
        channels={name: windowed(signal) for name, signal in signals.items()},
        eta=windowed(eta), how_made=how_made,
    )


def _how_made(effect: Effect | None, *, seed: int, eta_scale: float, duration: float,
              omega: float, sample_rate_hz: float, smoothing_s: float, window: int,
              noise: Mapping[str, float], warmup_s: float, string: StringDescription,
              simulator: Simulator, law: BitRockLaw, values: Mapping[str, float],
              varied_top_speed: bool, driven: bool, python_only: bool,
              oscillation: Mapping[str, float] | None = None,
              law_values: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The plain-value description of a generated record (its data card's ``how_made``).

    Its ``command`` makes the record again; ``law_values`` and ``oscillation`` appear in it as
    ``--law-values`` and ``--top-oscillation``, and ``python_only`` marks what the command
    cannot say (``hidden_values``).
    """
    hidden = effect.name if effect is not None else "none"
    command = (
        f"drillid synth --hidden {hidden} --out FILE --seed {seed} "
        f"--eta-scale {eta_scale:g} --duration {duration:g} --omega {omega:g} "
        f"--sample-rate {sample_rate_hz:g} --smoothing {smoothing_s:g} "
        f"--speed-noise {noise['bit_speed_rad_s']:g} --torque-noise {noise['torque_on_bit_Nm']:g}"
    )
    # repr(float) is the shortest text that reads back as the same number, so the command
    # makes the same law and top speed (":g" would round them to six digits).
    if law_values:
        assignments = ",".join(f"{name}={float(value)!r}" for name, value in law_values.items())
        command += f" --law-values '{assignments}'"
    if varied_top_speed and oscillation is not None:
        command += (f" --top-oscillation {float(oscillation['oscillation_amplitude'])!r}:"
                    f"{float(oscillation['oscillation_period_s'])!r}")
    other_noise = {k: v for k, v in noise.items()
                   if k not in ("bit_speed_rad_s", "torque_on_bit_Nm") and v != DEFAULT_NOISE[k]}
    if python_only or warmup_s != DEFAULT_WARMUP_S or other_noise:
        command += "  (plus Python-only options: see the other entries)"
    if varied_top_speed and oscillation is not None:
        top_speed = (f"top_speed_rad_s: omega x (1 + {oscillation['oscillation_amplitude']:g} "
                     f"sin(2 pi t / {oscillation['oscillation_period_s']:g} s + random phase)), "
                     "no wander" + (", driving the string" if driven else ""))
    elif varied_top_speed:
        top_speed = ("top_speed_rad_s: omega x (1 + 5 % wander + 2 % ripple at 0.25 Hz)"
                     + (", driving the string" if driven else ""))
    else:
        top_speed = "top_speed_rad_s: constant omega"
    artefact = (f"{effect.measurement_summary}; "
                if effect is not None and effect.acts_on == "measurement" else "")
    described = {
        "generator": "drillid.synth.generate",
        "command": command,
        "drillid_version": __version__,
        "seed": seed,
        "hidden_effect": hidden,
        "eta_scale": eta_scale,
        "eta_psd": "PaperPSD(f0=0.27, A0=-7.6, a=-3.13, b=-11.67), the paper's Eq. (15), "
                   f"standard deviation times {eta_scale:g}",
        "omega_rad_s": omega,
        "duration_s": duration,
        "warmup_s": warmup_s,
        "sample_rate_hz": sample_rate_hz,
        "smoothing": (f"centred moving average over {window} samples "
                      f"({window / sample_rate_hz:g} s)" if window > 1 else "none"),
        "sensor_noise_std": dict(noise),
        "string": string.name,
        "scheme": f"{simulator.scheme_name}, dt = {simulator.dt:g} s",
        "true_law": law.label,
        "true_values": dict(values),
        "channels": (
            f"wob_N: {WOB_MEAN_N:g} N with {WOB_RELATIVE_STD:.0%} slow variation (periods "
            f"{WOB_PERIODS_S[0]:g}-{WOB_PERIODS_S[1]:g} s); depth_m: from "
            f"{float(string.length_m):g} m at {ROP_M_PER_H:g} m/h x WOB / mean WOB; "
            + top_speed
        ),
        "measurement": artefact + "white Gaussian noise per channel, then the moving average",
        "note": (
            "with the paper's printed law the bit does not fully stick at 12.6 rad/s (minimum "
            "speed about 0.9 rad/s); full stick phases come from the stiction effect"
        ),
    }
    if varied_top_speed and oscillation is not None:
        # Only records made with the option carry the key: other data cards are unchanged.
        described["top_speed_oscillation"] = dict(oscillation)
    return described


def make_measurements(hidden: str | None = None, **options: Any) -> pd.DataFrame:
    """The measurement record of :func:`generate` (a DataFrame with canonical columns).

    ``frame.attrs["how_made"]`` carries the generation description written to data cards.
    """
    record = generate(hidden, **options)
    frame = record.frame.copy()
    frame.attrs["how_made"] = record.how_made
    return frame


# ---------------------------------------------------------------------------------- law twins
def law_record(
    law: BitRockLaw,
    values: Mapping[str, float],
    *,
    duration: float = 600.0,
    sample_rate_hz: float = 50.0,
    seed: int = 0,
    eta_psd: Any | None = None,
    noise_fraction: float = 0.005,
    torque_noise_Nm: float | None = None,
    speed_noise_rad_s: float = 0.02,
    smoothing_samples: int = 5,
    peak_speed_range: tuple[float, float] = (8.0, 30.0),
    slip_range_s: tuple[float, float] = (3.0, 7.0),
    stick_range_s: tuple[float, float] = (1.0, 3.0),
    stick_torque_factor: float = 1.0,
    stick: bool = True,
    speed_floor_rad_s: float = 2.0,
) -> pd.DataFrame:
    """A stick-slip-like record made from known law parameters (the law fit's twins).

    The bit speed is prescribed cycle by cycle: a stick phase (speed exactly zero) and a slip
    pulse ``W sin(pi u)`` with ``u = s^0.6`` (``s`` the normalised slip time; the exponent makes
    the bit accelerate faster than it decelerates, as measured), peak ``W`` and durations drawn
    per cycle from the given ranges. With ``stick=False`` the speed never stops: it oscillates
    between ``speed_floor_rad_s`` and the peak (torsional oscillation without stick).

    The torque in slip is the law times ``1 + eta`` (eta from ``GaussianProcess(eta_psd)``,
    default :class:`~drillid.model.psd.PaperPSD`), plus white sensor noise of
    ``noise_fraction`` times the RMS torque (or ``torque_noise_Nm`` when given); in stick it is
    a ramp set by the string (from the
    last slip torque to ``stick_torque_factor`` times the break-away torque), which the law does
    not describe. Speed gets white noise of ``speed_noise_rad_s``. Both are then smoothed by a
    centred moving average of ``smoothing_samples`` samples (the window smoothing of field
    data; ``np.convolve``, zero-padded, so the first and last two samples are pulled towards
    zero). The columns are canonical; the acceleration is not given (the fit estimates it). The
    true bit speed and acceleration, eta, the stick mask and the law's torque are in
    ``frame.attrs``.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / sample_rate_hz
    n = int(round(duration * sample_rate_hz)) + 1
    time = np.arange(n) * dt
    speed = np.zeros(n)
    acceleration = np.zeros(n)
    in_stick = np.zeros(n, dtype=bool)
    cursor = 0.0
    while cursor < duration:
        stick_s = float(rng.uniform(*stick_range_s)) if stick else 0.0
        slip_s = float(rng.uniform(*slip_range_s))
        peak = float(rng.uniform(*peak_speed_range))
        floor = 0.0 if stick else speed_floor_rad_s
        stick_part = (time >= cursor) & (time < cursor + stick_s)
        in_stick |= stick_part
        start = cursor + stick_s
        part = (time >= start) & (time < start + slip_s)
        s = (time[part] - start) / slip_s
        u = s**0.6
        speed[part] = floor + (peak - floor) * np.sin(np.pi * u)
        with np.errstate(divide="ignore"):
            du_ds = np.where(s > 0, 0.6 * s ** (-0.4), 0.0)
        acceleration[part] = (peak - floor) * np.pi * np.cos(np.pi * u) * du_ds / slip_s
        cursor = start + slip_s
    psd = eta_psd if eta_psd is not None else PaperPSD()
    eta = GaussianProcess(psd, dt=dt, duration=duration).sample(
        np.random.SeedSequence([seed, 1]))[:n]
    law_torque = law.evaluate(speed, acceleration, values, time, None)
    torque = law_torque * (1.0 + eta)
    if stick:
        break_away = float(-values.get("b0", law.parameters["b0"].default))
        starts = np.flatnonzero(np.diff(in_stick.astype(int)) == 1) + 1
        if in_stick[0]:
            starts = np.concatenate([[0], starts])
        for first in starts:
            last = first
            while last < n and in_stick[last]:
                last += 1
            begin = torque[first - 1] if first > 0 else break_away
            torque[first:last] = np.linspace(begin, stick_torque_factor * break_away * 1.3,
                                             last - first)
    # Noise relative to the slip torque, so that the stick torque does not change it.
    scale = float(np.sqrt(np.mean(law_torque[~in_stick] ** 2)))
    sigma = noise_fraction * scale if torque_noise_Nm is None else float(torque_noise_Nm)
    torque = torque + rng.normal(0.0, sigma, n)
    speed_measured = speed + rng.normal(0.0, speed_noise_rad_s, n)
    if smoothing_samples > 1:
        kernel = np.ones(smoothing_samples) / smoothing_samples
        torque = np.convolve(torque, kernel, mode="same")
        speed_measured = np.convolve(speed_measured, kernel, mode="same")
    frame = pd.DataFrame({"time_s": time, "bit_speed_rad_s": speed_measured,
                          "torque_on_bit_Nm": torque})
    frame.attrs.update(true_speed=speed, true_acceleration=acceleration, eta=eta,
                       stick=in_stick, law_torque=law_torque)
    return frame


# ---------------------------------------------------------------------------------- files
def card_content(data_file: str, how_made: Mapping[str, Any], description: str,
                 sample_rate_hz: float) -> dict[str, Any]:
    """The TOML data card (format of :func:`drillid.data.columns.read_data_card`)."""
    columns = {
        key: {"name": column.name, "unit": column.unit}
        for key, column in COLUMNS.items() if column.name in RECORD_COLUMNS
    }
    return {
        "data": {
            "file": data_file,
            "description": description,
            "synthetic": True,
            "sample_rate_hz": sample_rate_hz,
            "source": f"drillid {__version__} synthetic generator (drillid.synth)",
            "how_made": toml_ready(how_made),
        },
        "columns": columns,
    }


def write_record(
    path: str | Path,
    hidden: str | None = None,
    *,
    card: bool = True,
    description: str | None = None,
    record: SyntheticRecord | None = None,
    **options: Any,
) -> tuple[Path, Path | None]:
    """Generate a record and write it as CSV or Parquet, with a TOML data card next to it.

    Parameters
    ----------
    path
        Output file; ``.csv`` or ``.parquet`` (the card is the same path with ``.toml``).
    hidden, options
        Arguments of :func:`generate`.
    card
        Write the data card.
    description
        The card's description; the default says it is synthetic without naming the effect.
    record
        An already generated record to write instead of generating one.

    Returns
    -------
    (data_path, card_path)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigError(f"output file {path} must end in .csv or .parquet")
    if record is None:
        record = generate(hidden, **options)
    elif hidden is not None or options:
        raise ConfigError("pass either record= or the generator's arguments, not both")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        # 8 significant digits keep depth (thousands of metres) to the millimetre.
        record.frame.to_csv(path, index=False, float_format="%.8g")
    else:
        record.frame.to_parquet(path, index=False)
    card_path = None
    if card:
        card_path = path.with_suffix(".toml")
        rate = float(record.how_made["sample_rate_hz"])
        text = description or (
            "SYNTHETIC field-like downhole record made by drillid's generator: the paper's field "
            f"string at {record.how_made['omega_rad_s']:g} rad/s, "
            f"{record.how_made['duration_s']:g} s at {rate:g} Hz, with sensor noise and "
            "window-average smoothing. Not a measurement."
        )
        content = card_content(path.name, record.how_made, text, rate)
        write_toml(card_path, content, header=(
            "# Data card of a SYNTHETIC record (drillid.synth). [data.how_made] says how it\n"
            "# was made, including any hidden effect: it is for people, analyses read [columns].\n"
        ))
    logger.info("wrote %s (%d samples)%s", path, len(record.frame),
                f" and {card_path}" if card_path else "")
    return path, card_path
