"""Fit of the bit-rock law (Eq. 11-12 plus any effects) to measured torque, with Ipopt.

What is fitted
--------------
The law gives the torque on bit while the bit *slips*. During stick the bit does not turn, the
torque is whatever the twisted string applies (anything between zero and the break-away
torque) and the measured speed is sensor noise around zero, so stick samples carry no
information about the law and would bias it towards the string's static torque. They are
excluded, together with ``margin_s`` on each side of every stick phase (the acceleration
estimate smears across the corner) and any sample with a non-positive speed (Eq. 11 is defined
for w > 0). Samples flagged by the loader on a channel the law uses are excluded too. The
record is prepared so by :mod:`drillid.data.prepared` (:func:`~drillid.data.prepared.slip_mask`,
:func:`~drillid.data.prepared.prepare_data`).

Targets: ``"slip"`` fits every remaining sample; ``"mean_cycle"`` fits the slip part of the
phase-averaged cycle (:func:`drillid.data.mean_cycle`), the paper's "mean field data cycle".

Formulation
-----------
One NLP per fit, :class:`drillid.identify.problem.LawProblem` (shared with the diagnosis): one
sample's squared residual with its derivatives, mapped over all samples with the unknowns
shared, so 30 000 samples cost Ipopt iterations in compiled-graph evaluation, not Python loops;
the weights are the NLP's parameter, so the same solver serves every start and every bootstrap
replicate. Parameters are optimised in the fit coordinates of :mod:`drillid.identify.problem`
(the amplitudes ``-b0`` and ``-b0 b2`` replace ``b0`` and ``b2``), normalised by their typical
magnitudes; the speed smoothing is chosen from the record
(:mod:`drillid.identify.preprocessing`); the objective is the mean squared residual divided
by the mean squared torque; ``0 < b4 < b5`` is a constraint ``b5 - b4 >= 1e-3``. The Hessian
is Gauss-Newton by default, with one retry with the exact Hessian when it does not converge.
Several deterministic starts (the data-driven :meth:`LawFit.guess` and log-normal
perturbations of it with a fixed seed, :mod:`drillid.identify.start`) are solved; the lowest
objective wins.

``b1`` (steepness of the Coulomb term at zero speed) changes the torque only for
``|w| < ~3 / b1``: for the paper's ``b1 = 938`` that is below 0.003 rad/s, deep inside the stick
band that is excluded, so slip samples cannot determine it. It is fixed at its default unless
``fixed`` says otherwise (``fixed={}`` fits it and the identifiability check will flag it).

Uncertainty: see :mod:`drillid.identify.uncertainty` (HAC sandwich by default; circular block
bootstrap on request). Residuals are dominated by the correlated fluctuation eta, so the iid
formula would understate the errors several-fold.
"""

from __future__ import annotations

import logging
import math
import time as timer
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, Literal

import numpy as np
import pandas as pd

from drillid.data.load import Measurements
from drillid.data.prepared import PreparedData, prepare_data
from drillid.data.preprocess import mean_cycle, segment_cycles, segment_phases
from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.adequacy import check_fit_data
from drillid.identify.policy import (
    CONDITION_LIMIT,
    CORRELATION_LIMIT,
    determined_combinations,
    held_fixed,
    on_bound_report,
)
from drillid.identify.preprocessing import prepare_smoothed
from drillid.identify.problem import WARM_START_OPTIONS, LawProblem, LawSamples
from drillid.identify.start import least_squares_b0, perturbed_starts, starting_values
from drillid.identify.uncertainty import (
    CovarianceEstimate,
    bootstrap_covariance,
    correlation_from_covariance,
    hac_covariance,
)
from drillid.model.law import LAWS, BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["LawFit", "no_hysteresis"]

TIME, SPEED, TORQUE = "time_s", "bit_speed_rad_s", "torque_on_bit_Nm"
ACCELERATION = "bit_acceleration_rad_s2"


def no_hysteresis(values: Mapping[str, float], std_errors: Mapping[str, float],
                  on_bounds: Mapping[str, str] | None = None) -> str:
    """A sentence when the fit's hysteresis amplitude ``beta1`` is compatible with zero (within
    two standard errors, or on its lower bound), else ``""``: the record shows no loop the law
    can tell from the noise, and the law without it (``--law base``) is the model to fit."""
    if "beta1" not in values:
        return ""
    beta1 = float(values["beta1"])
    error = float(std_errors.get("beta1", math.nan))
    on_zero = (on_bounds or {}).get("beta1") == "lower"
    if not (on_zero or (math.isfinite(error) and beta1 <= 2.0 * error)):
        return ""
    spread = f" +/- {error:.2g}" if math.isfinite(error) else ""
    return (f"beta1 = {beta1:.3g}{spread} is compatible with zero: the record shows no "
            "hysteresis the law can tell from the noise, so beta1 and beta2 are undetermined; "
            "fit the law without it (--law base)")


