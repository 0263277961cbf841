"""Run the reduced drill-string model through the compiled C driver.

The integrator loop exists once, in ``driver.c``: the scheme's kernels are generated to C,
compiled with the driver and called here. There is no interpreted fallback (it ran some 900
times slower, so a missing compiler would have turned a minutes-long sweep into days without
anyone deciding it); without a C compiler the simulator raises
:class:`~drillid.errors.CompileError` naming the fix. ``tests/simulate/reference_loop.py``
holds a line-by-line Python transcription of the driver that the tests compare with it.

>>> from drillid.model.string import StringDescription
>>> from drillid.model.law import BitRockLaw
>>> from drillid.resources import FIELD_STRING, resource_path
>>> string = StringDescription.from_toml(resource_path(FIELD_STRING))
>>> simulator = Simulator(string, BitRockLaw.named("paper"))
>>> result = simulator.run(omega=12.6, duration=200.0)      # doctest: +SKIP
>>> result.metrics().gamma                                  # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from drillid.channels import BIT_ANGLE
from drillid.errors import ConfigError, IntegratorBlowUpError, SimulationError
from drillid.model.drives.system import driven_system
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.compiler import CompiledKernels, compile_kernels
from drillid.simulate.inputs import input_table
from drillid.simulate.result import OUTPUT_COLUMNS, SimulationResult
from drillid.simulate.schemes import (
    BASE_INPUTS,
    DEFAULT_SCHEME,
    DrivenExponentialScheme,
    ExponentialScheme,
    Kernels,
    Scheme,
    StepLimit,
    get_scheme,
)
from drillid.simulate.start import DEFAULT_START, Start, get_start

__all__ = ["Simulator", "StepPlan", "run_driver", "simulate"]

logger = logging.getLogger(__name__)

#: Status codes of ``drillid_run`` (the ``DRILLID_*`` defines of driver.c).
STATUS_OK, STATUS_BLOWUP, STATUS_NO_CONVERGENCE = 0, 1, 2
STATUS_BAD_ALLOC, STATUS_KERNEL_ERROR, STATUS_NONFINITE_LAW = 3, 4, 5
STATUS_MESSAGES = {
    STATUS_BLOWUP: "blow-up",
    STATUS_NO_CONVERGENCE: "torque iteration did not converge",
    STATUS_BAD_ALLOC: "out of memory",
    STATUS_KERNEL_ERROR: "kernel evaluation failed",
    STATUS_NONFINITE_LAW: "the bit-rock law gave a non-finite torque",
}
#: Length of the driver's statistics vector (see ``drillid_run`` in driver.c).
N_STATS = 6


@dataclass(frozen=True)
class StepPlan:
    """Everything one call of the integrator loop needs, as the driver takes it.

    Attributes
    ----------
    state
        Initial state (modal coordinates and velocities, plus scheme extras).
    steps, output_rows
        Number of time steps and of rows of the output grid.
    inputs, input_dt
        Input table (see :func:`drillid.simulate.inputs.input_table`) and its row spacing [s].
    params, constants
        Law parameter vector and the scheme's constants vector.
    dt, output_dt
        Time step and output spacing [s].
    rtol, max_iter
        Tolerance and largest number of residual evaluations of the implicit torque equation.
    speed_limit
        Bit speed [rad/s] beyond which the run counts as blown up.
    record_top
        Whether the top's columns (speed, torque, motor torque) are computed; when False they
        are NaN and the loop saves their observation at every step.
    output_t0
        Time of the first output row [s] (rows at ``output_t0 + j output_dt``).
    angle_slot
        Position in the driver's input vector ``z`` of the bit's angle, a law channel the run
        integrates from its own bit speed (:data:`drillid.channels.STATE_CHANNELS`); -1
        when the law does not use it.
    """

    state: np.ndarray
    steps: int
    output_rows: int
    inputs: np.ndarray
    input_dt: float
    params: np.ndarray
    constants: np.ndarray
    dt: float
    output_dt: float
    rtol: float
    max_iter: int
    speed_limit: float
    record_top: bool = True
    output_t0: float = 0.0
    angle_slot: int = -1


class LoopOutput(NamedTuple):
    """What the integrator loop returns: the output grid, its raw statistics, its status."""

    out: np.ndarray
    raw_stats: np.ndarray
    status: int


def angle_slot(law: BitRockLaw) -> int:
    """Position of the bit's angle in the driver's input vector ``z`` (``[t, eta, omega,
    omega_dot, channels...]``), or -1 when the law does not use it."""
    if BIT_ANGLE not in law.channels:
        return -1
    return len(BASE_INPUTS) + law.channels.index(BIT_ANGLE)


def run_driver(compiled: CompiledKernels, plan: StepPlan) -> LoopOutput:
    """Run ``plan`` through the compiled driver (``drillid_run`` in driver.c)."""
    state = np.ascontiguousarray(plan.state, dtype=float).copy()  # the driver updates it
    out = np.zeros((plan.output_rows, len(OUTPUT_COLUMNS)))
    raw = np.zeros(N_STATS)
    status = compiled.run(
        plan.steps, plan.dt, 0.0, state, 0.0, plan.inputs.shape[0], 0.0, plan.input_dt,
        plan.inputs.shape[1], np.ascontiguousarray(plan.inputs),
        np.ascontiguousarray(plan.params), np.ascontiguousarray(plan.constants), plan.rtol,
        plan.max_iter, plan.speed_limit, plan.output_rows, plan.output_t0, plan.output_dt, out,
        raw,
        int(plan.record_top), int(plan.angle_slot),
    )
    return LoopOutput(out, raw, int(status))


class Simulator:
    """Fixed-step simulation of a string with a bit-rock law.

    Parameters
    ----------
    string
        The drill string (geometry, mesh, modes, damping).
    law
        The bit-rock law; default the paper's (base law + hysteresis).
    scheme
        ``"exponential"`` (default: exact modal propagation, dt = 5 ms), ``"paper"`` (modified
        Euler, dt = 0.512 ms) or ``"paper-lagged"`` (artefact demonstration).
    dt
        Time step [s]; default the scheme's, or ``output_dt`` when that is finer. It may not
        exceed the output interval, nor the scheme's step limit on this string
        (:meth:`~drillid.simulate.schemes.Scheme.step_limit`, set by the highest retained mode).
    output_dt
        Spacing of the output grid [s] (default 0.02 s, 50 Hz like downhole data).
    rtol
        Tolerance of the implicit torque equation: ``|R| <= rtol (1 + |T|)`` N m.
    max_iter
        Largest number of residual evaluations per step.

    Raises
    ------
    ConfigError
        For an unknown scheme, or a time step that is not positive, exceeds the output interval
        or the scheme's step limit.
    CompileError
        On the first run (or :attr:`compiled`), when there is no C compiler or it fails.
    """

    def __init__(
        self,
        string: StringDescription,
        law: BitRockLaw | None = None,
        scheme: str = DEFAULT_SCHEME,
        dt: float | None = None,
        output_dt: float = 0.02,
        rtol: float = 1e-10,
        max_iter: int = 80,
    ) -> None:
        self.string = string
        self.law = law if law is not None else BitRockLaw.named("paper")
        self.scheme_name = scheme
        self.scheme: Scheme = get_scheme(scheme)
        #: The string with its top drive as one linear system (None: the paper's clamped top).
        self.driven = driven_system(string)
        if self.driven is not None:
            # A top drive couples the string's modes through its controller: only the
            # exponential scheme propagates the closed loop (exactly).
            if type(self.scheme) is not ExponentialScheme:
                raise ConfigError(
                    f"the {scheme} scheme models the paper's clamped top only; the string's "
                    f"{string.top_drive.name!r} top drive needs the exponential scheme "
                    "(--scheme exponential, the default)"
                )
            self.scheme = DrivenExponentialScheme(self.driven)
        if not (math.isfinite(output_dt) and output_dt > 0):
            raise ConfigError(f"output_dt must be a positive number of seconds, got {output_dt}")
        self.output_dt = float(output_dt)
        if dt is None:
            # A step finer than the output would leave output rows between steps.
            dt = min(self.scheme.default_dt, self.output_dt)
        self.scheme.check_dt(dt)
        self.dt = float(dt)
        self._check_step()
        self.rtol = float(rtol)
        self.max_iter = int(max_iter)

    def _check_step(self) -> None:
        limit = self.step_limit
        if self.dt > limit.dt_s:
            raise ConfigError(
                f"time step dt = {self.dt:g} s is beyond the accuracy limit of the "
                f"{self.scheme_name} scheme on this string, dt <= {limit.dt_s:.4g} s: "
                f"{limit.rule}, and mode {limit.mode} ({limit.frequency_hz:.4g} Hz) has a "
                f"period of {1.0 / limit.frequency_hz:.4g} s. Choose a smaller step (--dt; the "
                f"scheme's default is {self.scheme.default_dt:g} s) or retain fewer modes"
            )
        # Relative slack: an output interval equal to the step, written in another unit.
        if self.dt > self.output_dt * (1 + 1e-9):
            raise ConfigError(
                f"time step dt = {self.dt:g} s is above the output interval "
                f"{self.output_dt:g} s, so output rows would fall between steps: choose "
                f"--dt <= {self.output_dt:g} s (the {self.scheme_name} scheme's default is "
                f"{self.scheme.default_dt:g} s)"
            )

    # ------------------------------------------------------------------ building blocks
    @cached_property
    def step_limit(self) -> StepLimit:
        """The largest time step the scheme allows on this string."""
        return self.scheme.step_limit(self.string.reduced)

    @cached_property
    def kernels(self) -> Kernels:
        return self.scheme.kernels(self.law, self.string.modes)

    @cached_property
    def constants(self) -> np.ndarray:
        return self.scheme.constants(self.string.reduced, self.dt)

    @cached_property
    def compiled(self) -> CompiledKernels:
        """The compiled library of the scheme's kernels and the driver (built or cached)."""
        return compile_kernels(self.kernels)

    def with_string(self, string: StringDescription) -> Simulator:
        """A simulator for another string of the same structure (same number of modes).

        The compiled kernels are shared: the string's modal data are run-time constants, so a
        change of damping, geometry or mesh never triggers a rebuild.
        """
        if string.modes != self.string.modes:
            raise ConfigError(
                f"with_string keeps the kernels of {self.string.modes} modes; the new string "
                f"has {string.modes}: build a new Simulator instead"
            )
        other = Simulator(string, self.law, scheme=self.scheme_name, dt=self.dt,
                          output_dt=self.output_dt, rtol=self.rtol, max_iter=self.max_iter)
        if other.scheme.n_state(string.modes) != self.scheme.n_state(self.string.modes):
            raise ConfigError(
                "with_string keeps the kernels of this string's top drive "
                f"({self.string.top_drive.name}); the new string's "
                f"({string.top_drive.name}) has another number of states: build a new "
                "Simulator instead"
            )
        # Built here once and handed on: left to each copy, every copy (a cycle fit makes one
        # per simulation) generated the kernels' C source again only to find the same loaded
        # library by its hash (measured: about 16 ms a simulation). Same library either way.
        self.compiled  # noqa: B018 - computes and caches the cached_property
        for name in ("kernels", "compiled"):
            other.__dict__[name] = self.__dict__[name]
        return other

    @property
    def input_names(self) -> list[str]:
        return list(BASE_INPUTS[1:]) + self.law.channels

    # ------------------------------------------------------------------ running
    def run(
        self,
        omega: float,
        duration: float,
        params: Mapping[str, float] | None = None,
        *,
        eta: np.ndarray | None = None,
        top_speed: np.ndarray | None = None,
        channels: Mapping[str, np.ndarray | float] | None = None,
        input_dt: float = 0.02,
        state: np.ndarray | None = None,
        record_top: bool = True,
        output_from: float = 0.0,
        start: str | Start = DEFAULT_START,
    ) -> SimulationResult:
        """Simulate ``duration`` seconds from the named ``start`` or from ``state``.

        Parameters
        ----------
        omega
            Top-drive speed [rad/s]; used as the constant top speed when ``top_speed`` is None.
        duration
            Simulated time [s].
        params
            Law parameter values (defaults: the paper's); see ``law.parameters``.
        eta
            Fluctuation eta(t) sampled every ``input_dt`` from t = 0; None for the
            deterministic law.
        top_speed
            Measured top speed [rad/s] sampled every ``input_dt``; drives the string instead of
            the constant ``omega``.
        channels
            Values of the channels the law's effects need (``law.channels``), constants or
            arrays sampled every ``input_dt``.
        state
            Initial state vector; default the state of ``start``.
        record_top
            False leaves the top's columns (speed, torque, motor torque) NaN and saves their
            computation (Monte Carlo work keeps only the bit's response).
        output_from
            Keep the output rows from the last grid time before this one [s] (the grid stays
            ``j output_dt``): a steady state needs no record of the transient, and the rows
            before it are not stored.
        start
            Named initial state (:data:`drillid.simulate.start.STARTS`: ``rest``, the
            default, ``spin-up``, ``steady``, ``kicked``); ignored when ``state`` is given.

        Raises
        ------
        IntegratorBlowUpError
            When the bit speed leaves the plausible range or the law gives a non-finite
            torque; the message names the step.
        SimulationError
            When the implicit torque equation does not converge in some step.
        ConfigError
            For bad settings: an unknown ``start``, ``steady`` or ``kicked`` with a top drive,
            ``spin-up`` together with ``top_speed``.
        """
        if not (math.isfinite(omega) and omega > 0):
            raise ConfigError(f"top speed omega must be a positive number of rad/s, got {omega}")
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be a positive number of seconds, got {duration}")
        if not (math.isfinite(output_from) and 0.0 <= output_from < duration):
            raise ConfigError(f"output_from must lie in [0, duration = {duration:g}) s, got "
                              f"{output_from}")
        p = self.law.vector(params)
        initial = get_start(start)
        ramped = state is None and initial.ramp_s > 0
        if ramped:
            if top_speed is not None:
                raise ConfigError(f"the {initial.name} start sets the top speed itself: give "
                                  "top_speed or the start, not both")
            top_speed = initial.top_speed(omega, duration, input_dt)
        inputs, in_dt = input_table(self.law, omega, duration, eta, top_speed, channels,
                                    input_dt)
        x0 = np.zeros(self.kernels.n_state)
        if state is None:
            x0[:] = initial.state(self, omega, params, inputs)
        else:
            state = np.asarray(state, dtype=float)
            if state.shape != x0.shape:
                raise ConfigError(f"state must have shape {x0.shape}, got {state.shape}")
            x0[:] = state
        # The grid row before output_from, so the record covers it whatever the rounding.
        first_row = max(int(math.floor(output_from / self.output_dt + 1e-9)) - 1, 0)
        plan = StepPlan(
            state=x0,
            steps=int(math.ceil(duration / self.dt - 1e-9)),
            output_rows=int(math.floor(duration / self.output_dt + 1e-9)) + 1 - first_row,
            output_t0=first_row * self.output_dt,
            inputs=inputs, input_dt=in_dt, params=p, constants=self.constants, dt=self.dt,
            output_dt=self.output_dt, rtol=self.rtol, max_iter=self.max_iter,
            # Far beyond any physical bit speed (50 times the top speed), so only a numerical
            # explosion reaches it.
            speed_limit=50.0 * float(np.max(np.abs(inputs[:, 1]))) + 100.0,
            record_top=bool(record_top),
            angle_slot=angle_slot(self.law),
        )
        started = time.perf_counter()
        out, raw, status = self._integrate(plan)
        wall = time.perf_counter() - started
        if first_row:
            # The grid's own times (the loop's out_t0 + j dt differs from them in the last
            # bit), so a window selects the same rows as in a record from t = 0.
            out[:, 0] = (first_row + np.arange(out.shape[0])) * self.output_dt
        stats = self._stats(raw, plan.steps)
        self._raise_for_status(status, stats, plan)
        # The nominal speed is the set speed's mean (column 5 is the top's own speed, which
        # a drive lets deviate from it; without the top's columns, the input rows' mean).
        mean_omega = (float(omega) if ramped else
                      float(np.mean(out[:, 5])) if top_speed is not None and
                      self.driven is None and record_top else
                      float(np.mean(inputs[:, 1])) if top_speed is not None else float(omega))
        return SimulationResult(
            data=out, omega=mean_omega, scheme=self.scheme_name, dt_s=self.dt, wall_s=wall,
            backend="compiled", stats=stats, start=initial.name if state is None else None,
        )

    def _integrate(self, plan: StepPlan) -> LoopOutput:
        return run_driver(self.compiled, plan)

    @staticmethod
    def _stats(raw: np.ndarray, n_steps: int) -> dict[str, float]:
        return {
            "residual_evaluations": float(raw[0]),
            "evaluations_per_step": float(raw[0]) / max(n_steps, 1),
            "max_evaluations_in_step": float(raw[1]),
            "max_failed_residual": float(raw[2]),
            "failed_steps": float(raw[3]),
            "blowup_step": float(raw[4]),
            "steps": float(n_steps),
        }

    def _raise_for_status(self, status: int, stats: dict[str, float], plan: StepPlan) -> None:
        """Turn the driver's status into drillid's exception, naming the step and the fix."""
        if status == STATUS_OK:
            return
        step = int(stats["blowup_step"])
        initial = ", the initial state" if step == 0 else ""
        where = f"t = {step * self.dt:.4g} s (step {step}{initial})"
        if status == STATUS_BLOWUP:
            raise IntegratorBlowUpError(
                f"the {self.scheme_name} scheme blew up at {where} with dt = {self.dt:g} s: the "
                f"bit speed left +/-{plan.speed_limit:g} rad/s or the speed or torque became "
                "non-finite. Check the law parameters and the inputs, or try a smaller step "
                f"(the {self.scheme_name} scheme's default is dt = {self.scheme.default_dt:g} s)"
            )
        if status == STATUS_NONFINITE_LAW:
            raise IntegratorBlowUpError(
                f"the bit-rock law ({self.law.label}) gave a non-finite torque at {where} with "
                f"dt = {self.dt:g} s: it has no finite value at the bit speed, acceleration and "
                "inputs reached there; check the law parameters and the input channels"
            )
        if status == STATUS_NO_CONVERGENCE:
            raise SimulationError(
                f"the implicit bit-torque equation did not converge in {int(stats['failed_steps'])}"
                f" step(s) (largest residual {stats['max_failed_residual']:.3g} N m) within "
                f"max_iter = {self.max_iter}; raise max_iter or check the law parameters"
            )
        raise SimulationError(f"simulation failed: {STATUS_MESSAGES.get(status, status)}")


def simulate(
    string: StringDescription,
    omega: float,
    duration: float,
    law: BitRockLaw | None = None,
    params: Mapping[str, float] | None = None,
    scheme: str = DEFAULT_SCHEME,
    dt: float | None = None,
    **run_options,
) -> SimulationResult:
    """One-call form of :class:`Simulator` (``Simulator(...).run(...)``)."""
    simulator = Simulator(string, law, scheme=scheme, dt=dt)
    return simulator.run(omega, duration, params, **run_options)
