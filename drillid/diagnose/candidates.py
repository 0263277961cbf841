"""Which effects to try, how each is scored, and whether the data can identify it.

:class:`Diagnosis` is the estimator behind ``drillid diagnose``: it fits the starting law to
the record, adds every applicable effect in turn, refits with Ipopt, scores each model by
blocked cross-validation (:mod:`drillid.diagnose.crossval`) and checks identifiability.

Applicability (:func:`applicable_effects`)
------------------------------------------
An effect is offered when it is not in the model yet, is law-level, and the record has every
column it ``requires``. ``rock_drift`` (time) is not offered next to ``rock_drift_depth`` when
the depth channel is a linear function of time (correlation above :data:`SAME_COORDINATE`):
the two are then the same model, and depth is the physical coordinate of rock strength.
Dynamic-level effects (``top_drive``) change the string's drive, not the law: the law-level
fit is blind to them by construction. They are scored when the diagnosis is given the string
that made the record (``string=``, ``--string``), on simulations of the string over the record
(:mod:`drillid.diagnose.dynamic`: the slow bit speed per block, with the same significance rule);
without a string they are reported as *not scored*.

Identifiability (:func:`identifiability`)
-----------------------------------------
Evaluated on the fit with the effect over the whole record. An effect is **not identifiable**
from these data when any of these holds (the explanation says which):

* a parameter of the effect correlates above :data:`CORRELATION_LIMIT` = 0.99 with the
  other parameters: the multiple correlation ``R`` of its column of the Jacobian ``J`` (the
  torque's sensitivity to it) with the columns of all other parameters. ``R > 0.99`` means the
  curvature ``J^T J`` is near-singular *along the effect's parameter* (``1 - R^2`` is the
  Schur complement relative to its diagonal): some change of the law's own parameters
  reproduces the effect. This does not depend on the noise level, only on the shapes, and
  degeneracies among the base law's own parameters (e.g. ``b0`` and ``b2`` when ``b4 -> 0``)
  do not count against the effect. A parameter whose sensitivity is below
  :data:`SENSITIVITY_FLOOR` of the effect's largest (the sharpness of a switch saturated on
  every sample, for instance) is listed as *undetermined* and left out of this test; when every
  parameter is so, the effect is not identifiable;
* a parameter of the effect sits on a bound (the effect is switched off, or wants to be larger
  than physics allows);
* its strength is indistinguishable from zero: for every effect parameter whose range contains
  zero (the effect's "off" value), ``|value| < 2 x`` its delete-a-block jackknife standard
  error over the folds (which includes the residual autocorrelation).

The effect's ``confounded_with`` text is quoted in every explanation.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.load import Measurements
from drillid.diagnose.crossval import (
    DEFAULT_FOLDS,
    GAP_CORRELATION_TIMES,
    IMPROVEMENT_THRESHOLD,
    MIN_GAP_S,
    CVScore,
    Fold,
    block_folds,
    compare_scores,
    correlation_time,
    cross_validate,
    required_folds,
)
from drillid.diagnose.fitting import (
    FitOutcome,
    WeightedLawProblem,
    default_fixed,
)
from drillid.errors import ConfigError, DataError, DrillidError, FitError
from drillid.identify.lawfit import PreparedData, prepare_data, starting_values
from drillid.model.effects import available_effects, get_effect
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["CORRELATION_LIMIT", "Diagnosis", "applicable_effects", "identifiability"]

#: Correlation above which two parameters are reported as not separable.
CORRELATION_LIMIT = 0.99
#: A parameter whose torque sensitivity (normalised units) is below this fraction of the
#: effect's largest is "undetermined by these data" and left out of the correlation test.
SENSITIVITY_FLOOR = 1e-3
#: Condition number of the normalised curvature above which a fit is near-singular.
CONDITION_LIMIT = 1e10
#: |corr(depth, time)| above which depth and time are the same coordinate.
SAME_COORDINATE = 0.999
#: Strength below this many jackknife standard errors is indistinguishable from zero.
ZERO_SIGMAS = 2.0
#: Default rate the usable samples are thinned to before fitting [Hz].
FIT_RATE_HZ = 25.0


def _columns_of(data: Measurements | pd.DataFrame) -> pd.DataFrame:
    if isinstance(data, Measurements):
        return data.frame
    if isinstance(data, pd.DataFrame):
        return data
    raise DataError(
        f"expected drillid.data.Measurements or a pandas DataFrame, got {type(data).__name__}; "
        "load files with drillid.data.load_measurements"
    )


def applicable_effects(law: BitRockLaw, data: Measurements | pd.DataFrame,
                       effects: Sequence[str] | None = None,
                       dynamic: bool = False) -> tuple[list[str], dict[str, str]]:
    """Effects the diagnosis may add to ``law`` on ``data``, and why the others are not tried.

    Parameters
    ----------
    law
        The current model.
    data
        The record (its columns decide).
    effects
        Restrict to these names (each must exist; a missing column is then an error, since the
        user asked for it explicitly). None: every registered effect.
    dynamic
        Offer dynamic-level effects too (the caller can simulate the string).

    Returns
    -------
    (offered, skipped)
        Names to score, and ``{name: reason}`` for the rest.
    """
    frame = _columns_of(data)
    explicit = effects is not None
    names = list(effects) if explicit else available_effects()
    offered: list[str] = []
    skipped: dict[str, str] = {}
    for name in names:
        effect = get_effect(name)  # clear error for an unknown name
        if name in law.effect_names:
            skipped[name] = "already in the model"
            continue
        missing = [c for c in effect.requires if c not in frame.columns]
        if missing:
            if explicit:
                raise DataError(
                    f"effect {name!r} needs column(s) {', '.join(missing)}, which the data lacks "
                    f"(it has: {', '.join(map(str, frame.columns))}); map them with --columns "
                    "or leave the effect out of --effects"
                )
            skipped[name] = f"the data has no {', '.join(missing)} column"
            continue
        if effect.level == "dynamic" and not dynamic:
            skipped[name] = (
                "dynamic-level effect (changes the string's drive, not the bit-rock law): the "
                "law-level fit is blind to it; give the string that made the record (--string "
                "FILE, or string= in Python) to score it on simulations"
            )
            continue
        offered.append(name)
    if "rock_drift" in offered and "rock_drift_depth" in offered and "depth_m" in frame:
        depth = frame["depth_m"].to_numpy(dtype=float)
        time = frame["time_s"].to_numpy(dtype=float)
        finite = np.isfinite(depth) & np.isfinite(time)
        spread = np.std(depth[finite]) if finite.any() else 0.0
        correlation = (float(np.corrcoef(depth[finite], time[finite])[0, 1])
                       if spread > 0 else 1.0)
        if abs(correlation) > SAME_COORDINATE:
            offered.remove("rock_drift")
            skipped["rock_drift"] = (
                f"depth is linear in time on this record (correlation {correlation:.4f}), so "
                "rock_drift and rock_drift_depth are the same model; only the depth variant is "
                "offered (depth is the physical coordinate of rock strength)"
            )
    return offered, skipped


def identifiability(problem: WeightedLawProblem, score: CVScore, effect_name: str,
                    improvement: float) -> tuple[bool, list[str], dict[str, Any]]:
    """Identifiability checks of ``effect_name`` on its full fit (module docstring).

    Returns
    -------
    (identifiable, reasons, details)
    """
    effect = get_effect(effect_name)
    prefix = effect.parameter_prefix()
    own = [prefix + p.name for p in effect.parameters if p.name not in effect.fixed]
    free = problem.free_names
    jacobian = problem.jacobian(score.full.z)
    reasons: list[str] = []
    details: dict[str, Any] = {"multiple_correlation": {}, "correlations": {},
                               "jackknife_std": {}}
    covariance = np.linalg.pinv(jacobian.T @ jacobian)
    scale = np.sqrt(np.clip(np.diag(covariance), 1e-300, None))
    correlation = covariance / np.outer(scale, scale)
    # Sensitivities in normalised units are comparable between the effect's parameters. A
    # parameter with (almost) none, such as the sharpness beta2 of a switch that is saturated on
    # every sample, is undetermined by these data but says nothing about whether the effect's
    # strength is: it is reported and left out of the test, unless every parameter is so.
    norms = {name: float(np.linalg.norm(jacobian[:, free.index(name)])) for name in own}
    largest = max(norms.values(), default=0.0)
    sensitive = [n for n in own if norms[n] > SENSITIVITY_FLOOR * largest]
    details["undetermined"] = [n for n in own if n not in sensitive]
    if not sensitive:
        reasons.append("the torque does not depend on any of its parameters on these data")
    for name in details["undetermined"]:
        details["correlations"][name] = {}
        details["multiple_correlation"][name] = None
    for name in own:
        i = free.index(name)
        if name not in sensitive:
            continue
        column = jacobian[:, i]
        others = np.delete(jacobian, i, axis=1)
        # Multiple correlation of the effect's torque sensitivity with every other parameter's:
        # R -> 1 means some change of the other parameters reproduces the effect's change of
        # the torque (the law's own shape absorbs it; the curvature is singular along the
        # effect's direction). Degeneracies among the base law's own parameters do not count.
        norm = norms[name]
        projection = others @ np.linalg.lstsq(others, column, rcond=None)[0]
        r = float(np.sqrt(max(0.0, 1.0 - np.sum((column - projection) ** 2) / norm**2)))
        details["multiple_correlation"][name] = r
        details["correlations"][name] = {other: float(correlation[i, j])
                                         for j, other in enumerate(free) if j != i}
        if r > CORRELATION_LIMIT:
            reasons.append(f"{name} correlates at R = {r:.4f} with the other parameters "
                           "(near-singular curvature along it): the law's own shape absorbs it")
        parameter = problem.law.parameters[name]
        value = score.full.values[name]
        span = max(abs(value), 1e-12)
        at_lower = math.isfinite(parameter.lower) and abs(value - parameter.lower) <= 1e-4 * max(
            span, abs(parameter.lower))
        at_upper = math.isfinite(parameter.upper) and abs(parameter.upper - value) <= 1e-4 * max(
            span, abs(parameter.upper))
        if at_lower or at_upper:
            bound = parameter.lower if at_lower else parameter.upper
            reasons.append(f"{name} = {value:.4g} sits on its bound {bound:g}")
        details["jackknife_std"][name] = score.jackknife_std(name)
    for name in own:
        if name in details["undetermined"]:
            details["jackknife_std"].setdefault(name, score.jackknife_std(name))
    details["condition_number"] = float(np.linalg.cond(jacobian.T @ jacobian))
    zero_capable = [n for n in own
                    if problem.law.parameters[n].lower <= 0.0 <= problem.law.parameters[n].upper]
    if zero_capable and all(abs(score.full.values[n]) < ZERO_SIGMAS * details["jackknife_std"][n]
                            for n in zero_capable):
        listed = ", ".join(f"{n} = {score.full.values[n]:.3g} +/- "
                           f"{details['jackknife_std'][n]:.2g}" for n in zero_capable)
        reasons.append(f"its strength is indistinguishable from zero ({listed}, block "
                       "jackknife)")
    details["improvement"] = improvement
    return (not reasons), reasons, details


class Diagnosis:
    """Score every applicable effect against a starting model by blocked cross-validation.

    Parameters
    ----------
    law
        Starting structure: ``"paper"``, ``"base"`` or a :class:`BitRockLaw`.
    values
        Calibrated starting values (e.g. ``ModelParameters.values``); they are the start of the
        baseline refit on the data (the structure is what is diagnosed). None: data-driven guess.
    effects
        Candidate effect names; None: every registered effect the data's columns allow.
    n_folds
        Contiguous time blocks (default 5).
    gap_s
        Gap between a test block and its training samples; None: three correlation times of
        the baseline residual (see :mod:`drillid.diagnose.crossval`).
    threshold
        Significance threshold on the fraction of CV mean-square error removed.
    lowpass_hz, acceleration_window_s, margin_s, stick_threshold_rad_s
        Data preparation (:func:`drillid.identify.lawfit.prepare_data`).
    string
        The :class:`~drillid.model.string.StringDescription` of the string that made the
        record: dynamic-level effects are then scored on simulations of it
        (:mod:`drillid.diagnose.dynamic`). None: they are not scored.
    fit_rate_hz
        Usable samples are thinned to about this rate before fitting (every k-th sample,
        ``k = round(rate / fit_rate_hz)``); None keeps all. The residual is correlated over
        seconds (eta), so thinning a 50 Hz record to 25 Hz or a 1 kHz record to 100 Hz
        loses almost no information and divides the cost of every Ipopt iteration.
    progress
        Show a progress bar over candidates.

    Attributes
    ----------
    law_ : BitRockLaw
        The starting structure.
    baseline_ : dict
        ``cv_rmse_Nm``, ``fit_rmse_Nm``, fold errors and parameters of the starting model.
    candidates_ : list of dict
        One entry per scored effect, best first (significant and identifiable ones first, then
        by improvement).
    verdict_ : str or None
        The best significant and identifiable effect, or None.
    skipped_ : dict
        Effects not scored and why.
    folds_ : list of Fold
    gap_s_ : float
    data_ : PreparedData
    scores_ : dict
        ``CVScore`` by model (``"baseline"`` and each effect; a dynamic-level effect leaves the
        law, hence its score, as the baseline's).
    problems_ : dict
        The fitted ``WeightedLawProblem`` by law-level model.
    dynamic_series_ : dict
        For each scored dynamic-level effect, the slow bit speed series it was scored on
        (:func:`drillid.diagnose.dynamic.score_dynamic_effect`, ``series``).
    """

    def __init__(self, law: str | BitRockLaw = "paper", values: Mapping[str, float] | None = None,
                 effects: Sequence[str] | None = None, n_folds: int = DEFAULT_FOLDS,
                 gap_s: float | None = None, threshold: float = IMPROVEMENT_THRESHOLD,
                 lowpass_hz: float | None = None, acceleration_window_s: float = 0.1,
                 margin_s: float = 0.05, stick_threshold_rad_s: float | None = None,
                 fit_rate_hz: float | None = FIT_RATE_HZ, string: Any | None = None,
                 progress: bool = False) -> None:
        self.law = law
        self.values = values
        self.effects = effects
        self.n_folds = n_folds
        self.gap_s = gap_s
        self.threshold = threshold
        self.lowpass_hz = lowpass_hz
        self.acceleration_window_s = acceleration_window_s
        self.margin_s = margin_s
        self.stick_threshold_rad_s = stick_threshold_rad_s
        self.fit_rate_hz = fit_rate_hz
        self.string = string
        self.progress = progress

    # ------------------------------------------------------------------ settings
    def _start_law(self) -> BitRockLaw:
        if isinstance(self.law, BitRockLaw):
            return self.law
        if not isinstance(self.law, str):
            raise ConfigError(f"law must be 'paper', 'base' or a BitRockLaw, got {self.law!r}")
        return BitRockLaw.named(self.law)

    def _check(self) -> None:
        if not (isinstance(self.threshold, int | float) and 0 < self.threshold < 1):
            raise ConfigError(f"threshold must be a fraction in (0, 1), got {self.threshold!r}")
        if self.gap_s is not None and not (math.isfinite(self.gap_s) and self.gap_s >= 0):
            raise ConfigError(f"gap_s must be >= 0 seconds, got {self.gap_s!r}")

    def prepare(self, data: Measurements | pd.DataFrame, channels: Sequence[str]) -> PreparedData:
        """The record as every model of this diagnosis sees it (same samples for all)."""
        prepared = prepare_data(data, channels, lowpass_hz=self.lowpass_hz,
                                acceleration_window_s=self.acceleration_window_s,
                                margin_s=self.margin_s,
                                stick_threshold_rad_s=self.stick_threshold_rad_s)
        if self.fit_rate_hz is not None:
            if not (math.isfinite(self.fit_rate_hz) and self.fit_rate_hz > 0):
                raise ConfigError(f"fit_rate_hz must be positive or None, got {self.fit_rate_hz}")
            step = max(1, int(round(prepared.sample_rate_hz / self.fit_rate_hz)))
            if step > 1:
                keep = np.zeros(prepared.used.size, dtype=bool)
                keep[::step] = True
                prepared.used = prepared.used & keep
        return prepared

    def guess(self, data: Measurements | pd.DataFrame) -> dict[str, float]:
        """Starting values of the starting law on ``data`` (calibrated values when given)."""
        law = self._start_law()
        prepared = self.prepare(data, law.channels)
        fixed = default_fixed(law, prepared.frame[prepared.used])
        base = None
        if self.values is not None:
            base = {k: v for k, v in self.values.items() if k in law.parameters.names}
        return starting_values(law, prepared, fixed, base)

    # ------------------------------------------------------------------ scoring
    def _score(self, law: BitRockLaw, parent: Mapping[str, float] | None,
               folds: Sequence[Fold] | None) -> tuple[WeightedLawProblem, FitOutcome,
                                                      CVScore | None, list[np.ndarray | dict]]:
        prepared = self.data_
        frame = prepared.frame[prepared.used]
        fixed = default_fixed(law, frame)
        first = starting_values(law, prepared, fixed, parent)
        starts: list[dict[str, float] | np.ndarray] = [first]
        if parent is not None:
            # A second start with the new effect's free parameters near their "off" value (or
            # a tenth of the default), so a weak effect is not forced to start strong.
            second = dict(first)
            for effect in law.effects:
                for p in effect.prefixed_parameters():
                    if p.name in parent or p.name in fixed:
                        continue
                    off = 0.0 if p.lower <= 0.0 <= p.upper else p.default
                    second[p.name] = off + 0.1 * (p.default - off)
            starts.append(second)
        problem = WeightedLawProblem(law, prepared, fixed, scale_values=first)
        full = problem.solve(starts[:1])
        if len(starts) > 1 and (not full.success or self._on_bound(problem, full)):
            full = problem.solve(starts)
        if folds is None:
            return problem, full, None, starts
        return problem, full, cross_validate(problem, folds, starts, full=full), starts

    @staticmethod
    def _on_bound(problem: WeightedLawProblem, outcome) -> bool:
        z = outcome.z
        return bool(np.any(np.isclose(z, problem.lower, rtol=1e-6, atol=1e-9)
                           | np.isclose(z, problem.upper, rtol=1e-6, atol=1e-9)))

    def fit(self, data: Measurements | pd.DataFrame) -> Diagnosis:
        """Fit the starting model, score every candidate; returns self."""
        self._check()
        law = self._start_law()
        offered, skipped = applicable_effects(law, data, self.effects,
                                              dynamic=self.string is not None)
        channels = sorted({c for name in offered for c in get_effect(name).requires
                           if get_effect(name).level == "law"} | set(law.channels))
        self.law_ = law
        self.data_ = self.prepare(data, channels)
        if self.data_.used.sum() < 100:
            raise DataError(
                f"only {int(self.data_.used.sum())} usable slip samples; the diagnosis needs a "
                "longer record (or check the stick threshold and the masks)"
            )
        self.skipped_ = skipped
        parent = None
        if self.values is not None:
            parent = {k: float(v) for k, v in self.values.items() if k in law.parameters.names}
        # The baseline is fitted once on everything to measure the residual correlation time,
        # which sets the gap between blocks.
        problem, full, _, starts = self._score(law, parent, None)
        residual = problem.measured - problem.predict(full.z)
        dt = 1.0 / self.data_.sample_rate_hz
        self.correlation_time_s_ = correlation_time(residual, dt)
        time_used = self.data_.time[self.data_.used]
        span = (float(self.data_.time[0]), float(self.data_.time[-1]))
        block = (span[1] - span[0]) / self.n_folds
        if self.gap_s is None:
            gap = min(max(GAP_CORRELATION_TIMES * self.correlation_time_s_, MIN_GAP_S),
                      0.25 * block)
        else:
            gap = float(self.gap_s)
        self.gap_s_ = gap
        self.folds_ = block_folds(time_used, self.n_folds, gap, span=span)
        base_score = cross_validate(problem, self.folds_, starts, full=full)
        self.scores_ = {"baseline": base_score}
        self.dynamic_series_ = {}
        self.problems_ = {"baseline": problem}
        base_values = base_score.full.values
        self.baseline_ = {
            "cv_rmse_Nm": base_score.cv_rmse_Nm,
            "fit_rmse_Nm": base_score.fit_rmse_Nm,
            "converged": base_score.converged,
            "fold_rmse_Nm": base_score.fold_rmse_Nm.tolist(),
            "parameters": dict(base_values),
        }
        iterator: Sequence[str] | Any = offered
        if self.progress:
            from tqdm import tqdm

            iterator = tqdm(offered, desc="diagnose: candidates", unit="effect")
        candidates = []
        for name in iterator:
            if get_effect(name).level == "dynamic":
                candidates.append(self._dynamic_candidate(name, law, base_values, base_score,
                                                          data))
            else:
                candidates.append(self._candidate(name, law, base_values, base_score))
        candidates.sort(key=lambda c: (not (c["significant"] and c["identifiable"]),
                                       -c["improvement"]))
        self.candidates_ = candidates
        winners = [c for c in candidates if c["significant"] and c["identifiable"]]
        self.verdict_ = winners[0]["effect"] if winners else None
        logger.info("diagnose %s: baseline CV RMSE %.4g N m; verdict %s", law.label,
                    base_score.cv_rmse_Nm, self.verdict_)
        return self

    def _candidate(self, name: str, law: BitRockLaw, base_values: Mapping[str, float],
                   base_score: CVScore) -> dict[str, Any]:
        effect = get_effect(name)
        extended = law.with_effects(name)
        try:
            problem, _, score, _ = self._score(extended, base_values, self.folds_)
        except FitError as error:
            logger.warning("candidate %s could not be fitted: %s", name, error)
            return {"effect": name, "cv_rmse_Nm": math.nan, "improvement": -math.inf,
                    "folds_improved": 0, "n_folds": self.n_folds, "significant": False,
                    "identifiable": False, "parameters": {}, "level": effect.level,
                    "explanation": f"the fit with {name} failed: {error}"}
        assert score is not None
        self.scores_[name] = score
        self.problems_[name] = problem
        comparison = compare_scores(base_score, score, self.threshold)
        identifiable, reasons, details = identifiability(problem, score, name,
                                                         comparison["improvement"])
        prefix = effect.parameter_prefix()
        own = {prefix + p.name: score.full.values[prefix + p.name] for p in effect.parameters}
        explanation = self._explain(name, effect, comparison, identifiable, reasons)
        if not score.converged:
            explanation += (" Ipopt stopped before converging on some of these fits (the best "
                            "point found is scored).")
        return {
            "effect": name,
            "cv_rmse_Nm": score.cv_rmse_Nm,
            "fit_rmse_Nm": score.fit_rmse_Nm,
            "fold_rmse_Nm": score.fold_rmse_Nm.tolist(),
            "improvement": comparison["improvement"],
            "fold_improvements": comparison["fold_improvements"],
            "folds_improved": comparison["folds_improved"],
            "folds_required": comparison["folds_required"],
            "n_folds": comparison["n_folds"],
            "significant": comparison["significant"],
            "identifiable": identifiable,
            "parameters": own,
            "jackknife_std": details["jackknife_std"],
            "condition_number": details["condition_number"],
            "converged": score.converged,
            "level": effect.level,
            "summary": effect.summary,
            "explanation": explanation,
        }

    def _dynamic_candidate(self, name: str, law: BitRockLaw, base_values: Mapping[str, float],
                           base_score: CVScore, data: Measurements | pd.DataFrame
                           ) -> dict[str, Any]:
        """Score a dynamic-level effect on simulations of the string (module docstring)."""
        from drillid.diagnose.dynamic import score_dynamic_effect

        effect = get_effect(name)
        blocks = [(fold.start_s, fold.end_s) for fold in self.folds_]
        try:
            result = score_dynamic_effect(name, data, law, base_values, self.string, blocks,
                                          self.threshold)
        except DrillidError as error:
            logger.warning("dynamic candidate %s could not be scored: %s", name, error)
            return {"effect": name, "cv_rmse_Nm": base_score.cv_rmse_Nm,
                    "improvement": -math.inf, "folds_improved": 0, "n_folds": self.n_folds,
                    "significant": False, "identifiable": False, "parameters": {},
                    "level": effect.level,
                    "explanation": f"the simulations with and without {name} failed: {error}"}
        # The law is unchanged, so its law-level score is the baseline's; the next model
        # version of --auto starts from it.
        self.scores_[name] = base_score
        self.dynamic_series_[name] = result.pop("series")
        details = result["details"]
        text = (f"adding {name} ({effect.summary}) removes {result['improvement']:.1%} of the "
                f"mean-square error of the slow bit speed (moving average over "
                f"{details['window_s']:.3g} s, simulated with the calibrated law vs measured) "
                f"and improves {result['folds_improved']} of {result['n_folds']} blocks by "
                f"more than {self.threshold:.0%}")
        text += (" (significant)." if result["significant"] else
                 f" (not significant: the rule asks more than {self.threshold:.0%} overall and "
                 f"at least {result['folds_required']} improved blocks).")
        text += " The law-level error is unchanged: the effect acts on the string's drive."
        if not result["identifiable"]:
            text += " Not identifiable from these data: " + "; ".join(result["reasons"]) + "."
        return {
            "effect": name,
            "cv_rmse_Nm": base_score.cv_rmse_Nm,
            "fit_rmse_Nm": base_score.fit_rmse_Nm,
            "fold_rmse_Nm": base_score.fold_rmse_Nm.tolist(),
            "improvement": result["improvement"],
            "fold_improvements": result["fold_improvements"],
            "folds_improved": result["folds_improved"],
            "folds_required": result["folds_required"],
            "n_folds": result["n_folds"],
            "significant": result["significant"],
            "identifiable": result["identifiable"],
            "parameters": {},
            "level": effect.level,
            "summary": effect.summary,
            "explanation": text,
            "dynamic": details,
        }

    def _explain(self, name, effect, comparison, identifiable, reasons) -> str:
        improvement = comparison["improvement"]
        folds = f"{comparison['folds_improved']} of {comparison['n_folds']} folds"
        text = (f"adding {name} ({effect.summary}) removes {improvement:.1%} of the "
                f"cross-validated mean-square error and improves {folds} by more than "
                f"{self.threshold:.0%}")
        if comparison["significant"]:
            text += " (significant"
        else:
            text += (f" (not significant: the rule asks more than {self.threshold:.0%} overall "
                     f"and at least {comparison['folds_required']} improved folds")
        text += ")."
        if not identifiable:
            text += " Not identifiable from these data: " + "; ".join(reasons) + "."
        if effect.confounded_with:
            text += f" Known confounding: {effect.confounded_with}."
        return text

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``drillid diagnose`` (best candidate first)."""
        if not hasattr(self, "candidates_"):
            raise FitError("this Diagnosis is not fitted yet; call fit(data) first")
        return {
            "model": {"law": self.law_.label, "effects": self.law_.effect_names},
            "baseline": dict(self.baseline_),
            "candidates": [dict(c) for c in self.candidates_],
            "verdict": self.verdict_,
            "not_scored": dict(self.skipped_),
            "cross_validation": {
                "n_folds": self.n_folds,
                "gap_s": self.gap_s_,
                "residual_correlation_time_s": self.correlation_time_s_,
                "threshold": self.threshold,
                "folds_required": required_folds(self.n_folds),
                "blocks_s": [[f.start_s, f.end_s] for f in self.folds_],
                "n_samples_used": int(self.data_.used.sum()),
            },
        }