class LawFit:
    """Least-squares fit of a bit-rock law to torque-on-bit samples, with Ipopt via CasADi.

    Parameters
    ----------
    law
        ``"paper"``, ``"base"`` (no hysteresis: the paper's law with ``beta1 = 0``) or a
        :class:`~drillid.model.law.BitRockLaw`.
    effects
        Extra effect names added to a named law.
    fixed
        Parameter values held fixed, by name. None (default) fixes ``b1`` at its default (see
        the module docstring); ``{}`` fits everything.
    bounds
        ``{name: (lower, upper)}`` replacing the declared bounds.
    starts
        Number of deterministic starts (the guess plus perturbations), or a list of starting
        value mappings.
    target
        ``"slip"`` (all slip samples) or ``"mean_cycle"`` (slip part of the mean cycle).
    uncertainty
        ``"hac"`` (Newey-West sandwich) or ``"block_bootstrap"``.
    bandwidth
        HAC bandwidth / bootstrap block length in samples; None for the documented rule.
    n_bootstrap
        Bootstrap replicates.
    lowpass_hz, acceleration_window_s, margin_s, stick_threshold_rad_s
        Data preparation, see :func:`drillid.data.prepared.prepare_data`.
    n_phase
        Phase bins of the mean cycle.
    max_iter, tol
        Ipopt settings.
    seed
        Seed of the start perturbations and of the bootstrap.
    progress
        Show progress bars (starts, bootstrap).
    screen_samples
        With more fitted samples than this, the starts are first solved on an evenly
        decimated subset of about this size and only the best is polished on all samples;
        0 solves every start on all samples.
    ipopt_options
        Extra Ipopt options (without the ``ipopt.`` prefix).
    hessian
        ``"gauss_newton"`` (default; measured 2-5 times fewer iterations here) or ``"exact"``.
    smoothing
        Speed smoothing and acceleration estimate: ``"auto"`` (default: chosen from the record
        by :func:`drillid.identify.preprocessing.select_smoothing`), a Savitzky-Golay window in
        seconds, or None (speed as given, acceleration over ``acceleration_window_s``).
    mask_turning_points
        Leave out the turning points of the bit speed where the record does not resolve the
        hysteresis switch (:func:`drillid.identify.preprocessing.turning_point_mask`): there the
        torque crosses between the branches while the acceleration is below what the record
        can tell from zero, and it is set by the string, as in stick.

    Attributes
    ----------
    params_ : dict
        Every law parameter (fitted and fixed), by name.
    std_errors_ : dict
        Standard errors (NaN for fixed parameters).
    covariance_, correlation_ : pandas.DataFrame
        Over the fitted parameters.
    fit_rmse_Nm_ : float
        RMS torque residual over the fitted samples [N m].
    residuals_ : numpy.ndarray
        Measured minus model torque at the fitted samples.
    n_samples_used_, n_samples_masked_ : int
        Samples fitted and samples left out of the record.
    ipopt_status_ : str
        Return status of the winning start.
    warnings_ : list of str
        Identifiability and quality warnings.
    starts_ : list of dict
        Every start: its values, status, objective.
    data_ : PreparedData
        The record as fitted.
    free_ : list of str
        Names of the fitted parameters.
    fit_names_ : list of str
        Names of the fit coordinates (``coulomb_Nm = -b0`` and ``speed_Nm = -b0 b2`` replace
        ``b0`` and ``b2``, see :mod:`drillid.identify.problem`).
    fit_values_, fit_std_errors_ : dict
        The fit coordinates and their standard errors.
    fit_correlation_ : pandas.DataFrame
        Correlation of the fit coordinates (where identifiability is judged).
    condition_number_ : float
        Of the normalised curvature in the fit coordinates.
    combinations_ : list of dict
        Undetermined directions of the log-parameters, named
        (:func:`drillid.identify.policy.determined_combinations`).
    on_bounds_ : dict
        ``{name: "lower" | "upper"}`` for parameters on a bound.
    problem_ : LawProblem
        The NLP as solved (its samples, scales and bounds), for posteriors and refits.
    z_ : numpy.ndarray
        The solution in the problem's normalised unknowns.
    smoothing_ : Smoothing
        The preprocessing used (:class:`drillid.identify.preprocessing.Smoothing`).
    """

    def __init__(
        self,
        law: str | BitRockLaw = "paper",
        effects: Sequence[str] = (),
        fixed: Mapping[str, float] | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        starts: int | Sequence[Mapping[str, float]] = 4,
        target: Literal["slip", "mean_cycle"] = "slip",
        uncertainty: Literal["hac", "block_bootstrap"] = "hac",
        bandwidth: int | None = None,
        n_bootstrap: int = 200,
        lowpass_hz: float | None = None,
        acceleration_window_s: float = 0.1,
        margin_s: float | None = None,
        stick_threshold_rad_s: float | None = None,
        n_phase: int = 200,
        max_iter: int = 500,
        tol: float = 1e-10,
        seed: int = 0,
        progress: bool = False,
        screen_samples: int = 3000,
        ipopt_options: Mapping[str, Any] | None = None,
        hessian: Literal["gauss_newton", "exact"] = "gauss_newton",
        smoothing: str | float | None = "auto",
        mask_turning_points: bool = True,
    ) -> None:
        self.law = law
        self.effects = effects
        self.fixed = fixed
        self.bounds = bounds
        self.starts = starts
        self.target = target
        self.uncertainty = uncertainty
        self.bandwidth = bandwidth
        self.n_bootstrap = n_bootstrap
        self.lowpass_hz = lowpass_hz
        self.acceleration_window_s = acceleration_window_s
        self.margin_s = margin_s
        self.stick_threshold_rad_s = stick_threshold_rad_s
        self.n_phase = n_phase
        self.max_iter = max_iter
        self.tol = tol
        self.seed = seed
        self.progress = progress
        self.screen_samples = screen_samples
        self.ipopt_options = ipopt_options
        self.hessian = hessian
        self.smoothing = smoothing
        self.mask_turning_points = mask_turning_points

    # ------------------------------------------------------------------ settings
    def _law(self) -> BitRockLaw:
        if isinstance(self.law, BitRockLaw):
            return self.law.with_effects(*[e for e in self.effects
                                           if e not in self.law.effect_names])
        if not isinstance(self.law, str):
            raise ConfigError(f"law must be 'paper', 'base' or a BitRockLaw, got {self.law!r}")
        return BitRockLaw.named(self.law, self.effects)

    def _settings(self, law: BitRockLaw) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
        names = law.parameters.names
        # The user's values only (validated here); fit() adds the effects' constants.
        fixed = {"b1": law.parameters["b1"].default} if self.fixed is None else dict(self.fixed)
        unknown = sorted((set(fixed) | set(self.bounds or {})) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown parameter(s) {', '.join(unknown)} in fixed/bounds; the law "
                f"{law.label} has {', '.join(names)}"
            )
        for name, value in fixed.items():
            law.parameters[name].check(value)
        bounds = {p.name: (p.lower, p.upper) for p in law.parameters}
        for name, pair in (self.bounds or {}).items():
            try:
                lower, upper = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"bounds for {name} must be (lower, upper), got {pair!r}"
                ) from None
            if not lower < upper:
                raise ConfigError(f"bounds for {name}: lower {lower} must be below upper {upper}")
            bounds[name] = (lower, upper)
        if "b4" in fixed and "b5" in fixed and not fixed["b4"] < fixed["b5"]:
            raise ConfigError(f"Eq. (11) needs 0 < b4 < b5; fixed b4 = {fixed['b4']}, "
                              f"b5 = {fixed['b5']}")
        if self.hessian not in ("gauss_newton", "exact"):
            raise ConfigError(f"hessian must be 'gauss_newton' or 'exact', got {self.hessian!r}")
        if self.target not in ("slip", "mean_cycle"):
            raise ConfigError(f"target must be 'slip' or 'mean_cycle', got {self.target!r}")
        if self.uncertainty not in ("hac", "block_bootstrap"):
            raise ConfigError(
                f"uncertainty must be 'hac' or 'block_bootstrap', got {self.uncertainty!r}"
            )
        if self.target == "mean_cycle" and law.channels:
            raise ConfigError(
                f"target='mean_cycle' averages speed, acceleration and torque only, but the law "
                f"needs channel(s) {', '.join(law.channels)}; use target='slip'"
            )
        if len(fixed) == len(names):
            raise ConfigError("every parameter is fixed: nothing to fit")
        return fixed, bounds

    # ------------------------------------------------------------------ guess
    def guess(self, data: Measurements | pd.DataFrame | PreparedData) -> dict[str, float]:
        """Data-driven starting values (:func:`drillid.identify.start.starting_values` with
        this fit's ``fixed``)."""
        law = self._law()
        prepared = data if isinstance(data, PreparedData) else self._prepare(law, data)
        used = prepared.used
        if used.sum() < 10:
            raise DataError(
                f"only {int(used.sum())} samples are in slip and usable; the law cannot be "
                "fitted (check the stick threshold, the masks, or use a longer record)"
            )
        fixed = held_fixed(law, prepared.frame[used], self.fixed)
        return starting_values(law, prepared, fixed)

    def _prepare(self, law: BitRockLaw, data, mask=None) -> PreparedData:
        """The record prepared as the fit sees it (the fitted smoothing when fitted)."""
        smoothing = self.smoothing
        if hasattr(self, "smoothing_") and self.smoothing_.window_s is not None:
            smoothing = self.smoothing_.window_s
        elif smoothing == "auto":
            # Before fit() (guess on raw data) there is no choice yet and making one needs fits:
            # the speed as given, as in any preparation without smoothing.
            smoothing = None
        prepared, _ = prepare_smoothed(
            data, law, {}, smoothing, lowpass_hz=self.lowpass_hz,
            acceleration_window_s=self.acceleration_window_s, margin_s=self.margin_s,
            stick_threshold_rad_s=self.stick_threshold_rad_s, mask=mask,
        )
        return prepared

    # ------------------------------------------------------------------ targets
    def _target_arrays(self, prepared: PreparedData) -> dict[str, Any]:
        used = prepared.used
        if self.target == "slip":
            positions = np.flatnonzero(used)
            return {"w": prepared.speed[used], "a": prepared.acceleration[used],
                    "t": prepared.time[used], "T": prepared.torque[used],
                    "channels": {c: v[used] for c, v in prepared.channels.items()},
                    "positions": positions, "n_grid": np.array(prepared.time.size)}
        frame = pd.DataFrame({TIME: prepared.time, SPEED: prepared.speed,
                              TORQUE: prepared.torque})
        phases = segment_phases(prepared.speed, prepared.threshold_rad_s,
                                sample_rate_hz=prepared.sample_rate_hz)
        cycles = segment_cycles(prepared.time, prepared.speed, phases)
        if len(cycles) < 2:
            raise DataError(
                f"target='mean_cycle' needs at least 2 complete stick-slip cycles, found "
                f"{len(cycles)}; use target='slip' or a longer record"
            )
        # Cycles with flagged samples are left out of the average (the mean cycle's rule).
        usable = prepared.valid
        cycle = mean_cycle(frame, cycles, self.n_phase, valid=usable,
                           acceleration=prepared.acceleration)
        keep = (cycle["part"].to_numpy() == "slip") & (
            cycle[f"{SPEED}_mean"].to_numpy() > prepared.threshold_rad_s)
        positions = np.flatnonzero(keep)
        self.mean_cycle_ = cycle
        return {"w": cycle[f"{SPEED}_mean"].to_numpy()[keep],
                "a": cycle[f"{ACCELERATION}_mean"].to_numpy()[keep],
                "t": cycle[TIME].to_numpy()[keep], "T": cycle[f"{TORQUE}_mean"].to_numpy()[keep],
                "channels": {}, "positions": positions,
                "n_grid": np.array(len(cycle))}

    # ------------------------------------------------------------------ NLP
    def _solve_options(self, hessian: str) -> dict[str, Any]:
        # Gauss-Newton either converges in tens of iterations or crawls (then the exact
        # Hessian takes over), so its budget is capped.
        budget = self.max_iter if hessian == "exact" else min(self.max_iter, 100)
        return {"max_iter": int(budget), **(self.ipopt_options or {})}

    def _problem(self, law: BitRockLaw, samples: LawSamples, fixed: dict[str, float],
                 bounds: dict[str, tuple[float, float]], start: Mapping[str, float],
                 torque_scale: float) -> LawProblem:
        return LawProblem(
            law, samples, fixed, scale_values=start, scaling="start", bounds=bounds,
            torque_scale=torque_scale, hessian=self.hessian, name="lawfit",
            # The bounds are wide and rarely active, so a small initial barrier parameter
            # costs nothing and saves most iterations (measured: 15-25 instead of about 50).
            ipopt_options={"tol": float(self.tol), "acceptable_tol": 1e-7, "mu_init": 1e-6},
        )

    # ------------------------------------------------------------------ fitting
    def fit(self, data: Measurements | pd.DataFrame, mask: np.ndarray | None = None) -> LawFit:
        """Fit the law; returns self.

        Parameters
        ----------
        data
            :class:`~drillid.data.Measurements` (masks from the loader are honoured) or a
            DataFrame with ``time_s``, ``bit_speed_rad_s``, ``torque_on_bit_Nm``, the law's
            channels, and optionally ``bit_acceleration_rad_s2``.
        mask
            Extra samples to leave out (False) on top of the stick/flag mask.
        """
        started = timer.perf_counter()
        law = self._law()
        _, bounds = self._settings(law)
        first_look = prepare_data(data, law.channels, lowpass_hz=self.lowpass_hz,
                                  acceleration_window_s=self.acceleration_window_s,
                                  margin_s=self.margin_s,
                                  stick_threshold_rad_s=self.stick_threshold_rad_s, mask=mask)
        if first_look.used.sum() < 10:
            raise DataError(
                f"only {int(first_look.used.sum())} samples are in slip and usable; the law "
                "cannot be fitted (check the stick threshold, the masks, or use a longer record)"
            )
        # One rule for every fit: b1 and the effects' data constants are held.
        fixed = held_fixed(law, first_look.frame[first_look.used], self.fixed)
        if len(fixed) == len(law.parameters.names):
            raise ConfigError("every parameter is fixed: nothing to fit")
        used = first_look.used
        data_warnings = check_fit_data(first_look.speed[used], first_look.torque[used],
                                       first_look.time[used],
                                       acceleration=first_look.acceleration[used],
                                       # Effects may explain what speed does not.
                                       refuse_speed_independent=tuple(law.effect_names) in set(
                                           LAWS.values()))
        prepared, smoothing = prepare_smoothed(
            data, law, fixed, self.smoothing, lowpass_hz=self.lowpass_hz,
            acceleration_window_s=self.acceleration_window_s, margin_s=self.margin_s,
            stick_threshold_rad_s=self.stick_threshold_rad_s, mask=mask, raw=first_look,
            mask_turning_points=self.mask_turning_points,
        )
        self.smoothing_ = smoothing
        self.law_ = law
        self.data_ = prepared
        start_values = self._start_list(law, prepared, fixed, bounds)
        arrays = self._target_arrays(prepared)
        n = arrays["w"].size
        names = law.parameters.names
        free = [i for i, name in enumerate(names) if name not in fixed]
        if n <= 2 * len(free):
            raise DataError(
                f"{n} fitted samples cannot determine {len(free)} parameters; use a longer "
                "record, target='slip', or fix parameters"
            )
        torque_scale = float(np.sqrt(np.mean(arrays["T"] ** 2)))
        if not torque_scale > 0:
            raise DataError("the measured torque is zero at every fitted sample")
        samples = LawSamples(arrays["w"], arrays["a"], arrays["t"], arrays["T"],
                             arrays["channels"])
        first = start_values[0]
        build_started = timer.perf_counter()
        problem = self._problem(law, samples, fixed, bounds, first, torque_scale)
        problem.solver(options=self._solve_options(self.hessian))
        build_seconds = timer.perf_counter() - build_started

        self_free = problem.free_names
        screen = self._screen_stride(n)
        records: list[dict[str, Any]] = []
        ipopt_seconds = evaluation_seconds = 0.0

        def solve(core: LawProblem, z0: np.ndarray, hessian: str | None = None,
                  warm: bool = False) -> dict[str, Any]:
            nonlocal ipopt_seconds, evaluation_seconds
            hessian = hessian or self.hessian
            # The user's ipopt_options (in _solve_options) win over the warm start's.
            options = {**(WARM_START_OPTIONS if warm else {}), **self._solve_options(hessian)}
            solution = core.solve(z0, hessian=hessian, options=options)
            ipopt_seconds += solution.seconds
            evaluation_seconds += solution.evaluation_seconds
            return {"status": solution.status, "objective": solution.objective,
                    "iterations": solution.iterations, "z": solution.z,
                    "success": solution.success}

        def finals(z: np.ndarray) -> dict[str, float]:
            return dict(zip(self_free, problem.physical(z).tolist(), strict=True))

        if screen > 1:
            # Screening: every start is solved on every `screen`-th sample (neighbouring
            # samples are nearly equal at these rates, so the optimum barely moves), then the
            # best is polished on all samples. This keeps several starts affordable. The
            # subset keeps the full record's torque unit and scales, so z means the same.
            screening = self._problem(law, samples.every(screen), fixed, bounds, first,
                                      torque_scale)
        else:
            screening = problem
        iterator = start_values
        if self.progress and len(start_values) > 1:
            from tqdm import tqdm

            iterator = tqdm(start_values, desc="law fit starts", unit="start")
        for index, values in enumerate(iterator):
            z0 = screening.z_of(values)
            record = solve(screening, z0)
            if not record["success"] and self.hessian != "exact":
                # Gauss-Newton can crawl along a valley that ends on a bound (measured on the
                # lab rig: b4 -> 0, b5 -> 5); the exact Hessian then converges. Retry once.
                retry = solve(screening, z0, "exact")
                retry["retried_exact_hessian"] = True
                record = retry if retry["success"] or not record["success"] else record
            record.update(start=index, values=dict(values), stage="screen" if screen > 1
                          else "full", final=finals(record["z"]))
            records.append(record)
        good = [r for r in records if r["success"]]
        if good and screen > 1:
            chosen = min(good, key=lambda r: r["objective"])
            polished = solve(problem, chosen["z"])
            if not polished["success"] and self.hessian != "exact":
                polished = solve(problem, chosen["z"], "exact")
                polished["retried_exact_hessian"] = True
            start_objective = problem.objective(np.clip(chosen["z"], problem.lower, problem.upper))
            if not polished["success"] or polished["objective"] > start_objective * (1 + 1e-6):
                # The polish ended above its start: Ipopt's default bound push (1e-2) moved a
                # parameter resting on its bound (beta2 at 500, the switch a step) far enough
                # to lose the screened optimum; on a 600-s twin it ended 12 times higher, with
                # b2 = b3 = beta1 = 0, reporting success. Again as the warm start it is (push
                # 1e-8), with the exact Hessian if that fails too; the best success is kept.
                retries = [solve(problem, chosen["z"], warm=True)]
                if not retries[0]["success"] and self.hessian != "exact":
                    retries.append(solve(problem, chosen["z"], "exact", warm=True))
                for retry in retries:
                    retry["retried_warm_start"] = True
                candidates = [r for r in [polished, *retries] if r["success"]]
                if candidates:
                    polished = min(candidates, key=lambda r: r["objective"])
                if not candidates or polished["objective"] > start_objective * (1 + 1e-6):
                    # Every polish ended above the screened optimum (measured on a smoothed
                    # full-stick twin of the independent generator: 5 times higher, the speed
                    # term switched off): a fit never ends worse than its start, so the screened
                    # optimum, converged on every screen-th sample, is the answer.
                    polished = {"status": "Solve_Succeeded", "objective": start_objective,
                                "iterations": 0, "success": True,
                                "z": np.clip(chosen["z"], problem.lower, problem.upper),
                                "kept_screened_optimum": True}
            polished.update(start=chosen["start"], values=chosen["values"], stage="full",
                            final=finals(polished["z"]))
            records.append(polished)
            good = [polished] if polished["success"] else []
        self.starts_ = [{k: v for k, v in r.items() if k != "z"} for r in records]
        if not good:
            statuses = ", ".join(sorted({r["status"] for r in records}))
            raise FitError(
                f"Ipopt did not converge from any of {len(records)} start(s) (return status: "
                f"{statuses}; max_iter = {self.max_iter}). Hints: raise max_iter; check the "
                "units of torque and speed (the fit works in normalised units, so a wrong "
                "unit shows up as a bad shape, not a bad scale); narrow the bounds or give "
                "starts closer to the data; fix poorly determined parameters (fixed={...}), "
                "e.g. beta2 when the accelerations are large, or use law='base'"
            )
        best = min(good, key=lambda r: r["objective"])
        z_hat = best["z"]
        params = problem.values_of(z_hat)
        self.params_ = params
        self.problem_ = problem
        self.z_ = np.asarray(z_hat, dtype=float)
        self.free_ = list(self_free)
        self.fixed_ = dict(fixed)
        self.ipopt_status_ = best["status"]
        self.objective_ = best["objective"]
        self.ipopt_seconds_ = ipopt_seconds
        self.evaluation_seconds_ = evaluation_seconds
        self.build_seconds_ = build_seconds
        self.torque_scale_Nm_ = torque_scale

        residual = problem.residual(z_hat) * torque_scale
        jacobian_z = problem.jacobian(z_hat) * torque_scale
        # d model / d fit coordinate u (coulomb_Nm, speed_Nm, b3, ...); the covariance is
        # estimated there, where the curvature is well conditioned, and carried to the
        # paper's parameters by the delta method.
        jacobian = jacobian_z / problem.scales[None, :]
        self.fit_names_ = list(problem.fit_names)
        self.residuals_ = residual
        self.fit_rmse_Nm_ = float(np.sqrt(np.mean(residual**2)))
        self.n_samples_used_ = int(n) if self.target == "slip" else int(prepared.used.sum())
        self.n_samples_masked_ = int(prepared.time.size - prepared.used.sum())
        self.n_target_points_ = int(n)
        self.positions_ = arrays["positions"]
        self.n_grid_ = int(arrays["n_grid"])
        self.jacobian_ = jacobian

        # A parameter the model does not depend on at any fitted sample (beta2 once the turning
        # points are out: the switch is a step on every sample kept, its column of the Jacobian
        # is zero, and Ipopt's barrier leaves it in the middle of its range) is held where it is
        # for the uncertainty: it has no standard error, and a zero column would make the
        # curvature singular.
        norms = np.linalg.norm(jacobian_z, axis=0)
        self.held_flat_ = [name for k, name in enumerate(problem.fit_names)
                           if norms[k] <= 1e-9 * max(float(np.max(norms)), 1e-300)]
        kept = [k for k, name in enumerate(problem.fit_names) if name not in self.held_flat_]
        covariance = self._covariance(problem, arrays, jacobian[:, kept], residual, z_hat)
        if len(kept) < len(problem.fit_names):
            full = np.zeros((len(problem.fit_names),) * 2)
            full[np.ix_(kept, kept)] = np.asarray(covariance.covariance, dtype=float)
            covariance = replace(covariance, covariance=full)
        self.uncertainty_ = covariance
        fit_covariance = np.asarray(covariance.covariance, dtype=float)
        gradient = problem.parameter_jacobian(z_hat)
        paper_covariance = gradient @ fit_covariance @ gradient.T
        labels = self.free_
        self.fit_values_ = dict(zip(self.fit_names_, (z_hat * problem.scales).tolist(),
                                    strict=True))
        fit_errors = np.sqrt(np.clip(np.diag(fit_covariance), 0.0, None))
        self.fit_std_errors_ = dict(zip(self.fit_names_, fit_errors.tolist(), strict=True))
        self.fit_correlation_ = pd.DataFrame(correlation_from_covariance(fit_covariance),
                                             index=self.fit_names_, columns=self.fit_names_)
        self.covariance_ = pd.DataFrame(paper_covariance, index=labels, columns=labels)
        self.correlation_ = pd.DataFrame(correlation_from_covariance(paper_covariance),
                                         index=labels, columns=labels)
        errors = np.sqrt(np.clip(np.diag(paper_covariance), 0.0, None))
        self.std_errors_ = {name: math.nan for name in names}
        for j, name in enumerate(labels):
            self.std_errors_[name] = (math.nan if name in self.held_flat_
                                      else float(errors[j]))
        self.combinations_ = determined_combinations(paper_covariance, labels, params)
        self.on_bounds_ = on_bound_report(params, labels, law, bounds)
        self.warnings_ = list(data_warnings) + self._identifiability(jacobian_z[:, kept],
                                                                     bounds, covariance, kept)
        for warning in self.warnings_:
            logger.warning("law fit: %s", warning)
        self.wall_seconds_ = timer.perf_counter() - started
        logger.info("law fit %s: %s, rmse %.4g N m, %d samples, %s, %.2f s (Ipopt %.2f s)",
                    law.label, params, self.fit_rmse_Nm_, n, self.ipopt_status_,
                    self.wall_seconds_, ipopt_seconds)
        return self

    def _screen_stride(self, n: int) -> int:
        if self.screen_samples is None or self.screen_samples <= 0:
            return 1
        return max(1, int(math.ceil(n / self.screen_samples)))

    def _start_list(self, law: BitRockLaw, prepared: PreparedData, fixed: dict[str, float],
                    bounds: dict[str, tuple[float, float]]) -> list[dict[str, float]]:
        names = law.parameters.names
        if not isinstance(self.starts, int):
            starts = []
            for given in self.starts:
                unknown = sorted(set(given) - set(names))
                if unknown:
                    raise ConfigError(f"start values name unknown parameter(s) {unknown}")
                values = {**self.guess(prepared), **dict(given), **fixed}
                if "b0" not in given and "b0" not in fixed:
                    values["b0"] = least_squares_b0(law, prepared, values)
                starts.append(values)
            if not starts:
                raise ConfigError("starts is an empty list; give at least one start")
            return starts
        if self.starts < 1:
            raise ConfigError(f"starts must be at least 1, got {self.starts}")
        first = self.guess(prepared)
        first = {n: float(np.clip(v, *bounds[n])) for n, v in first.items()}
        return [first, *perturbed_starts(law, prepared, first, fixed, bounds, self.starts - 1,
                                         self.seed)]

    def _covariance(self, problem: LawProblem, arrays: dict[str, Any], jacobian: np.ndarray,
                    residual: np.ndarray, z_hat: np.ndarray) -> CovarianceEstimate:
        positions, n_grid = arrays["positions"], int(arrays["n_grid"])
        if self.uncertainty == "hac":
            return hac_covariance(jacobian, residual, positions, n_grid=n_grid,
                                  bandwidth=self.bandwidth)
        options = self._solve_options(self.hessian)

        def refit(weights: np.ndarray) -> np.ndarray | None:
            if weights.sum() <= 0:
                return None
            # A replicate is the same problem with resampled weights: no new NLP.
            solution = problem.solve(z_hat, weights, options=options)
            if not solution.success:
                return None
            return np.asarray(solution.z, dtype=float) * problem.scales

        scores = residual[:, None] * jacobian
        return bootstrap_covariance(refit, residual, positions, n_grid,
                                    n_replicates=self.n_bootstrap, block=self.bandwidth,
                                    scores=scores, seed=self.seed, progress=self.progress)

    def _flat_warning(self, name: str) -> str:
        """Why ``name`` is held: the fit does not depend on it at any sample it keeps."""
        value = self.params_[name]
        if name != "beta2":
            return (f"{name} = {value:.6g} changes the fit at no sample it keeps: it is held "
                    "there, with no standard error")
        used = self.data_.used
        smallest = float(np.min(np.abs(self.data_.acceleration[used]))) if used.any() else 0.0
        # tanh(beta2 |a|) >= 0.999 on every kept sample from beta2 = atanh(0.999) / min |a| up.
        floor = f"about {math.atanh(0.999) / smallest:.3g}" if smallest > 0 else "any value"
        return (f"beta2 = {value:.6g} changes the fit at no sample it keeps: the switch is "
                "sharper than the record resolves (its turning points are left out, see the "
                f"preprocessing), and any beta2 from {floor} up fits as well; the torque curve "
                "does not depend on it")

    def _identifiability(self, jacobian_z: np.ndarray, bounds, covariance,
                         kept: Sequence[int] | None = None) -> list[str]:
        """Warnings in the fit coordinates (well conditioned), combinations named in words;
        ``kept`` the fit coordinates ``jacobian_z`` has (those not held at a bound)."""
        warnings: list[str] = []
        kept = list(range(len(self.fit_names_))) if kept is None else list(kept)
        names = [self.fit_names_[k] for k in kept]
        free = [self.free_[k] for k in kept]
        if self.ipopt_status_ != "Solve_Succeeded":
            warnings.append(f"Ipopt stopped with {self.ipopt_status_}, not a full convergence")
        # Curvature in normalised fit coordinates (each relative to its typical magnitude).
        curvature = jacobian_z.T @ jacobian_z
        eigenvalues, eigenvectors = np.linalg.eigh(curvature)
        largest = float(eigenvalues[-1])
        smallest = float(max(eigenvalues[0], 0.0))
        condition = largest / smallest if smallest > 0 else math.inf
        self.condition_number_ = condition
        if condition > CONDITION_LIMIT:
            direction = eigenvectors[:, 0]
            order = np.argsort(-np.abs(direction))[:3]
            involved = ", ".join(f"{names[i]} ({direction[i]:+.2f})" for i in order
                                 if abs(direction[i]) > 0.1)
            warnings.append(
                f"near-singular curvature (condition number {condition:.2g}): the data barely "
                f"constrain the combination {involved}; fix one of them"
            )
        for combination in self.combinations_:
            warnings.append(combination["text"])
        correlation = correlation_from_covariance(
            np.asarray(covariance.covariance, dtype=float)[np.ix_(kept, kept)])
        named = {name for c in self.combinations_ for name in c["parameters"]}
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                if abs(correlation[i, j]) > CORRELATION_LIMIT and not (
                        {free[i], free[j]} <= named):
                    warnings.append(
                        f"{names[i]} and {names[j]} are correlated at {correlation[i, j]:+.4f}: "
                        "the data cannot tell them apart; fix one or use richer data"
                    )
        for name in self.held_flat_:
            warnings.append(self._flat_warning(name))
        for name, side in self.on_bounds_.items():
            if name in self.held_flat_:
                continue
            lower, upper = bounds[name]
            warnings.append(f"{name} = {self.params_[name]:.6g} sits on its {side} bound "
                            f"[{lower:g}, {upper:g}]; its standard error is not meaningful")
        hysteresis = no_hysteresis(self.params_, self.std_errors_, self.on_bounds_)
        if hysteresis:
            warnings.append(hysteresis)
        if covariance.n_effective < 10 * len(names):
            warnings.append(
                f"only about {covariance.n_effective:.0f} effectively independent samples for "
                f"{len(names)} parameters (residual correlation time "
                f"{covariance.details.get('tau_samples', float('nan')):.0f} samples): the "
                "standard errors are themselves uncertain; use a longer record"
            )
        return warnings

    # ------------------------------------------------------------------ use
    def _check_fitted(self) -> None:
        if not hasattr(self, "params_"):
            raise FitError("this LawFit is not fitted yet; call fit(data) first")

    def predict(
        self,
        speed: np.ndarray | Measurements | pd.DataFrame | None = None,
        acceleration: np.ndarray | float = 0.0,
        time: np.ndarray | float = 0.0,
        channels: Mapping[str, Any] | None = None,
    ) -> np.ndarray:
        """Torque on bit [N m] of the fitted law.

        ``predict()`` gives it on every sample of the fitted record; ``predict(data)`` on
        another record (prepared the same way); ``predict(speed, acceleration, ...)`` on arrays.
        """
        self._check_fitted()
        law = self.law_
        if speed is None or isinstance(speed, Measurements | pd.DataFrame):
            prepared = self.data_ if speed is None else self._prepare(law, speed)
            return law.evaluate(prepared.speed, prepared.acceleration, self.params_,
                                prepared.time, prepared.channels)
        return law.evaluate(speed, acceleration, self.params_, time, channels)

    def eta(self) -> np.ndarray:
        """Experimental fluctuation ``T / T_law - 1`` (Eq. 14) on the fitted record.

        NaN where the sample is not fitted (stick, flagged): the law does not set the torque
        there.
        """
        self._check_fitted()
        model = self.predict()
        eta = np.full(model.size, np.nan)
        used = self.data_.used
        eta[used] = self.data_.torque[used] / model[used] - 1.0
        return eta

    def summary(self) -> dict[str, Any]:
        """Plain-value summary (for JSON and parameter-file metadata)."""
        self._check_fitted()
        return {
            "law": self.law_.label,
            "effects": self.law_.effect_names,
            "target": self.target,
            "parameters": dict(self.params_),
            "std_errors": dict(self.std_errors_),
            "fixed": dict(self.fixed_),
            "fit_rmse_Nm": self.fit_rmse_Nm_,
            "n_samples_used": self.n_samples_used_,
            "n_samples_masked": self.n_samples_masked_,
            "masked_reasons": dict(self.data_.reasons),
            "ipopt_status": self.ipopt_status_,
            "uncertainty": self.uncertainty_.method,
            "bandwidth_samples": self.uncertainty_.bandwidth,
            "n_effective": self.uncertainty_.n_effective,
            "correlation": {r: dict(row) for r, row in self.correlation_.iterrows()},
            "fit_coordinates": dict(self.fit_values_),
            "fit_std_errors": dict(self.fit_std_errors_),
            "fit_correlation": {r: dict(row) for r, row in self.fit_correlation_.iterrows()},
            "condition_number": self.condition_number_,
            "undetermined": [dict(c) for c in self.combinations_],
            "on_bounds": dict(self.on_bounds_),
            "preprocessing": self.smoothing_.to_dict(),
            "warnings": list(self.warnings_),
            "starts": [{"status": s["status"], "objective": s["objective"],
                        "iterations": s["iterations"]} for s in self.starts_],
            "wall_seconds": self.wall_seconds_,
            "ipopt_seconds": self.ipopt_seconds_,
            "nlp_evaluation_seconds": self.evaluation_seconds_,
        }
