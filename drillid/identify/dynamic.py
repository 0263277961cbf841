"""Dynamic calibration: modal damping ratios from measured stick-slip cycle statistics.

The law fit (:mod:`drillid.identify.lawfit`) uses the bit's speed and torque only; the string's
damping shows up only in the *response*: how large the speed swings are, how long a cycle lasts.
:class:`DampingFit` simulates the string with the calibrated law at the measured top speed and
adjusts the damping ratios of the first modes until the steady-state cycle statistics of the
simulation match the measured ones:

    J(zeta) = sum_k ((s_k(zeta) - s_k^meas) / scale_k)^2

with ``s = (gamma, period, peak speed, lowest speed)`` and ``scale = (0.05, 5 % of the
period, 5 % of the peak, 0.05 Omega)`` (the spread the statistics show between cycles of a
stationary record). The outer loop is derivative-free (Nelder-Mead on ``log zeta``, or a
bounded scalar search for one ratio): the steady-state statistics are piecewise smooth in
zeta (the regime can jump), so gradients through the simulation would mislead. Each evaluation
is one compiled run (about 0.02 s per 300 simulated seconds); the damping is a run-time
constant of the compiled kernels, so no recompilation happens.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.optimize

from drillid.errors import ConfigError, FitError, SimulationError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator

logger = logging.getLogger(__name__)

__all__ = ["STATISTICS", "DampingFit", "cycle_statistics"]

STATISTICS = ("gamma", "period_s", "speed_max", "speed_min")


def cycle_statistics(time: np.ndarray, speed: np.ndarray, omega: float,
                     steady_from: float | None = None) -> dict[str, float]:
    """Steady-state statistics of a bit-speed record: gamma, period, peak and lowest speed."""
    from drillid.simulate.metrics import analyse

    metrics = analyse(np.asarray(time, dtype=float), np.asarray(speed, dtype=float),
                      float(omega), steady_from=steady_from)
    return {"gamma": float(metrics.gamma),
            "period_s": float(metrics.period_s) if metrics.period_s else math.nan,
            "speed_max": float(metrics.speed_max), "speed_min": float(metrics.speed_min)}


class DampingFit:
    """Fit the damping ratios of the first modes to measured cycle statistics.

    Parameters
    ----------
    string
        The string description (its other damping ratios are kept).
    law, params
        The (calibrated) law and its parameter values.
    modes
        Indices of the modes whose damping ratio is fitted (default: the first).
    bounds
        Range of every fitted ratio.
    duration, steady_from
        Simulated time per evaluation and start of the steady-state window [s].
    max_evaluations
        Budget of simulations.

    Attributes
    ----------
    damping_ratios_ : dict
        Fitted ratio by mode index.
    string_ : StringDescription
        The string with the fitted ratios.
    statistics_, target_ : dict
        Simulated statistics at the optimum and the measured ones.
    objective_ : float
        Final misfit ``J``.
    n_evaluations_ : int
        Simulations run.
    """

    def __init__(
        self,
        string: StringDescription,
        law: BitRockLaw | None = None,
        params: Mapping[str, float] | None = None,
        modes: Sequence[int] = (0,),
        bounds: tuple[float, float] = (1e-3, 0.3),
        duration: float = 400.0,
        steady_from: float | None = 200.0,
        max_evaluations: int = 40,
    ) -> None:
        self.string = string
        self.law = law
        self.params = params
        self.modes = modes
        self.bounds = bounds
        self.duration = duration
        self.steady_from = steady_from
        self.max_evaluations = max_evaluations

    def guess(self) -> dict[int, float]:
        """Starting ratios: the string's current values."""
        return {int(m): self.string.damping_ratio(int(m)) for m in self.modes}

    def _with_ratios(self, ratios: Mapping[int, float]) -> StringDescription:
        count = max(len(self.string.damping_ratios), max(ratios) + 1)
        values = [self.string.damping_ratio(i) for i in range(count)]
        for mode, value in ratios.items():
            values[mode] = float(value)
        return self.string.with_options(damping_ratios=tuple(values))

    def _simulate(self, simulator: Simulator, string: StringDescription, omega: float,
                  run_options: dict[str, Any]) -> dict[str, float]:
        # The damping enters the compiled kernels as run-time constants: the simulator for the
        # new string shares the loaded library (same number of modes).
        result = simulator.with_string(string).run(omega, self.duration, self.params,
                                                   **run_options)
        return cycle_statistics(result.time, result.bit_speed, result.omega, self.steady_from)

    def fit(self, target: Mapping[str, float], omega: float,
            run_options: Mapping[str, Any] | None = None) -> DampingFit:
        """Fit to measured statistics ``target`` (keys of :data:`STATISTICS`) at top speed
        ``omega`` [rad/s]; ``run_options`` go to :meth:`Simulator.run` (eta, top_speed...)."""
        modes = [int(m) for m in self.modes]
        if not modes:
            raise ConfigError("modes is empty: name at least one mode whose damping to fit")
        if any(m < 0 or m >= self.string.modes for m in modes):
            raise ConfigError(f"modes must lie in 0..{self.string.modes - 1}, got {modes}")
        lower, upper = self.bounds
        if not 0.0 < lower < upper < 1.0:
            raise ConfigError(f"damping bounds must satisfy 0 < lower < upper < 1, got "
                              f"{self.bounds}")
        unknown = sorted(set(target) - set(STATISTICS))
        if unknown or not target:
            raise ConfigError(f"target statistics must be among {STATISTICS}, got "
                              f"{sorted(target)}")
        used = [k for k in STATISTICS if k in target and math.isfinite(target[k])]
        scale = {"gamma": 0.05, "period_s": 0.05 * max(target.get("period_s", 1.0), 1e-3),
                 "speed_max": 0.05 * max(target.get("speed_max", omega), 1e-3),
                 "speed_min": 0.05 * omega}
        law = self.law if self.law is not None else BitRockLaw.named("paper")
        simulator = Simulator(self.string, law)
        options = dict(run_options or {})
        evaluations: list[tuple[dict[int, float], dict[str, float], float]] = []

        def misfit(log_ratios: np.ndarray) -> float:
            ratios = {m: float(np.clip(math.exp(v), lower, upper))
                      for m, v in zip(modes, np.atleast_1d(log_ratios), strict=True)}
            try:
                statistics = self._simulate(simulator, self._with_ratios(ratios), omega,
                                            options)
            except SimulationError as error:
                logger.info("damping %s: simulation failed (%s)", ratios, error)
                return 1e6
            value = 0.0
            for key in used:
                simulated = statistics[key]
                if not math.isfinite(simulated):
                    value += 100.0  # no oscillation where one was measured
                    continue
                value += ((simulated - target[key]) / scale[key]) ** 2
            evaluations.append((ratios, statistics, value))
            return value

        start = np.log([self.guess()[m] for m in modes])
        if len(modes) == 1:
            scipy.optimize.minimize_scalar(
                lambda v: misfit(np.array([v])), bounds=(math.log(lower), math.log(upper)),
                method="bounded", options={"maxiter": self.max_evaluations, "xatol": 0.01})
        else:
            scipy.optimize.minimize(
                misfit, start, method="Nelder-Mead",
                options={"maxfev": self.max_evaluations, "xatol": 0.01, "fatol": 1e-3})
        if not evaluations:
            raise FitError("every simulation of the damping fit failed; check the law "
                           "parameters and the top speed")
        # The best simulation seen (the optimisers' last point may be a worse probe).
        ratios, statistics, value = min(evaluations, key=lambda item: item[2])
        self.damping_ratios_ = ratios
        self.string_ = self._with_ratios(ratios)
        self.statistics_ = statistics
        self.target_ = {k: float(target[k]) for k in used}
        self.objective_ = float(value)
        self.n_evaluations_ = len(evaluations)
        self.evaluations_ = evaluations
        logger.info("damping fit: %s (misfit %.3g after %d runs)", ratios, value,
                    len(evaluations))
        return self

    def string_table(self) -> dict[str, Any]:
        """The ``[string]`` table of a parameter file (read by ``drillid simulate``)."""
        if not hasattr(self, "string_"):
            raise FitError("DampingFit is not fitted yet; call fit(target, omega) first")
        return {"file": self.string.source,
                "damping_ratios": list(self.string_.damping_ratios),
                "damping_ratio_rest": self.string_.damping_ratio_rest}
