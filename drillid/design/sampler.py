"""Severity realizations with common random numbers, for design studies.

A design study asks the same question at many top speeds (and other design values). Using the
**same** realization of eta for sample j at every design point (common random numbers) makes
the differences between points free of sampling noise from eta: the estimated P(gamma > threshold)
changes with Omega only where the response does. Realization j uses
``realization_seed(root_seed, 0, j)`` whatever the design point, and results are cached so no
realization is ever computed twice. Work runs through the sweep executors (local pool or Dask).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from drillid.errors import ConfigError, DesignError
from drillid.model.drives.system import driven_system
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.simulate.start import DEFAULT_START, Bistability, get_start, start_for
from drillid.sweep.executors import Executor, SerialExecutor
from drillid.sweep.plan import SweepConfig, Task

logger = logging.getLogger(__name__)

#: Realizations per task sent to an executor.
TASK_SIZE = 10


@dataclass
class CommonRandomSampler:
    """Gamma of realization j at any design point, with the same eta for every point.

    Parameters
    ----------
    parameters
        The stochastic bit-rock model (law values and PSD).
    string
        The drill string.
    duration
        Length of each run [s]; the steady state is its second half.
    root_seed
        Root seed of the realizations.
    executor
        Where realizations run (default: in this process).
    psd_scale
        Multiplies the standard deviation of eta (robustness studies).
    step_speeds
        Top speeds [rad/s] the time step is checked at (the design's speed range); the step
        is chosen once, for the base parameter values, and used at every design point.
    start
        Initial state of every realization and of the deterministic runs
        (:data:`drillid.simulate.start.STARTS`; default ``rest``).
    """

    parameters: ModelParameters
    string: StringDescription
    duration: float = 2000.0
    root_seed: int = 0
    executor: Executor | None = None
    psd_scale: float = 1.0
    step_speeds: tuple[float, ...] = (6.0, 16.5, 27.0)
    start: str = DEFAULT_START
    _cache: dict[tuple, list[float]] = field(default_factory=dict, repr=False)
    computed: int = 0
    failed: int = 0

    def __post_init__(self) -> None:
        if self.parameters.psd is None:
            raise DesignError("the parameters have no [psd] table: a risk needs the PSD of eta")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise DesignError(f"duration must be positive, got {self.duration}")
        if not (math.isfinite(self.psd_scale) and self.psd_scale > 0):
            raise DesignError(f"psd_scale must be positive, got {self.psd_scale}")
        try:
            self.start = start_for(self.start, self.string.top_drive.clamped,
                                   self.string.top_drive.name)
        except ConfigError as error:
            raise DesignError(str(error)) from None
        if self.executor is None:
            self.executor = SerialExecutor()
        self._specs: dict[tuple, object] = {}
        self._bistability: dict[tuple, Bistability] = {}
        self._dt: float | None = None

    def _config(self, values: Mapping[str, float], dt: float | str,
                drive: Mapping[str, float] | None = None) -> SweepConfig:
        psd = self.parameters.psd
        if self.psd_scale != 1.0:
            scaled = {**psd.values, "scale": psd.values.get("scale", 1.0) * self.psd_scale}
            psd = type(psd).from_values(scaled)
        string = self.string
        if drive:
            if string.top_drive.clamped:
                raise DesignError(
                    f"design variables {', '.join(sorted(drive))} are top-drive parameters, "
                    "but the string's top is clamped (constant): give the drive, e.g. "
                    "--top-drive pi, or a [top_drive] table in the string file")
            try:
                string = string.with_top_drive(string.top_drive.name, **drive)
                driven_system(string)  # an unstable tuning fails here, naming its values
            except ConfigError as error:
                raise DesignError(f"design point {dict(drive)}: {error}") from None
        return SweepConfig(string=string, law=self.parameters.law, values=dict(values),
                           psd=psd, omegas=[1.0], samples=1, duration=self.duration,
                           root_seed=self.root_seed, step_speeds=self.step_speeds, dt=dt,
                           start=self.start)

    def _step(self) -> float:
        """The time step of every design point, checked once for the base values: a check per
        design value would cost more than the realizations it serves."""
        if self._dt is None:
            self._dt = float(self._config(self.parameters.values, "auto").dt)
        return self._dt

    def _spec(self, changes: Mapping[str, float], drive: Mapping[str, float] | None = None):
        key = (tuple(sorted(changes.items())), tuple(sorted((drive or {}).items())))
        if key not in self._specs:
            values = {**self.parameters.values, **changes}
            self._specs[key] = self._config(values, self._step(), drive).simulation_spec()
        return self._specs[key]

    def gammas(self, omega: float, n: int, changes: Mapping[str, float] | None = None,
               drive: Mapping[str, float] | None = None) -> np.ndarray:
        """Gamma of realizations 0..n-1 at top speed ``omega`` (NaN for a failed run).

        ``changes`` overrides law parameter values, ``drive`` the string's top-drive
        parameters (other design variables).
        """
        changes = dict(changes or {})
        drive = dict(drive or {})
        key = (round(float(omega), 9), tuple(sorted(changes.items())),
               tuple(sorted(drive.items())))
        have = self._cache.setdefault(key, [])
        if len(have) < n:
            spec = self._spec(changes, drive)
            missing = list(range(len(have), n))
            tasks = [Task(k, tuple((0, float(omega), j) for j in missing[s:s + TASK_SIZE]))
                     for k, s in enumerate(range(0, len(missing), TASK_SIZE))]
            results: dict[int, float] = {}
            for _, rows in self.executor.map_unordered(spec, tasks):
                for row in rows:
                    ok = row["status"] == "ok"
                    results[row["sample"]] = float(row["gamma"]) if ok else math.nan
                    if not ok:
                        self.failed += 1
                        logger.warning("realization %s at Omega = %g failed: %s", row["seed"],
                                       omega, row.get("reason", ""))
            self.computed += len(missing)
            have.extend(results[j] for j in missing)
        return np.asarray(have[:n], dtype=float)

    def deterministic_gamma(self, omega: float, changes: Mapping[str, float] | None = None,
                            start: str | None = None) -> float:
        """Gamma of the deterministic law (eta = 0) at ``omega``, from ``start`` (default
        :attr:`deterministic_start`)."""
        spec = self._spec(dict(changes or {}))
        from drillid.sweep.executors import worker_simulator

        outcome = worker_simulator(spec).realization(float(omega), self.duration, None,
                                                     start=start or self.deterministic_start)
        if not outcome.ok:
            raise DesignError(f"the deterministic run at Omega = {omega} failed: {outcome.reason}")
        return float(outcome.gamma)

    @property
    def deterministic_start(self) -> str:
        """The start of the deterministic runs standing for the realizations' (``kicked`` for
        ``steady``: :attr:`drillid.simulate.start.Start.deterministic`)."""
        return get_start(self.start).deterministic

    def bistability(self, omega: float, threshold: float,
                    changes: Mapping[str, float] | None = None) -> Bistability | None:
        """Whether the deterministic model at ``omega`` ends in different regimes from rest
        and from steady rotation with a kick (cached; see :mod:`drillid.simulate.start`).

        None when it cannot be told: the string has a top drive (no steady start), or a run
        failed.
        """
        if not self.string.top_drive.clamped:
            return None
        key = (round(float(omega), 9), float(threshold), tuple(sorted((changes or {}).items())))
        if key not in self._bistability:
            spec = self._spec(dict(changes or {}))
            from drillid.sweep.executors import worker_simulator

            self._bistability[key] = worker_simulator(spec).bistability(
                float(omega), self.duration, threshold)
        return self._bistability[key]
