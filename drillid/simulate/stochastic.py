"""Stochastic simulation: the string driven by the fluctuating bit-rock law of Eq. (13).

The torque on bit is the deterministic law times ``1 + eta(t)``, with ``eta`` a centred
stationary Gaussian process of PSD ``S`` (Eq. 15). One realization is fixed by its seed: the
seed feeds :class:`drillid.model.gaussian.GaussianProcess`, whose record (sampled every
``input_dt``) is passed to the compiled integrator, which interpolates it linearly.

>>> from drillid.model.params_io import ModelParameters
>>> from drillid.model.string import StringDescription
>>> model = ModelParameters.paper()
>>> string = StringDescription.from_toml("calibration/field_string.toml")
>>> stochastic = StochasticSimulator(string, model.law, model.values, model.psd)
>>> outcome = stochastic.realization(12.6, 2000.0, seed=0)        # doctest: +SKIP
>>> outcome.gamma                                                 # doctest: +SKIP

Steady-state window
-------------------
Metrics are computed from ``steady_from`` (default: the second half of the run, t >= 1000 s
for the paper's 2000-s runs, the same default as :func:`drillid.simulate.metrics.analyse`).

Failures
--------
A realization whose integration fails (blow-up, non-converged torque equation) is not an
exception for Monte Carlo work: :meth:`StochasticSimulator.realization` returns an outcome with
``status`` ``"blow-up"`` or ``"failed"`` and the reason, so sweeps record it instead of dropping
it. :meth:`StochasticSimulator.run` raises as :class:`~drillid.simulate.runner.Simulator` does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm.auto import tqdm

from drillid.errors import ConfigError, IntegratorBlowUpError, SimulationError
from drillid.model.gaussian import DEFAULT_DT, GaussianProcess, SeedLike, realization_seed
from drillid.model.law import BitRockLaw
from drillid.model.psd import PSDModel
from drillid.model.string import StringDescription
from drillid.simulate.metrics import STICK_THRESHOLD_RAD_S, ResponseMetrics
from drillid.simulate.result import SimulationResult
from drillid.simulate.runner import Simulator
from drillid.simulate.start import DEFAULT_START, Bistability, bistability, get_start

logger = logging.getLogger(__name__)

__all__ = [
    "STATUS_BLOWUP",
    "STATUS_FAILED",
    "STATUS_OK",
    "RealizationOutcome",
    "StickSlipStatistics",
    "StochasticSimulator",
    "stick_slip_statistics",
]

STATUS_OK = "ok"
STATUS_BLOWUP = "blow-up"
STATUS_FAILED = "failed"

#: Largest residual evaluations per step used for Monte Carlo work: a wide margin over the 12-15
#: evaluations the hardest step of a 2000-s run needs with the safeguarded Newton of the driver
#: (the runner's default, 80, is already far above it). A run that still fails is stored with its
#: reason, never dropped.
MONTE_CARLO_MAX_ITER = 200


@dataclass
class RealizationOutcome:
    """Steady-state summary of one realization (what a sweep stores per (Omega, sample)).

    ``status`` is ``"ok"``, ``"blow-up"`` or ``"failed"``; for a failure ``reason`` holds the
    integrator's message and every metric is NaN (counts are 0).
    """

    omega: float
    status: str = STATUS_OK
    reason: str = ""
    gamma: float = math.nan
    speed_min: float = math.nan
    speed_max: float = math.nan
    n_cycles: int = 0
    n_stick: int = 0
    stick_mean_s: float = math.nan
    stick_max_s: float = math.nan
    slip_mean_s: float = math.nan
    period_s: float = math.nan
    eta_std: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_metrics(cls, metrics: ResponseMetrics, eta_std: float) -> RealizationOutcome:
        sticks = np.asarray(metrics.stick_durations_s, dtype=float)
        slips = np.asarray(metrics.slip_durations_s, dtype=float)
        return cls(
            omega=metrics.omega,
            gamma=metrics.gamma,
            speed_min=metrics.speed_min,
            speed_max=metrics.speed_max,
            n_cycles=metrics.n_cycles,
            n_stick=int(sticks.size),
            # No stick phase gives NaN, never an invented zero-length stick.
            stick_mean_s=float(sticks.mean()) if sticks.size else math.nan,
            stick_max_s=float(sticks.max()) if sticks.size else math.nan,
            slip_mean_s=float(slips.mean()) if slips.size else math.nan,
            period_s=float(metrics.period_s) if metrics.period_s is not None else math.nan,
            eta_std=float(eta_std),
        )


class StochasticSimulator:
    """One :class:`Simulator` plus an eta generator: realizations of the stochastic response.

    Parameters
    ----------
    string
        The drill string.
    law
        The deterministic bit-rock law (multiplied by ``1 + eta``).
    values
        Law parameter values (missing names take the law's defaults).
    psd
        PSD model of eta; None makes every realization deterministic (eta = 0).
    scheme, dt, output_dt, max_iter
        Passed to :class:`Simulator` (``max_iter`` defaults to :data:`MONTE_CARLO_MAX_ITER`).
    input_dt
        Sampling step of eta [s] (default 0.02 s, like the paper's field data).
    steady_from
        Start of the steady-state window [s]; None means the second half of each run.
    stick_threshold
        Bit speed below which the bit counts as stuck [rad/s].
    simulator
        An existing :class:`Simulator` to reuse (its string and law win over the arguments).
    start
        Initial state of every run (:data:`drillid.simulate.start.STARTS`; default ``rest``).
    """

    def __init__(
        self,
        string: StringDescription,
        law: BitRockLaw,
        values: Mapping[str, float] | None = None,
        psd: PSDModel | None = None,
        *,
        scheme: str = "exponential",
        dt: float | None = None,
        output_dt: float = 0.02,
        max_iter: int = MONTE_CARLO_MAX_ITER,
        input_dt: float = DEFAULT_DT,
        steady_from: float | None = None,
        stick_threshold: float = STICK_THRESHOLD_RAD_S,
        simulator: Simulator | None = None,
        start: str = DEFAULT_START,
    ) -> None:
        if psd is not None and not isinstance(psd, PSDModel):
            raise ConfigError(f"psd must be a drillid PSDModel or None, got {type(psd).__name__}")
        if not (math.isfinite(input_dt) and input_dt > 0):
            raise ConfigError(f"input_dt must be a positive number of seconds, got {input_dt}")
        if not (math.isfinite(stick_threshold) and stick_threshold > 0):
            raise ConfigError(f"stick_threshold must be positive [rad/s], got {stick_threshold}")
        self.simulator = simulator or Simulator(
            string, law, scheme=scheme, dt=dt, output_dt=output_dt, max_iter=max_iter
        )
        self.law = self.simulator.law
        self.values = self.law.parameters.resolve(values)
        self.psd = psd
        self.input_dt = float(input_dt)
        self.steady_from = steady_from
        self.stick_threshold = float(stick_threshold)
        self.start = get_start(start).name
        self._processes: dict[float, GaussianProcess] = {}

    # ------------------------------------------------------------------ eta
    def process(self, duration: float) -> GaussianProcess:
        """The eta generator for runs of ``duration`` seconds (cached: its set-up costs an FFT
        plan and the PSD on the grid)."""
        if self.psd is None:
            raise ConfigError("this simulator has no PSD: pass psd=... to draw eta")
        key = float(duration)
        if key not in self._processes:
            self._processes[key] = GaussianProcess(self.psd, dt=self.input_dt, duration=key)
        return self._processes[key]

    def eta(self, duration: float, seed: SeedLike) -> np.ndarray:
        """The realization of eta for ``seed``, sampled every ``input_dt`` over ``duration``."""
        return self.process(duration).sample(seed)

    # ------------------------------------------------------------------ runs
    def run(self, omega: float, duration: float, seed: SeedLike | None, *,
            record_top: bool = True, start: str | None = None) -> SimulationResult:
        """Simulate one realization (``seed=None``: the deterministic law, eta = 0).

        ``record_top=False`` leaves the top's columns NaN (see :meth:`Simulator.run`);
        ``start`` overrides this simulator's initial state.
        Raises :class:`IntegratorBlowUpError` or :class:`SimulationError` like the runner.
        """
        eta = None if seed is None or self.psd is None else self.eta(duration, seed)
        return self.simulator.run(omega, duration, self.values, eta=eta, input_dt=self.input_dt,
                                  record_top=record_top, start=start or self.start)

    def metrics(self, result: SimulationResult, window_start: float | None = None
                ) -> ResponseMetrics:
        """Steady-state metrics of a run with this simulator's window and stick threshold
        (``window_start`` [s] overrides the window's start)."""
        start = self.steady_from if window_start is None else window_start
        return result.metrics(steady_from=start, stick_threshold=self.stick_threshold)

    def bistability(self, omega: float, duration: float, threshold: float = 0.5
                    ) -> Bistability:
        """Whether the deterministic model at ``omega`` ends in different regimes from rest
        and from steady rotation with a kick (:func:`drillid.simulate.start.bistability`)."""
        return bistability(
            lambda name: self.realization(omega, duration, None, start=name).gamma,
            omega, threshold)

    def window_start(self, duration: float) -> float:
        """Start of the steady-state window of a run of ``duration`` seconds [s]."""
        return 0.5 * float(duration) if self.steady_from is None else float(self.steady_from)

    def realization(self, omega: float, duration: float, seed: SeedLike | None,
                    start: str | None = None) -> RealizationOutcome:
        """Summary of one realization; integration failures are returned, not raised.

        ``start`` overrides this simulator's initial state (:attr:`start`).
        """
        eta = None if seed is None or self.psd is None else self.eta(duration, seed)
        initial = start
        start = self.window_start(duration)
        try:
            # Only the bit's response in the steady-state window is summarised: the top's
            # columns are not computed and the transient's rows not stored (half the output
            # of a 2000-s run, less memory traffic per worker).
            result = self.simulator.run(omega, duration, self.values, eta=eta,
                                        input_dt=self.input_dt, record_top=False,
                                        output_from=start if 0 < start < duration else 0.0,
                                        start=initial or self.start)
        except IntegratorBlowUpError as error:
            logger.warning("realization at Omega = %g rad/s blew up: %s", omega, error)
            return RealizationOutcome(omega=float(omega), status=STATUS_BLOWUP, reason=str(error))
        except SimulationError as error:
            logger.warning("realization at Omega = %g rad/s failed: %s", omega, error)
            return RealizationOutcome(omega=float(omega), status=STATUS_FAILED, reason=str(error))
        eta_std = float(np.std(eta)) if eta is not None else 0.0
        return RealizationOutcome.from_metrics(self.metrics(result, start), eta_std)


@dataclass
class StickSlipStatistics:
    """Stick and slip durations collected over many cycles of the stochastic response.

    Attributes
    ----------
    omega
        Top speed [rad/s].
    stick_durations_s, slip_durations_s
        Every complete stick and slip phase found in the steady-state windows.
    n_cycles
        Stick-to-stick cycles found (0 when the bit never sticks).
    n_realizations, n_failed
        Realizations simulated, and how many of them failed (their reasons in ``failures``).
    duration_s, window_s
        Length of each run and of the steady-state window used in it.
    deterministic_stick_s, deterministic_slip_s
        Stick and slip durations of the deterministic periodic regime (empty when the
        deterministic bit does not stick or no periodic regime is found).
    deterministic_regime
        Its number of cycles (None if aperiodic, 0 when the bit does not oscillate).
    deterministic_gamma
        Severity of the deterministic run.
    """

    omega: float
    stick_durations_s: np.ndarray
    slip_durations_s: np.ndarray
    n_cycles: int
    n_realizations: int
    n_failed: int
    duration_s: float
    window_s: float
    deterministic_stick_s: list[float] = field(default_factory=list)
    deterministic_slip_s: list[float] = field(default_factory=list)
    deterministic_regime: int | None = None
    deterministic_gamma: float = math.nan
    failures: list[str] = field(default_factory=list)

    @property
    def sticks(self) -> bool:
        """Whether any stick phase was observed."""
        return bool(self.stick_durations_s.size)

    def summary(self) -> dict:
        """JSON-ready summary (means, quantiles, counts, deterministic values)."""

        def describe(values: np.ndarray) -> dict:
            if not values.size:
                return {"n": 0, "mean": None, "std": None, "q05": None, "q95": None}
            return {
                "n": int(values.size),
                "mean": float(values.mean()),
                "std": float(values.std(ddof=1)) if values.size > 1 else 0.0,
                "q05": float(np.quantile(values, 0.05)),
                "q95": float(np.quantile(values, 0.95)),
            }

        return {
            "omega": self.omega,
            "n_cycles": self.n_cycles,
            "n_realizations": self.n_realizations,
            "n_failed": self.n_failed,
            "duration_s": self.duration_s,
            "window_s": self.window_s,
            "stick": describe(self.stick_durations_s),
            "slip": describe(self.slip_durations_s),
            "deterministic_regime": self.deterministic_regime,
            "deterministic_gamma": self.deterministic_gamma,
            "deterministic_stick_s": self.deterministic_stick_s,
            "deterministic_slip_s": self.deterministic_slip_s,
            "sticks": self.sticks,
            "failures": self.failures,
        }


def stick_slip_statistics(
    stochastic: StochasticSimulator,
    omega: float,
    *,
    min_cycles: int = 750,
    duration: float = 2000.0,
    root_seed: int = 0,
    max_realizations: int = 50,
    progress: bool = False,
) -> StickSlipStatistics:
    """Collect stick and slip durations over at least ``min_cycles`` cycles (the paper: 750).

    Realizations ``realization_seed(root_seed, 0, k)``, k = 0, 1, ..., are simulated for
    ``duration`` seconds each and their steady-state windows analysed until ``min_cycles``
    stick-to-stick cycles are collected or ``max_realizations`` runs are done. When the bit
    never sticks (the paper's printed parameters keep it above about 0.1 rad/s from 12 rad/s
    up), the durations are empty and ``n_cycles`` is 0: no stick phase is invented. The search
    stops after the first ``min(3, max_realizations)`` realizations if none of them sticks.

    Parameters
    ----------
    stochastic
        The simulator (law, PSD, steady-state window, stick threshold).
    omega
        Top speed [rad/s].
    min_cycles
        Cycles to collect.
    duration
        Length of each realization [s].
    root_seed
        Root of the realizations' seeds.
    max_realizations
        Upper bound on the number of runs.
    progress
        Show a tqdm bar.
    """
    if isinstance(min_cycles, bool) or int(min_cycles) != min_cycles or min_cycles < 1:
        raise ConfigError(f"min_cycles must be a positive integer, got {min_cycles!r}")
    if int(max_realizations) != max_realizations or max_realizations < 1:
        raise ConfigError(f"max_realizations must be a positive integer, got {max_realizations}")
    deterministic = stochastic.metrics(stochastic.run(omega, duration, None))
    sticks: list[float] = []
    slips: list[float] = []
    cycles = 0
    failures: list[str] = []
    window = math.nan
    done = 0
    bar = tqdm(total=min_cycles, desc=f"cycles at {omega:g} rad/s", unit="cycle",
               disable=not progress)
    for k in range(int(max_realizations)):
        try:
            result = stochastic.run(omega, duration, realization_seed(root_seed, 0, k),
                                    record_top=False)
        except SimulationError as error:
            failures.append(f"realization {k}: {error}")
            done += 1
            continue
        metrics = stochastic.metrics(result)
        done += 1
        window = metrics.window_end_s - metrics.window_start_s
        sticks.extend(metrics.stick_durations_s)
        slips.extend(metrics.slip_durations_s)
        new_cycles = metrics.n_cycles if metrics.stick_durations_s else 0
        cycles += new_cycles
        bar.update(min(new_cycles, max(min_cycles - bar.n, 0)))
        if cycles >= min_cycles:
            break
        if not sticks and done >= min(3, int(max_realizations)):
            logger.info("no stick phase in %d realizations at %g rad/s; stopping", done, omega)
            break
    bar.close()
    if sticks and cycles < min_cycles:
        logger.warning("only %d of the %d cycles requested were collected in %d realizations",
                       cycles, min_cycles, done)
    return StickSlipStatistics(
        omega=float(omega),
        stick_durations_s=np.asarray(sticks, dtype=float),
        slip_durations_s=np.asarray(slips, dtype=float),
        n_cycles=int(cycles),
        n_realizations=done,
        n_failed=len(failures),
        duration_s=float(duration),
        window_s=float(window),
        deterministic_stick_s=list(deterministic.regime_stick_durations_s),
        deterministic_slip_s=list(deterministic.regime_slip_durations_s),
        deterministic_regime=deterministic.regime,
        deterministic_gamma=deterministic.gamma,
        failures=failures,
    )

