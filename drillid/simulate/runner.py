"""Run the reduced drill-string model: compiled driver, or CasADi's virtual machine.

>>> from drillid.model.string import StringDescription
>>> from drillid.model.law import BitRockLaw
>>> string = StringDescription.from_toml("calibration/field_string.toml")
>>> simulator = Simulator(string, BitRockLaw.named("paper"))
>>> result = simulator.run(omega=12.6, duration=200.0)      # doctest: +SKIP
>>> result.metrics().gamma                                  # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import pandas as pd

from drillid.errors import CompileError, ConfigError, IntegratorBlowUpError, SimulationError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate import metrics as response_metrics
from drillid.simulate.compiler import CompiledKernels, compile_kernels
from drillid.simulate.schemes import BASE_INPUTS, DEFAULT_SCHEME, Kernels, Scheme, get_scheme

logger = logging.getLogger(__name__)

OUTPUT_COLUMNS = (
    "time_s", "bit_speed_rad_s", "bit_acceleration_rad_s2", "torque_on_bit_Nm", "eta",
    "top_speed_rad_s",
)
STATUS_MESSAGES = {
    1: "blow-up",
    2: "torque iteration did not converge",
    3: "out of memory",
    4: "kernel evaluation failed",
}


@dataclass
class SimulationResult:
    """Output of one run on a uniform output grid.

    Attributes
    ----------
    data
        Array of shape (n_out, 6), columns :data:`OUTPUT_COLUMNS`; the torque on bit includes
        the fluctuation ``(1 + eta)`` and is the resisting torque (positive forwards).
    omega
        Nominal top speed [rad/s] (the mean of the top speed when it is a time series).
    scheme, dt_s, wall_s, backend
        How the run was made and how long it took.
    stats
        Residual evaluations (total, largest per step), non-converged steps.
    """

    data: np.ndarray
    omega: float
    scheme: str
    dt_s: float
    wall_s: float
    backend: str
    stats: dict[str, float] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, OUTPUT_COLUMNS.index(name)]

    @property
    def time(self) -> np.ndarray:
        return self.column("time_s")

    @property
    def bit_speed(self) -> np.ndarray:
        return self.column("bit_speed_rad_s")

    @property
    def bit_acceleration(self) -> np.ndarray:
        return self.column("bit_acceleration_rad_s2")

    @property
    def torque_on_bit(self) -> np.ndarray:
        return self.column("torque_on_bit_Nm")

    @property
    def eta(self) -> np.ndarray:
        return self.column("eta")

    @property
    def top_speed(self) -> np.ndarray:
        return self.column("top_speed_rad_s")

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.data, columns=list(OUTPUT_COLUMNS))

    def metrics(self, **options) -> response_metrics.ResponseMetrics:
        """Steady-state response metrics (see :func:`drillid.simulate.metrics.analyse`)."""
        return response_metrics.analyse(self.time, self.bit_speed, self.omega, **options)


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
        Time step [s]; default the scheme's.
    output_dt
        Spacing of the output grid [s] (default 0.02 s, 50 Hz like downhole data).
    backend
        ``"compiled"`` (generated C), ``"casadi"`` (CasADi's virtual machine, no compiler needed,
        much slower) or ``"auto"`` (compiled, falling back to casadi with a warning).
    rtol
        Tolerance of the implicit torque equation: ``|R| <= rtol (1 + |T|)`` N m.
    max_iter
        Largest number of residual evaluations per step.
    """

    def __init__(
        self,
        string: StringDescription,
        law: BitRockLaw | None = None,
        scheme: str = DEFAULT_SCHEME,
        dt: float | None = None,
        output_dt: float = 0.02,
        backend: Literal["auto", "compiled", "casadi"] = "auto",
        rtol: float = 1e-10,
        max_iter: int = 80,
    ) -> None:
        self.string = string
        self.law = law if law is not None else BitRockLaw.named("paper")
        self.scheme_name = scheme
        self.scheme: Scheme = get_scheme(scheme)
        self.dt = float(dt if dt is not None else self.scheme.default_dt)
        self.scheme.check_dt(self.dt)
        if not (math.isfinite(output_dt) and output_dt > 0):
            raise ConfigError(f"output_dt must be a positive number of seconds, got {output_dt}")
        self.output_dt = float(output_dt)
        if backend not in ("auto", "compiled", "casadi"):
            raise ConfigError(f"backend must be 'auto', 'compiled' or 'casadi', got {backend!r}")
        self.requested_backend = backend
        self.rtol = float(rtol)
        self.max_iter = int(max_iter)

    # ------------------------------------------------------------------ building blocks
    @cached_property
    def kernels(self) -> Kernels:
        return self.scheme.kernels(self.law, self.string.modes)

    @cached_property
    def constants(self) -> np.ndarray:
        return self.scheme.constants(self.string.reduced, self.dt)

    @cached_property
    def compiled(self) -> CompiledKernels | None:
        if self.requested_backend == "casadi":
            return None
        try:
            return compile_kernels(self.kernels)
        except CompileError as error:
            if self.requested_backend == "compiled":
                raise
            message = f"{error}; falling back to the pure-CasADi path (much slower)"
            warnings.warn(message, RuntimeWarning, stacklevel=3)
            logger.warning(message)
            return None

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
                          output_dt=self.output_dt, backend=self.requested_backend,
                          rtol=self.rtol, max_iter=self.max_iter)
        for name in ("kernels", "compiled"):
            if name in self.__dict__:
                other.__dict__[name] = self.__dict__[name]
        return other

    @property
    def backend(self) -> str:
        return "compiled" if self.compiled is not None else "casadi"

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
    ) -> SimulationResult:
        """Simulate ``duration`` seconds from a string at rest (Eq. 10) or from ``state``.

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
            Initial modal state; default the string at rest with the top drive starting.
        """
        if not (math.isfinite(omega) and omega > 0):
            raise ConfigError(f"top speed omega must be a positive number of rad/s, got {omega}")
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be a positive number of seconds, got {duration}")
        p = self.law.vector(params)
        inputs, in_dt = self._input_table(omega, duration, eta, top_speed, channels, input_dt)
        omega0 = float(inputs[0, 1])
        x0 = np.zeros(self.kernels.n_state)
        model = self.string.reduced
        if state is None:
            x0[: 2 * model.modes] = model.initial_state(omega0)
        else:
            state = np.asarray(state, dtype=float)
            if state.shape != x0.shape:
                raise ConfigError(f"state must have shape {x0.shape}, got {state.shape}")
            x0[:] = state
        n_steps = int(math.ceil(duration / self.dt - 1e-9))
        n_out = int(math.floor(duration / self.output_dt + 1e-9)) + 1
        speed_limit = 50.0 * float(np.max(np.abs(inputs[:, 1]))) + 100.0
        started = time.perf_counter()
        if self.compiled is not None:
            out, stats, status = self._run_compiled(x0, n_steps, n_out, inputs, in_dt, p,
                                                    speed_limit)
        else:
            out, stats, status = self._run_casadi(x0, n_steps, n_out, inputs, in_dt, p,
                                                  speed_limit)
        wall = time.perf_counter() - started
        if status == 1:
            step = int(stats["blowup_step"])
            raise IntegratorBlowUpError(
                f"the {self.scheme_name} scheme blew up at t = {step * self.dt:.4g} s "
                f"(step {step}) with dt = {self.dt:g} s: the bit speed left +/-{speed_limit:g} "
                f"rad/s or became non-finite. Use a smaller time step (the {self.scheme_name} "
                f"scheme's default is dt = {self.scheme.default_dt:g} s) or check the parameters"
            )
        if status == 2:
            raise SimulationError(
                f"the implicit bit-torque equation did not converge in {int(stats['failed_steps'])}"
                f" step(s) (largest residual {stats['max_failed_residual']:.3g} N m) within "
                f"max_iter = {self.max_iter}; raise max_iter or check the law parameters"
            )
        if status != 0:
            raise SimulationError(f"simulation failed: {STATUS_MESSAGES.get(status, status)}")
        mean_omega = float(np.mean(out[:, 5])) if top_speed is not None else float(omega)
        return SimulationResult(
            data=out, omega=mean_omega, scheme=self.scheme_name, dt_s=self.dt, wall_s=wall,
            backend=self.backend, stats=stats,
        )

    def _input_table(self, omega, duration, eta, top_speed, channels, input_dt):
        """Rows of [eta, omega, omega_dot, channels...] on a uniform grid from t = 0."""
        channels = dict(channels or {})
        unknown = sorted(set(channels) - set(self.law.channels))
        if unknown:
            raise ConfigError(
                f"channel(s) {', '.join(unknown)} are not used by the law "
                f"(it uses: {', '.join(self.law.channels) or 'none'})"
            )
        missing = [c for c in self.law.channels if c not in channels]
        if missing:
            raise ConfigError(
                f"the law's effects need the channel(s) {', '.join(missing)}: pass them as "
                "channels={name: value or series}"
            )
        series = {"eta": eta, "top_speed": top_speed, **channels}
        lengths = {n: np.asarray(v).size for n, v in series.items()
                   if v is not None and np.ndim(v) > 0}
        if lengths:
            if len(set(lengths.values())) > 1:
                raise ConfigError(f"input series have different lengths: {lengths}")
            n_rows = next(iter(lengths.values()))
            if not (math.isfinite(input_dt) and input_dt > 0):
                raise ConfigError(f"input_dt must be positive, got {input_dt}")
            if (n_rows - 1) * input_dt < duration - 1e-9:
                raise ConfigError(
                    f"input series cover {(n_rows - 1) * input_dt:g} s but the run lasts "
                    f"{duration:g} s; supply at least {math.ceil(duration / input_dt) + 1} samples"
                )
        else:
            n_rows, input_dt = 1, 1.0
        table = np.zeros((n_rows, 3 + len(self.law.channels)))
        table[:, 0] = 0.0 if eta is None else np.asarray(eta, dtype=float)
        if top_speed is None:
            table[:, 1] = omega
        else:
            speed = np.asarray(top_speed, dtype=float)
            table[:, 1] = speed
            table[:, 2] = np.gradient(speed, input_dt) if n_rows > 1 else 0.0
        for k, name in enumerate(self.law.channels):
            table[:, 3 + k] = np.asarray(channels[name], dtype=float)
        if not np.all(np.isfinite(table)):
            raise ConfigError("input series contain NaN or inf; clean or mask them first")
        if eta is not None and np.min(table[:, 0]) <= -1.0:
            raise ConfigError("eta must stay above -1 (the fluctuation would reverse the torque)")
        return np.ascontiguousarray(table), float(input_dt)

    def _run_compiled(self, x0, n_steps, n_out, inputs, in_dt, p, speed_limit):
        compiled = self.compiled
        assert compiled is not None
        x = np.ascontiguousarray(x0.copy())
        out = np.zeros((n_out, len(OUTPUT_COLUMNS)))
        stats = np.zeros(6)
        status = compiled.run(
            n_steps, self.dt, 0.0, x, 0.0, inputs.shape[0], 0.0, in_dt, inputs.shape[1],
            inputs, np.ascontiguousarray(p), np.ascontiguousarray(self.constants), self.rtol,
            self.max_iter, speed_limit, n_out, 0.0, self.output_dt, out, stats,
        )
        return out, self._stats(stats, n_steps), status

    def _stats(self, raw: np.ndarray, n_steps: int) -> dict[str, float]:
        return {
            "residual_evaluations": float(raw[0]),
            "evaluations_per_step": float(raw[0]) / max(n_steps, 1),
            "max_evaluations_in_step": float(raw[1]),
            "max_failed_residual": float(raw[2]),
            "failed_steps": float(raw[3]),
            "blowup_step": float(raw[4]),
            "steps": float(n_steps),
        }

    def _run_casadi(self, x0, n_steps, n_out, inputs, in_dt, p, speed_limit):
        """The same algorithm as ``driver.c``, step by step through CasADi function calls."""
        kernels = self.kernels
        c = self.constants
        c_start = c.copy()
        c_start[Scheme.C_W], c_start[Scheme.C_A] = 0.0, c[Scheme.C_A0]
        times = np.arange(inputs.shape[0]) * in_dt

        def z_at(t: float) -> np.ndarray:
            if inputs.shape[0] == 1:
                return np.concatenate([[t], inputs[0]])
            return np.concatenate([[t], [np.interp(t, times, inputs[:, k])
                                         for k in range(inputs.shape[1])]])

        def solve(torque, w_star, a_star, z, consts):
            lo, hi = -math.inf, math.inf
            evaluations, converged = 0, False
            r = 0.0
            step = step_before = math.inf
            while evaluations < self.max_iter:
                r, slope, w, a, tob = (float(v) for v in kernels.residual(
                    torque, w_star, a_star, z, p, consts))
                evaluations += 1
                if math.isfinite(r) and abs(r) <= self.rtol * (1 + abs(torque)):
                    converged = True
                    break
                if math.isfinite(r):
                    if r > 0:
                        hi = torque
                    else:
                        lo = torque
                new = torque - r / slope if (math.isfinite(r) and slope > 0) else math.nan
                step_before = step
                if not (lo < new < hi) or abs(new - torque) > 0.5 * abs(step_before):
                    if math.isfinite(lo) and math.isfinite(hi):
                        new = 0.5 * (lo + hi)
                    elif math.isfinite(r):
                        new = torque - r
                    else:
                        break
                step = new - torque
                if new == torque:
                    converged = True
                    break
                torque = new
            return torque, r, w, a, tob, evaluations, converged

        raw = np.zeros(6)
        raw[4] = -1
        x = x0.copy()
        z_prev = z_at(0.0)
        w_star, a_star = (float(v) for v in kernels.start(x, z_prev, c_start))
        torque, _, w, a, tob, _, _ = solve(0.0, w_star, a_star, z_prev, c_start)
        out = np.zeros((n_out, len(OUTPUT_COLUMNS)))
        previous = np.array([0.0, w, a, tob, z_prev[1], z_prev[2]])
        out[0] = previous
        j = 1
        status = 0
        for n in range(1, n_steps + 1):
            t = n * self.dt
            z_next = z_at(t)
            xhat, w_star, a_star = kernels.predict(x, torque, z_prev, z_next, c)
            torque, r, w, a, tob, evaluations, converged = solve(
                torque, float(w_star), float(a_star), z_next, c)
            raw[0] += evaluations
            raw[1] = max(raw[1], evaluations)
            if not converged:
                raw[3] += 1
                raw[2] = max(raw[2], abs(r))
            x = np.asarray(kernels.update(xhat, torque, z_next, c)).ravel()
            if not math.isfinite(w) or abs(w) > speed_limit or not math.isfinite(torque):
                status, raw[4] = 1, n
                break
            row = np.array([t, w, a, tob, z_next[1], z_next[2]])
            while j < n_out and j * self.output_dt <= t + 1e-9 * self.dt:
                fraction = (j * self.output_dt - previous[0]) / self.dt
                out[j] = previous + fraction * (row - previous)
                out[j, 0] = j * self.output_dt
                j += 1
            previous = row
            z_prev = z_next
        raw[5] = torque
        if status == 0 and raw[3] > 0:
            status = 2
        return out, self._stats(raw, n_steps), status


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
