"""Cycle-level calibration: fit the law (and modal damping) so the simulated string reproduces
the measured stick-slip cycles.

The law-level fit (:mod:`drillid.identify.lawfit`) asks whether the law reproduces the torque
at the measured bit speed and acceleration. A driller asks whether the *string* with that law
sticks and slips as the record does. :class:`CycleFit` answers the second question: it simulates
the string at the targets' top speed with the compiled integrator and adjusts the chosen
parameters until the simulated cycle statistics (:data:`~drillid.data.cycles.CYCLE_STATISTICS`:
period, stick and slip durations, gamma, the torque when the bit stops and at the top of a
slip) match the measured ones, jointly with the law-level misfit when a record is given
(:class:`TorqueCurve`: the slip samples' torque, averaged in speed bins).

Every term is a statistic measured cycle by cycle and weighted by its spread over the cycles::

    r_k(theta) = (model_k(theta) - measured_k) / spread_k,     J = 1/2 sum_k r_k^2

so a period that varies by 0.2 s between cycles counts as much as a torque-curve bin that
varies by 300 N m: neither can be matched better than the record repeats itself.

The optimiser is Ipopt (through CasADi's ``nlpsol``) on ``J``; the residuals are a CasADi
callback that runs the compiled integrator, and their Jacobian is taken by central differences
over the compiled kernel (each difference is two deterministic simulations; the step is a
run-time constant, so nothing is recompiled). The statistics of a simulation come from
:func:`~drillid.data.cycles.trace_statistics`, whose interpolated crossings move continuously
with the parameters, so the differences are meaningful. The fit coordinates are the logarithms
of positive parameters relative to the start (a relative change is what matters for b2..b5 and
a damping ratio) and relative changes of the others. Several starts; the best wins.

What each parameter is determined by: at the answer, the squared sensitivities of the weighted
residuals to each fit coordinate, normalised over the terms, name the statistics that carry
the parameter (``determined_by_``). The standard error of each coordinate comes from the
Jacobian with each term's standard error of the mean (spread / sqrt(count)); a parameter whose
relative standard error exceeds :data:`DETERMINED_REL_ERROR`, or that correlates beyond
:data:`CORRELATED` with another, is reported as not separately determined: the statistics fix a
combination, not each value.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd

from drillid.data.cycles import CYCLE_STATISTICS, CycleTargets, trace_statistics
from drillid.data.preprocess import moving_average, smoothing_window
from drillid.errors import ConfigError, DataError, FitError, SimulationError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.convergence import resolve_step
from drillid.simulate.runner import Simulator

logger = logging.getLogger(__name__)

__all__ = ["CORRELATED", "DAMPING_BOUNDS", "DEFAULT_FREE", "DETERMINED_REL_ERROR", "CycleFit",
           "TorqueCurve", "damping_mode"]

#: Parameters a cycle fit frees unless told otherwise: the shape of the speed-weakening part.
#: b0 and b0 b2 are the torque levels that the law-level fit already pins (see the module text of
#: drillid.identify.problem); b4 trades off against b5 on the slip speeds of one top speed.
DEFAULT_FREE = ("b2", "b3", "b5")
#: Range of a fitted modal damping ratio ``zetaN`` (mode N, counted from 1).
DAMPING_BOUNDS = (1e-3, 0.3)
#: A parameter with a larger relative standard error is not separately determined.
DETERMINED_REL_ERROR = 0.2
#: Two fit coordinates correlated beyond this are reported as one combination.
CORRELATED = 0.95
#: Share of a parameter's sensitivity above which a statistic counts as determining it.
SHARE_NAMED = 0.1
#: Starts other than the given values lie within this factor of them (see CycleFit.fit).
SPREAD = 3.0
#: Default largest factor a fitted value may move by from its start (CycleFit's search_range).
RANGE = 10.0
#: Times the step may be refined at the answer, and how many of the best ends are run again
#: (besides every start) at the finer step.
MAX_STEP_ROUNDS = 3
POLISHED = 3
#: Residual given to every term when a simulation fails (blow-up): far worse than any fit.
FAILED_RESIDUAL = 1e3
_DAMPING_PREFIX = "zeta"


def damping_mode(name: str) -> int | None:
    """Mode index (from 0) of a damping name ``zetaN`` (N from 1), or None for other names."""
    if name.startswith(_DAMPING_PREFIX) and name[len(_DAMPING_PREFIX):].isdigit():
        number = int(name[len(_DAMPING_PREFIX):])
        return number - 1 if number >= 1 else None
    return None


@dataclass(frozen=True)
class TorqueCurve:
    """The law-level term of a cycle fit: slip-sample torque averaged in speed bins.

    Each bin's measured value is the mean torque of the slip samples in it; its spread is the
    standard deviation over cycles of the per-cycle bin means (how well the record repeats its
    torque curve). The model value is the law's mean torque at the same samples (speed,
    acceleration, channels), so mixing the accelerating and decelerating branches in a bin
    does not bias the comparison.

    Attributes
    ----------
    speed, acceleration, time, torque
        The slip samples [rad/s, rad/s^2, s, N m].
    channels
        Extra law inputs at the samples, by name.
    bins
        Bin of each sample (-1: left out).
    edges
        Bin edges in speed [rad/s].
    measured, spread, counts
        Per bin: mean torque, spread over cycles, number of cycles.
    """

    speed: np.ndarray
    acceleration: np.ndarray
    time: np.ndarray
    torque: np.ndarray
    channels: dict[str, np.ndarray]
    bins: np.ndarray
    edges: np.ndarray
    measured: np.ndarray
    spread: np.ndarray
    counts: np.ndarray

    @classmethod
    def from_samples(cls, time: np.ndarray, speed: np.ndarray, acceleration: np.ndarray,
                     torque: np.ndarray, cycles: pd.DataFrame, *, n_bins: int = 10,
                     channels: Mapping[str, np.ndarray] | None = None) -> TorqueCurve:
        """Bin slip samples (already selected) by speed quantiles; ``cycles`` has ``start_s``
        and ``end_s`` per complete cycle (:func:`drillid.data.preprocess.segment_cycles`).

        Raises
        ------
        DataError
            When fewer than two bins have samples in at least two cycles.
        """
        time, speed = np.asarray(time, float), np.asarray(speed, float)
        acceleration, torque = np.asarray(acceleration, float), np.asarray(torque, float)
        if n_bins < 1:
            raise ConfigError(f"n_bins must be >= 1, got {n_bins}")
        edges = np.quantile(speed, np.linspace(0.0, 1.0, n_bins + 1))
        bins = np.clip(np.searchsorted(edges, speed, side="right") - 1, 0, n_bins - 1)
        cycle_of = np.full(time.size, -1)
        for number, row in enumerate(cycles.itertuples()):
            cycle_of[(time >= row.start_s) & (time < row.end_s)] = number
        measured, spread, counts, keep = [], [], [], []
        for b in range(n_bins):
            members = bins == b
            per_cycle = [torque[members & (cycle_of == c)].mean()
                         for c in range(len(cycles)) if np.sum(members & (cycle_of == c)) >= 3]
            if len(per_cycle) < 2:
                continue
            keep.append(b)
            measured.append(float(torque[members].mean()))
            floor = 1e-6 * max(abs(measured[-1]), 1.0)
            spread.append(max(float(np.std(per_cycle, ddof=1)), floor))
            counts.append(len(per_cycle))
        if len(keep) < 2:
            raise DataError(
                f"the torque curve needs slip samples of at least two cycles in two speed bins; "
                f"found {len(keep)} usable bin(s) over {len(cycles)} cycle(s): use a longer record"
            )
        remap = np.full(n_bins, -1)
        remap[keep] = np.arange(len(keep))
        return cls(speed, acceleration, time, torque,
                   {k: np.asarray(v, float) for k, v in (channels or {}).items()},
                   remap[bins], edges, np.array(measured), np.array(spread), np.array(counts))

    @classmethod
    def from_law_fit(cls, fit: Any, cycles: pd.DataFrame, n_bins: int = 10) -> TorqueCurve:
        """The slip samples a fitted :class:`~drillid.identify.lawfit.LawFit` used."""
        data = fit.data_
        used = data.used
        return cls.from_samples(data.time[used], data.speed[used], data.acceleration[used],
                                data.torque[used], cycles, n_bins=n_bins,
                                channels={k: v[used] for k, v in data.channels.items()})

    @property
    def names(self) -> list[str]:
        """Term names: ``torque_curve[LOW-HIGH]`` (speed range of the bin in rad/s)."""
        names = []
        used = sorted(set(self.bins[self.bins >= 0].tolist()))
        for b in used:
            members = self.speed[self.bins == b]
            names.append(f"torque_curve[{members.min():.3g}-{members.max():.3g}]")
        return names

    def model(self, law: BitRockLaw, values: Mapping[str, float]) -> np.ndarray:
        """The law's mean torque per bin at the measured samples."""
        torque = law.evaluate(self.speed, self.acceleration, values, self.time, self.channels)
        keep = self.bins >= 0
        total = np.bincount(self.bins[keep], weights=torque[keep], minlength=self.measured.size)
        number = np.bincount(self.bins[keep], minlength=self.measured.size)
        return total / number


class _Residuals(ca.Callback):
    """CasADi callback: the weighted residual vector, with a finite-difference Jacobian."""

    def __init__(self, evaluate: Callable[[np.ndarray], np.ndarray],
                 jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray], n: int, m: int):
        ca.Callback.__init__(self)
        self._evaluate, self._jacobian_of, self._n, self._m = evaluate, jacobian, n, m
        self._keep: list[ca.Callback] = []  # CasADi holds callbacks by reference only
        self.construct("cycle_residuals", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._m, 1)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        return [ca.DM(self._evaluate(np.asarray(arg[0]).ravel()))]

    def has_jacobian(self, *args: Any) -> bool:
        return True

    def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> ca.Callback:
        jacobian = _Jacobian(name, self._jacobian_of, self._n, self._m, opts)
        self._keep.append(jacobian)
        return jacobian


class _Jacobian(ca.Callback):
    """The Jacobian callback CasADi asks :class:`_Residuals` for: inputs (x, r), output dr/dx."""

    def __init__(self, name: str, jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 n: int, m: int, opts: Any):
        ca.Callback.__init__(self)
        self._jacobian_of, self._n, self._m = jacobian, n, m
        self.construct(name, dict(opts))

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._n, 1) if i == 0 else ca.Sparsity.dense(self._m, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._m, self._n)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        return [ca.DM(self._jacobian_of(np.asarray(arg[0]).ravel(),
                                        np.asarray(arg[1]).ravel()))]

    def has_jacobian(self, *args: Any) -> bool:
        return True

    def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> ca.Function:
        # The residuals' second derivatives are taken as zero: the Hessian CasADi then builds
        # for 1/2 |r|^2 is J^T J, Gauss-Newton, which Ipopt uses as its exact Hessian. It
        # converges in a few iterations where L-BFGS wandered on the nearly degenerate valley
        # of b2, b3, b5 (measured on a twin: 216 simulations to an objective of 0.002, where L-BFGS
        # used 380 for 0.007 and once left the valley for good).
        x = ca.MX.sym("x", self._n)
        r = ca.MX.sym("r", self._m)
        jac = ca.MX.sym("jac", self._m, self._n)
        return ca.Function(name, [x, r, jac], [ca.MX(self._m * self._n, self._n),
                                               ca.MX(self._m * self._n, self._m)],
                           inames, onames)


class _Stagnation(ca.Callback):
    """Ipopt iteration callback that stops a start once the objective stops falling.

    The differenced Jacobian is noisy at about 1e-3 of the start's gradient (interpolated
    crossings on the output grid), so near the answer Ipopt's own tests, which want the
    gradient at zero, are never met: it then backtracks its line search some 40 times per
    iteration, each a simulation, without moving (measured on a twin: iterations 17-60 all at
    the objective of iteration 16). A relative fall below ``tolerance`` over ``window``
    iterations ends the start instead (status ``User_Requested_Stop``, reported as converged).
    """

    def __init__(self, n: int, tolerance: float = 1e-3, window: int = 2):
        ca.Callback.__init__(self)
        self._n, self.tolerance, self.window = n, tolerance, window
        self.history: list[float] = []
        self.construct("stagnation", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name in ("f",):
            return ca.Sparsity.dense(1, 1)
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self._n, 1)
        return ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        self.history.append(float(arg[ca.nlpsol_out().index("f")]))
        stop = 0
        if len(self.history) > self.window:
            before = min(self.history[:-self.window])
            recent = min(self.history[-self.window:])
            if before - recent <= self.tolerance * max(abs(before), 1e-12):
                stop = 1
        return [stop]


class CycleFit:
    """Fit law parameters (and damping ratios) to stick-slip cycle statistics.

    Parameters
    ----------
    string
        The drill string the targets were measured on.
    law, params
        The law and its starting values (a law-level fit's, or the printed ones); default the
        paper's law at its declared defaults.
    free
        Names fitted: law parameters, and ``zetaN`` for the damping ratio of mode N (from 1).
    duration, steady_from
        Simulated time per evaluation and the start of the steady window the statistics are
        taken on [s] (the start-up transient from rest dies out within a few cycles).
    starts
        Number of starts: the given values and ``starts - 1`` others spread over a factor of
        :data:`SPREAD` each way (a seeded Latin hypercube in the fit coordinates).
    max_iter
        Ipopt iterations per start.
    difference_step
        Central-difference step in the fit coordinates (relative change of a parameter).
    dt
        Integrator step [s]; ``"auto"`` (default) for the largest step within the accuracy
        check's tolerance at the starting values and the targets' top speed
        (:func:`drillid.simulate.convergence.resolve_step`, cached), None for the scheme's
        default.
    eta
        Optional eta realisation (on a 0.02 s grid, covering ``duration``) used by every
        simulation (common random numbers keep the differences smooth); None: eta = 0.
    seed
        Seed of the start perturbations.
    progress
        Show a progress bar over the starts.
    smoothing_s
        Window [s] of the centred moving average the record's sensor applied (its data card
        says; 0: none). The simulated speed and torque get the same before their cycles are
        measured: the torque falls steeply as the bit approaches stick, and a 0.1 s average
        moves the torque read there by 6 % (``tests/data/test_cycles.py``).
    search_range
        Largest factor a fitted value may move by from its start (log coordinates), or the
        multiple of its size it may move by (a value whose bounds include zero), inside its
        declared bounds: far outside, the string's regime changes and the statistics stop
        saying anything about the law. Widen it when a value ends at the edge.

    Attributes
    ----------
    params_ : dict
        Every law parameter at the answer.
    string_ : StringDescription
        The string with the fitted damping ratios (the given one when none was free).
    values_ : dict
        The fitted (free) values.
    cycles_measured_, cycles_model_ : dict
        Statistic name -> measured value, and the simulated one at the answer.
    torque_curve_ : dict or None
        ``{"names", "measured", "model", "spread"}`` of the law-level term.
    residuals_ : dict
        Term name -> weighted residual at the answer.
    objective_ : float
        ``1/2 sum r^2`` at the answer.
    start_objective_ : float
        The same at the given starting values (the first start).
    std_errors_, relative_errors_ : dict
        Standard error of each fitted value, and of its fit coordinate (relative).
    correlation_ : pandas.DataFrame
        Of the fit coordinates.
    determined_by_ : dict
        Parameter -> statistics that carry it, with their shares of its sensitivity.
    determined_ : dict
        Parameter -> whether it is separately determined.
    n_simulations_ : int
        Simulations run (all starts, differences and the final Jacobian).
    dt_ : float or None
        Integrator step of the answer's simulations [s] (None: the scheme's default).
    step_rounds_ : list
        The steps fitted at: the start's choice, then each refinement the answer needed.
    ipopt_status_ : str
        Return status of the winning start.
    starts_ : list of dict
        Every start: values, status, objective.
    warnings_ : list of str
    """

    def __init__(
        self,
        string: StringDescription,
        law: BitRockLaw | None = None,
        params: Mapping[str, float] | None = None,
        free: Sequence[str] = DEFAULT_FREE,
        duration: float = 400.0,
        steady_from: float = 150.0,
        starts: int = 6,
        max_iter: int = 30,
        difference_step: float = 5e-3,
        dt: float | str | None = "auto",
        eta: np.ndarray | None = None,
        seed: int = 0,
        progress: bool = False,
        smoothing_s: float = 0.0,
        search_range: float = RANGE,
    ) -> None:
        self.string = string
        self.law = law
        self.params = params
        self.free = free
        self.duration = duration
        self.steady_from = steady_from
        self.starts = starts
        self.max_iter = max_iter
        self.difference_step = difference_step
        self.dt = dt
        self.eta = eta
        self.seed = seed
        self.progress = progress
        self.smoothing_s = smoothing_s
        self.search_range = search_range

    # ------------------------------------------------------------------ set-up
    def _law(self) -> BitRockLaw:
        return self.law if self.law is not None else BitRockLaw.named("paper")

    def _check(self) -> tuple[list[str], dict[str, tuple[float, float]]]:
        law = self._law()
        free = [str(name).strip() for name in self.free if str(name).strip()]
        if not free:
            raise ConfigError("nothing to fit: name at least one parameter in free (e.g. "
                              "b2,b3,b5 or zeta1)")
        if len(set(free)) != len(free):
            raise ConfigError(f"free names a parameter twice: {free}")
        bounds: dict[str, tuple[float, float]] = {}
        for name in free:
            mode = damping_mode(name)
            if mode is not None:
                if mode >= self.string.modes:
                    raise ConfigError(f"{name}: the string has {self.string.modes} modes "
                                      f"(zeta1..zeta{self.string.modes})")
                bounds[name] = DAMPING_BOUNDS
            elif name in law.parameters.names:
                parameter = law.parameters[name]
                bounds[name] = (float(parameter.lower), float(parameter.upper))
            else:
                raise ConfigError(
                    f"unknown parameter {name!r} to fit; law parameters: "
                    f"{', '.join(law.parameters.names)}, or zeta1..zeta{self.string.modes} "
                    "(modal damping ratios)"
                )
        if not (self.duration > self.steady_from >= 0):
            raise ConfigError(f"duration ({self.duration} s) must exceed steady_from "
                              f"({self.steady_from} s)")
        if not (math.isfinite(self.smoothing_s) and self.smoothing_s >= 0):
            raise ConfigError(f"smoothing_s must be >= 0 s, got {self.smoothing_s}")
        if self.starts < 1 or self.max_iter < 1:
            raise ConfigError("starts and max_iter must be >= 1")
        if not (math.isfinite(self.search_range) and self.search_range > 1.0):
            raise ConfigError(f"search_range must be a factor above 1, got {self.search_range}")
        return free, bounds

    def guess(self) -> dict[str, float]:
        """Starting values of the free parameters: ``params``, the law's defaults, the
        string's damping ratios."""
        free, _ = self._check()
        values = self._law().parameters.resolve(self.params)
        return {name: (self.string.damping_ratio(damping_mode(name)) if damping_mode(name)
                       is not None else float(values[name])) for name in free}

    # ------------------------------------------------------------------ fit
    def fit(self, targets: CycleTargets, torque_curve: TorqueCurve | None = None) -> CycleFit:
        """Fit to ``targets`` (and to the law-level ``torque_curve`` of a record, if given)."""
        free, bounds = self._check()
        law = self._law()
        base_values = dict(law.parameters.resolve(self.params))
        start = self.guess()
        for name, value in start.items():
            lower, upper = bounds[name]
            if not lower <= value <= upper:
                raise ConfigError(f"the start of {name} ({value:g}) lies outside its bounds "
                                  f"[{lower:g}, {upper:g}]")
        logarithmic = {name: start[name] > 0 and bounds[name][0] >= 0 for name in free}
        scale = {name: abs(start[name]) or 1.0 for name in free}

        def physical(z: np.ndarray) -> dict[str, float]:
            out = {}
            for name, value in zip(free, z, strict=True):
                raw = start[name] * math.exp(value) if logarithmic[name] else (
                    start[name] + value * scale[name])
                lower, upper = bounds[name]
                out[name] = min(max(raw, lower), upper)  # Ipopt may step a hair outside
            return out

        def coordinate(name: str, value: float) -> float:
            if logarithmic[name]:
                return math.log(max(value, 1e-300) / start[name])
            return (value - start[name]) / scale[name]

        # Each value may move by a factor of search_range (log coordinates) or by that many
        # times its size, inside its declared bounds (see the parameter's description).
        reach = float(self.search_range)
        z_lower = np.array([max(coordinate(n, bounds[n][0]) if not logarithmic[n] or
                                bounds[n][0] > 0 else -math.inf, -math.log(reach)
                                if logarithmic[n] else -reach) for n in free])
        z_upper = np.array([min(coordinate(n, bounds[n][1]), math.log(reach)
                                if logarithmic[n] else reach) for n in free])
        statistic_names = [n for n in CYCLE_STATISTICS if n in targets.statistics]
        measured = np.array([targets.statistics[n].value for n in statistic_names])
        spread = np.array([targets.statistics[n].spread for n in statistic_names])
        counts = np.array([targets.statistics[n].count for n in statistic_names], float)
        curve_names = torque_curve.names if torque_curve is not None else []
        if torque_curve is not None:
            measured = np.concatenate([measured, torque_curve.measured])
            spread = np.concatenate([spread, torque_curve.spread])
            counts = np.concatenate([counts, torque_curve.counts.astype(float)])
        term_names = [*statistic_names, *curve_names]
        start_law = {**base_values, **{k: v for k, v in start.items() if damping_mode(k) is None}}
        dt, _ = resolve_step(self.dt, self.string, law, start_law, [targets.omega_rad_s])
        # The simulator is replaced when the step is re-checked at the answer (see below).
        state = {"dt": dt, "simulator": Simulator(self.string, law, dt=dt)}
        counter = {"simulations": 0}
        cache: dict[tuple[float, ...], tuple[np.ndarray, dict[str, float]]] = {}

        def model_of(values: dict[str, float]) -> tuple[np.ndarray, dict[str, float]]:
            law_values = {**base_values, **{k: v for k, v in values.items()
                                            if damping_mode(k) is None}}
            string = self._with_damping(values)
            counter["simulations"] += 1
            try:
                result = state["simulator"].with_string(string).run(
                    targets.omega_rad_s, self.duration, law_values,
                    **({"eta": self.eta} if self.eta is not None else {}))
            except SimulationError as error:
                logger.info("cycle fit: simulation failed at %s (%s)", values, error)
                return np.full(len(term_names), math.nan), {}
            keep = result.time >= self.steady_from
            window = smoothing_window(self.smoothing_s, 1.0 / float(np.median(np.diff(
                result.time))))
            stats = trace_statistics(result.time[keep],
                                     moving_average(result.bit_speed, window)[keep],
                                     moving_average(result.torque_on_bit, window)[keep],
                                     targets.omega_rad_s, targets.threshold)
            simulated = []
            for name in statistic_names:
                value = stats[name]
                if not math.isfinite(value):
                    # A steady rotation: no cycle at all. Durations and gamma are then 0 and
                    # the torques the steady torque, the limits of a vanishing oscillation.
                    value = (float(np.mean(result.torque_on_bit[keep])) if name.startswith(
                        "torque") else 0.0)
                simulated.append(value)
            model = np.array(simulated)
            if torque_curve is not None:
                model = np.concatenate([model, torque_curve.model(law, law_values)])
            return model, stats

        def residuals(z: np.ndarray) -> np.ndarray:
            key = tuple(np.round(z, 14))
            if key not in cache:
                cache[key] = model_of(physical(z))
            model, _ = cache[key]
            r = (model - measured) / spread
            return np.where(np.isfinite(r), r, FAILED_RESIDUAL)

        def jacobian(z: np.ndarray, _r: np.ndarray | None = None) -> np.ndarray:
            h = self.difference_step
            columns = []
            for j in range(z.size):
                up, down = z.copy(), z.copy()
                up[j] = min(z[j] + h, z_upper[j])
                down[j] = max(z[j] - h, z_lower[j])
                columns.append((residuals(up) - residuals(down)) / (up[j] - down[j]))
            return np.column_stack(columns)

        callback = _Residuals(residuals, jacobian, len(free), len(term_names))
        x = ca.MX.sym("z", len(free))
        objective = 0.5 * ca.sumsqr(callback(x))
        stagnation = _Stagnation(len(free))
        solver = ca.nlpsol("cycle_fit", "ipopt", {"x": x, "f": objective}, {
            "iteration_callback": stagnation,
            "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": self.max_iter,
            # Ipopt scales the objective so that its largest gradient at the start is 1; the
            # differenced gradient is noisy at about 1e-3 of that (interpolated crossings on
            # the output grid), so a gradient 1000 times smaller than at the start, with the
            # objective steady to 1e-4 over two iterations, is as converged as it can be.
            "ipopt.nlp_scaling_max_gradient": 1.0, "ipopt.tol": 1e-5,
            "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_iter": 1,
            "ipopt.acceptable_obj_change_tol": 1e-4,
        })
        # Starts spread over a factor of SPREAD each way (Latin hypercube, seeded): a start in
        # the wrong regime (a law whose bit never sticks, as the paper's printed one at 12.6
        # rad/s) sees no gradient of the stick duration at all, so local perturbations of it
        # stay there (measured on the paper's targets: +/-30 % starts all ended without stick).
        rng = np.random.default_rng(self.seed)
        start_points = [np.zeros(len(free))]
        if self.starts > 1:
            count = self.starts - 1
            strata = np.column_stack([rng.permutation(count) for _ in free])
            unit = (strata + rng.uniform(size=strata.shape)) / count * 2.0 - 1.0
            width = np.array([math.log(SPREAD) if logarithmic[n] else SPREAD - 1.0
                              for n in free])
            for row in unit:
                start_points.append(np.clip(row * width, z_lower, z_upper))
        iterator: Any = start_points
        if self.progress:
            from tqdm import tqdm

            iterator = tqdm(start_points, desc="cycle fit starts", unit="start")
        self.starts_ = []

        def solve(z0: np.ndarray) -> tuple[float, np.ndarray, str]:
            stagnation.history.clear()
            try:
                solution = solver(x0=z0, lbx=z_lower, ubx=z_upper)
                status = str(solver.stats()["return_status"])
                if status == "User_Requested_Stop":
                    status = "converged (objective steady to 1e-3 over 2 iterations)"
                z = np.clip(np.asarray(solution["x"]).ravel(), z_lower, z_upper)
            except RuntimeError as error:  # a failed callback or Ipopt error: keep the start
                logger.warning("cycle fit start %s failed: %s", physical(z0), error)
                status, z = f"error: {error}", z0
            value = 0.5 * float(np.sum(residuals(z) ** 2))
            self.starts_.append({"start": physical(z0), "values": physical(z), "status": status,
                                 "objective": value, "dt_s": state["dt"]})
            return value, z, status

        ends = [solve(z0) for z0 in iterator]
        # The step was chosen for the starting values; a law far from them can need a finer
        # one, and a fit at too coarse a step learns the discretisation error (measured on the
        # paper's targets: the answer at 20 ms, period 6.74 s and gamma 1.03, is period 8.61 s
        # and gamma 1.32 at its own accurate step, 5 ms). So the step is checked again at the
        # answer and, while it must shrink, every start is run again at the new step, and the
        # best ends too (polishing only the ends does not do: the landscape at the accurate
        # step is another one, measured on the same targets: polished, 9.19; from the starts,
        # see docs/calibration.md).
        self.step_rounds_ = [state["dt"]]
        self.warnings_step_: list[str] = []
        for _ in range(MAX_STEP_ROUNDS):
            value, z, _status = min(ends, key=lambda end: end[0])
            answer_law = {**base_values, **{k: v for k, v in physical(z).items()
                                            if damping_mode(k) is None}}
            try:
                finer, _ = resolve_step(self.dt, self._with_damping(physical(z)), law,
                                        answer_law, [targets.omega_rad_s])
            except SimulationError as error:
                # The check's fine-step reference runs failed for this law: keep the step,
                # and say so (the answer's accuracy is then unverified).
                self.warnings_step_ = [f"the step could not be checked at the answer ({error}); "
                                       f"it was simulated at {state['dt']} s"]
                logger.warning("%s", self.warnings_step_[0])
                break
            if finer is None or state["dt"] is None or finer >= state["dt"] - 1e-12:
                break
            logger.info("cycle fit: the answer needs a step of %g s (fitted at %g s): every "
                        "start again there, and the best %d ends", finer, state["dt"],
                        POLISHED)
            state.update(dt=finer, simulator=Simulator(self.string, law, dt=finer))
            cache.clear()
            self.step_rounds_.append(finer)
            best_ends = [end[1] for end in sorted(ends, key=lambda end: end[0])[:POLISHED]]
            again: Any = [*start_points, *best_ends]
            if self.progress:
                from tqdm import tqdm

                again = tqdm(again, desc=f"cycle fit at dt = {finer:g} s", unit="start")
            ends = [solve(z0) for z0 in again]
        self.dt_ = state["dt"]
        start_objective = 0.5 * float(np.sum(residuals(start_points[0]) ** 2))
        value, z, status = min(ends, key=lambda end: end[0])
        if start_objective <= value:
            # No start improved on the given values (every path failed or went astray):
            # report the given values rather than something worse.
            value, z, status = start_objective, start_points[0], f"{status}; start kept"
        if not math.isfinite(value) or value >= 0.5 * FAILED_RESIDUAL ** 2:
            raise FitError("every start of the cycle fit ended in failed simulations; check the "
                           "string, the starting law values and the top speed")
        # d(value)/d(coordinate) at the answer: the value itself for a log coordinate, the
        # start's size for a relative one (standard errors are reported in the value's unit).
        answer = physical(z)
        self._unit_scale = {name: abs(answer[name]) if logarithmic[name] else scale[name]
                            for name in free}
        self._store(free, physical, z, residuals, jacobian, model_of, term_names,
                    statistic_names, curve_names, measured, spread, counts, base_values, law,
                    start)
        for name, coordinate_value, low, high in zip(free, z, z_lower, z_upper, strict=True):
            if min(coordinate_value - low, high - coordinate_value) <= 1e-6 * max(1.0,
                                                                                 high - low):
                # An active edge: the best value may lie beyond what was searched.
                self.warnings_.append(
                    f"{name} ended at the edge of the searched range ({answer[name]:.4g}: a "
                    f"factor {self.search_range:g} from its start {start[name]:.4g}, or its "
                    "declared bound); the misfit may fall further outside it: widen the "
                    "range (--search-range) unless that is the declared bound")
        self.objective_ = value
        self.start_objective_ = start_objective
        self.ipopt_status_ = status
        self.n_simulations_ = counter["simulations"]
        self.free_ = free
        self.targets_ = targets
        logger.info("cycle fit: %s, objective %.4g (start %.4g), %d simulations", self.values_,
                    value, start_objective, self.n_simulations_)
        return self

    def _with_damping(self, values: Mapping[str, float]) -> StringDescription:
        ratios = {damping_mode(k): v for k, v in values.items() if damping_mode(k) is not None}
        if not ratios:
            return self.string
        count = max(len(self.string.damping_ratios), max(ratios) + 1)
        updated = [ratios.get(i, self.string.damping_ratio(i)) for i in range(count)]
        return self.string.with_options(damping_ratios=tuple(updated))

    def _store(self, free, physical, z, residuals, jacobian, model_of, term_names,
               statistic_names, curve_names, measured, spread, counts, base_values, law,
               start) -> None:
        values = physical(z)
        r = residuals(z)
        model, stats = model_of(values)
        self.values_ = values
        self.params_ = {**base_values, **{k: v for k, v in values.items()
                                          if damping_mode(k) is None}}
        self.string_ = self._with_damping(values)
        self.law_ = law
        self.start_ = dict(start)
        n_stats = len(statistic_names)
        self.cycles_measured_ = dict(zip(statistic_names, measured[:n_stats].tolist(),
                                         strict=True))
        self.cycles_model_ = dict(zip(statistic_names, model[:n_stats].tolist(), strict=True))
        self.cycles_model_["n_cycles"] = stats.get("n_cycles", 0.0)
        self.torque_curve_ = None if not curve_names else {
            "names": curve_names, "measured": measured[n_stats:].tolist(),
            "model": model[n_stats:].tolist(), "spread": spread[n_stats:].tolist()}
        self.residuals_ = dict(zip(term_names, r.tolist(), strict=True))
        self.jacobian_ = jacobian(z)
        self._identifiability(free, values, term_names, n_stats, counts)

    def _identifiability(self, free: list[str], values: dict[str, float],
                         term_names: list[str], n_stats: int, counts: np.ndarray) -> None:
        jac = self.jacobian_
        self.warnings_: list[str] = list(getattr(self, "warnings_step_", []))
        # What carries each parameter: shares of its squared sensitivity; the torque-curve
        # bins are summed into one "torque_curve" entry.
        self.determined_by_ = {}
        for j, name in enumerate(free):
            squared = jac[:, j] ** 2
            total = float(squared.sum())
            shares: dict[str, float] = {}
            for k, term in enumerate(term_names):
                key = term if k < n_stats else "torque_curve"
                shares[key] = shares.get(key, 0.0) + (float(squared[k]) / total if total else 0)
            named = {k: round(v, 3) for k, v in sorted(shares.items(), key=lambda i: -i[1])
                     if v >= SHARE_NAMED}
            self.determined_by_[name] = named
        # Standard errors of the fit coordinates from the standard errors of the means.
        weighted = jac * np.sqrt(counts)[:, None]
        information = weighted.T @ weighted
        try:
            covariance = np.linalg.inv(information)
        except np.linalg.LinAlgError:
            covariance = np.full_like(information, math.inf)
        diagonal = np.diag(covariance)
        relative = np.sqrt(np.where(diagonal >= 0, diagonal, math.inf))
        with np.errstate(invalid="ignore", divide="ignore"):
            correlation = covariance / np.outer(relative, relative)
        self.correlation_ = pd.DataFrame(correlation, index=free, columns=free)
        self.relative_errors_ = dict(zip(free, relative.tolist(), strict=True))
        self.std_errors_ = {}
        for name, error in zip(free, relative, strict=True):
            self.std_errors_[name] = float(self._unit_scale[name] * error)
        self.determined_ = {}
        for j, name in enumerate(free):
            partners = [free[i] for i in range(len(free))
                        if i != j and abs(correlation[i, j]) > CORRELATED]
            ok = bool(relative[j] <= DETERMINED_REL_ERROR) and not partners
            self.determined_[name] = ok
            if not ok:
                pairs = ", ".join(f"{correlation[free.index(p), j]:+.3f} with {p}"
                                  for p in partners)
                reason = (f"correlated {pairs}" if partners
                          else f"relative standard error {relative[j]:.2g}")
                self.warnings_.append(
                    f"{name} is not separately determined by these statistics ({reason}): the "
                    "fit fixes a combination, not this value; fix it (--fix) or add a statistic "
                    "that moves it")

    # ------------------------------------------------------------------ output
    def _check_fitted(self) -> None:
        if not hasattr(self, "values_"):
            raise FitError("CycleFit is not fitted yet; call fit(targets) first")

    def summary(self) -> dict[str, Any]:
        """Plain-value summary (the ``--json`` of ``drillid calibrate --level cycles``)."""
        self._check_fitted()
        return {
            "level": "cycles",
            "parameters": dict(self.params_),
            "free": list(self.free_),
            "values": dict(self.values_),
            "start": dict(self.start_),
            "std_errors": dict(self.std_errors_),
            "determined": dict(self.determined_),
            "determined_by": {k: dict(v) for k, v in self.determined_by_.items()},
            "damping_ratios": list(self.string_.damping_ratios),
            "cycles": {"measured": dict(self.cycles_measured_), "model": dict(self.cycles_model_),
                       "omega_rad_s": self.targets_.omega_rad_s,
                       "source": self.targets_.source,
                       "stick_threshold_rad_s": self.targets_.threshold},
            "torque_curve": self.torque_curve_,
            "residuals": dict(self.residuals_),
            "objective": self.objective_,
            "start_objective": self.start_objective_,
            "n_simulations": self.n_simulations_,
            "dt_s": self.dt_,
            "step_rounds_s": list(self.step_rounds_),
            "ipopt_status": self.ipopt_status_,
            "starts": list(self.starts_),
            "warnings": list(self.warnings_),
        }
