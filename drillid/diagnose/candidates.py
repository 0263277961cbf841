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
(:mod:`drillid.diagnose.dynamic`: the slow bit speed per block, with the same significance rule,
and a harmonic F-test for a periodic line in the channel the effect varies, the top speed);
without a string they are reported as *not scored*.

Identifiability
---------------
Whether an effect found present is also identifiable (the base law cannot absorb it, it is not
off, the torque depends on it) is :mod:`drillid.diagnose.identifiability`.

The effect's ``confounded_with`` text is quoted in every explanation.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from drillid.channels import derivable
from drillid.data.load import Measurements
from drillid.data.prepared import PreparedData, prepare_data
from drillid.diagnose.crossval import (
    DEFAULT_FOLDS,
    GAP_CORRELATION_TIMES,
    IMPROVEMENT_THRESHOLD,
    MIN_GAP_S,
    CVScore,
    Fold,
    block_folds,
    check_folds,
    compare_scores,
    correlation_time,
    cross_validate,
    required_folds,
)
from drillid.diagnose.fitting import FitOutcome, WeightedLawProblem
from drillid.diagnose.identifiability import identifiability
from drillid.errors import ConfigError, DataError, DrillidError, FitError
from drillid.identify.policy import held_fixed, on_bound_report
from drillid.identify.preprocessing import prepare_smoothed
from drillid.identify.start import starting_values, weak_effect_start
from drillid.model.effects import available_effects, get_effect
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["Diagnosis", "applicable_effects"]

SPEED = "bit_speed_rad_s"
#: |corr(depth, time)| above which depth and time are the same coordinate.
SAME_COORDINATE = 0.999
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
        missing = [c for c in effect.requires
                   if c not in frame.columns and not derivable(c, frame.columns)]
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
        Data preparation (:func:`drillid.data.prepared.prepare_data`).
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
    smoothing
        Speed smoothing and acceleration estimate: ``"auto"`` (chosen from the record with the
        starting law, :func:`drillid.identify.preprocessing.select_smoothing`), a window in
        seconds, or None (speed as given).
    mask_turning_points
        Leave the speed's turning points out of the judged samples, as the calibration does
        (:func:`drillid.identify.preprocessing.turning_point_mask`). Off by default: the
        calibration leaves them out so that the hysteresis switch and eta's PSD are not fitted
        to the acceleration estimate's errors, but effects live there too (stiction at the
        speed's minima, a lag of a channel where the speed turns), and every candidate is
        compared with a baseline fitted on the same samples. Measured on drillid synth records
        at 5 times the paper's eta (``python -m tests.diagnose.probes stiction`` and
        ``... sensor_lag``, the records of ``tests/diagnose/test_hidden_effects.py``): with the
        turning points left out, hidden stiction removes 1.4 % of the cross-validated MSE (2 of
        5 folds) and a 0.15-s sensor lag 3.6 % (3 of 5; the rule needs 4), verdict none; judged
        there, 5.9 % and 4.3 % (4 of 5 folds each), the verdicts.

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
    smoothing_ : Smoothing
        The preprocessing every model of this diagnosis was fitted with.
    skipped_ : dict
        Effects not scored and why.
    folds_ : list of Fold
    gap_s_ : float
    data_ : PreparedData
        The record as every fit saw it (``used``: the samples fitted, thinned to
        ``fit_rate_hz``).
    judged_ : ndarray of bool
        Every judged sample before the thinning (the residual budget's spectra need them).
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
                 margin_s: float | None = None, stick_threshold_rad_s: float | None = None,
                 fit_rate_hz: float | None = FIT_RATE_HZ, string: Any | None = None,
                 progress: bool = False, smoothing: str | float | None = "auto",
                 mask_turning_points: bool = False) -> None:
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
        self.smoothing = smoothing
        self.mask_turning_points = mask_turning_points

    # ------------------------------------------------------------------ settings
    def _start_law(self) -> BitRockLaw:
        if isinstance(self.law, BitRockLaw):
            return self.law
        if not isinstance(self.law, str):
            raise ConfigError(f"law must be 'paper', 'base' or a BitRockLaw, got {self.law!r}")
        return BitRockLaw.named(self.law)

    def _check(self) -> None:
        check_folds(self.n_folds)
        if not (isinstance(self.threshold, int | float) and 0 < self.threshold < 1):
            raise ConfigError(f"threshold must be a fraction in (0, 1), got {self.threshold!r}")
        if self.gap_s is not None and not (math.isfinite(self.gap_s) and self.gap_s >= 0):
            raise ConfigError(f"gap_s must be >= 0 seconds, got {self.gap_s!r}")

    def prepare(self, data: Measurements | pd.DataFrame, channels: Sequence[str]) -> PreparedData:
        """The record as every model of this diagnosis sees it (same samples for all)."""
        # The smoothing is chosen with the starting law, the model every candidate is compared
        # with, holding what its fits hold (b1, its effects' data constants).
        law = self._start_law()
        # The record is prepared once, with every channel the candidates need.
        first = prepare_data(data, channels, lowpass_hz=self.lowpass_hz,
                             acceleration_window_s=self.acceleration_window_s,
                             margin_s=self.margin_s,
                             stick_threshold_rad_s=self.stick_threshold_rad_s)
        selection_fixed = held_fixed(law, first.frame[first.used])
        smoothing = self.smoothing
        if hasattr(self, "smoothing_") and self.smoothing_.window_s is not None:
            smoothing = self.smoothing_.window_s
        prepared, self.smoothing_ = prepare_smoothed(
            data, law, selection_fixed, smoothing, lowpass_hz=self.lowpass_hz,
            acceleration_window_s=self.acceleration_window_s, margin_s=self.margin_s,
            stick_threshold_rad_s=self.stick_threshold_rad_s, raw=first,
            mask_turning_points=self.mask_turning_points)
        # Every judged sample, before the fits' thinning: spectra (the residual budget) need
        # the record's own rate.
        self.judged_ = prepared.used.copy()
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
        fixed = held_fixed(law, prepared.frame[prepared.used])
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
        fixed = held_fixed(law, frame)
        first = starting_values(law, prepared, fixed, parent)
        starts: list[dict[str, float] | np.ndarray] = [first]
        if parent is not None:
            # A second start with the new effect weak, so a weak effect is not forced to start
            # strong.
            starts.append(weak_effect_start(law, first, parent, fixed))
        problem = WeightedLawProblem(law, prepared, fixed, scale_values=first)
        full = problem.solve(starts[:1])
        if len(starts) > 1 and (not full.success or self._on_bound(problem, full)):
            full = problem.solve(starts)
        if folds is None:
            return problem, full, None, starts
        return problem, full, cross_validate(problem, folds, starts, full=full), starts

    @staticmethod
    def _on_bound(problem: WeightedLawProblem, outcome) -> bool:
        # The policy's rule, on the paper's parameters: it also sees b2 on a bound, which in
        # the fit coordinates is a constraint, not a box.
        return bool(on_bound_report(outcome.values, problem.free_names, problem.law,
                                    problem.core.bounds))

    def fit(self, data: Measurements | pd.DataFrame) -> Diagnosis:
        """Fit the starting model, score every candidate; returns self."""
        self._check()
        law = self._start_law()
        offered, skipped = applicable_effects(law, data, self.effects,
                                              dynamic=self.string is not None)
        channels = sorted({c for name in offered for c in get_effect(name).requires
                           if get_effect(name).level == "law"} | set(law.channels))
        self.law_ = law
        # A refit chooses its own smoothing (prepare() reuses a fitted one, for guess()).
        self.__dict__.pop("smoothing_", None)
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
            "notes": self._baseline_notes(problem, base_score),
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
        self.candidates_ = candidates
        self.verdict_ = self._verdict()
        logger.info("diagnose %s: baseline CV RMSE %.4g N m; verdict %s", law.label,
                    base_score.cv_rmse_Nm, self.verdict_)
        return self

    @staticmethod
    def _baseline_notes(problem: WeightedLawProblem, score: CVScore) -> list[str]:
        """What the starting model's fit says about its own parameters: a hysteresis
        compatible with zero (its spread over the folds, the delete-a-block jackknife)."""
        from drillid.identify.lawfit import no_hysteresis

        if "beta1" not in problem.free_names:
            return []
        spread = {"beta1": score.jackknife_std("beta1")}
        bounds = on_bound_report(score.full.values, ["beta1"], problem.law, problem.core.bounds)
        text = no_hysteresis(score.full.values, spread, bounds)
        return [text.replace("+/-", "+/- (jackknife over the folds)")] if text else []

    def _verdict(self) -> str | None:
        """Sort the candidates (significant and identifiable first, then by improvement) and
        name the verdict.

        A discovered effect (``Effect.discovered``: a form found in this record's residual)
        is the verdict only when its cross-validated mean-square error is below the best
        significant library effect's by more than the threshold: an effect the library
        holds, and which explains as much, is named physics, the look-alike is not.
        """
        candidates = self.candidates_
        candidates.sort(key=lambda c: (not (c["significant"] and c["identifiable"]),
                                       -c["improvement"]))
        winners = [c for c in candidates if c["significant"] and c["identifiable"]]
        if not winners:
            return None
        best = winners[0]
        library = [c for c in winners if not get_effect(c["effect"]).discovered]
        if get_effect(best["effect"]).discovered and library:
            named = library[0]
            gain = 1.0 - (best["cv_rmse_Nm"] / named["cv_rmse_Nm"]) ** 2
            if gain <= self.threshold:
                note = (f" The library effect {named['effect']} explains as much (the "
                        f"discovered form removes only {gain:.1%} more of the cross-validated "
                        f"mean-square error, the rule asks more than {self.threshold:.0%}): "
                        f"{named['effect']} is the verdict.")
                if note not in best["explanation"]:
                    best["explanation"] += note
                return named["effect"]
        return best["effect"]

    def add_candidate(self, name: str,
                      data: Measurements | pd.DataFrame | None = None) -> dict[str, Any]:
        """Score one more law-level effect on the fitted diagnosis (the same samples, folds
        and rule), e.g. an effect the discovery has just written; the verdict is updated.

        Channels the effect needs that the prepared record lacks are added: a derived one (the
        bit's angle) from the prepared speed, a measured one from ``data`` (the record the
        diagnosis was fitted to).
        """
        if not hasattr(self, "candidates_"):
            raise FitError("this Diagnosis is not fitted yet; call fit(data) first")
        effect = get_effect(name)
        if effect.level != "law":
            raise ConfigError(f"add_candidate scores law-level effects; {name} is "
                              f"{effect.level}-level")
        if name in self.law_.effect_names:
            raise ConfigError(f"{name} is already in the model {self.law_.label}")
        self._add_channels(effect.requires, data)
        self.candidates_ = [c for c in self.candidates_ if c["effect"] != name]
        candidate = self._candidate(name, self.law_, self.baseline_["parameters"],
                                    self.scores_["baseline"])
        self.candidates_.append(candidate)
        self.verdict_ = self._verdict()
        return candidate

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
        if details["notes"]:
            explanation += " Parameters: " + "; ".join(details["notes"]) + "."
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
            "absorption": details["absorption"],
            "notes": details["notes"],
            "tradeoffs": details["tradeoffs"],
            "converged": score.converged,
            "level": effect.level,
            "summary": effect.summary,
            "explanation": explanation,
        }

    def _add_channels(self, names: Sequence[str],
                      data: Measurements | pd.DataFrame | None) -> None:
        """Put the channels ``names`` into the prepared record (module docstring of
        :meth:`add_candidate`)."""
        from drillid.channels import derive
        from drillid.data.checks import fill_gaps
        from drillid.data.preprocess import lowpass

        prepared = self.data_
        for channel in names:
            if channel in prepared.channels:
                continue
            if derivable(channel, [SPEED]):
                prepared.channels[channel] = derive(channel, prepared.time,
                                                    {SPEED: prepared.speed})
                continue
            frame = None if data is None else _columns_of(data)
            if frame is None or channel not in frame.columns:
                raise DataError(f"the effect needs the channel {channel}, which the prepared "
                                "record lacks; pass the record (data=) that has it")
            valid = data.valid_for(channel) if isinstance(data, Measurements) else None
            signal = fill_gaps(frame[channel].to_numpy(dtype=float), valid)
            if self.lowpass_hz is not None:
                signal = lowpass(signal, prepared.sample_rate_hz, self.lowpass_hz)
            prepared.channels[channel] = signal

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
        text += (" (significant)." if result["significant_slow_speed"] else
                 f" (not significant: the rule asks more than {self.threshold:.0%} overall and "
                 f"at least {result['folds_required']} improved blocks).")
        for channel, line in details["spectral_lines"].items():
            # The spectral test sees an oscillating drive the slow speed averages out.
            if line["found"]:
                text += (f" The harmonic F-test finds a periodic line in {channel}: "
                         f"{line['reason']}, so the drive varies (significant by the spectral "
                         "test).")
            else:
                text += f" Harmonic F-test of {channel}: {line['reason']}."
        cycles = details["cycle_statistics"]
        if cycles["n_scored_statistics"]:
            text += (f" Cycle statistics (string level, reported, not a test): mean error "
                     f"{cycles['mean_abs_relative_error_without']:.1%} with the model's drive, "
                     f"{cycles['mean_abs_relative_error_with']:.1%} with {name}.")
        drive_fit = details.get("drive_fit")
        if drive_fit and drive_fit["fitted"]:
            text += (f" From the top speed and top torque, {drive_fit['description']}: a "
                     "[top_drive] table with these values models it.")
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
            "significant_slow_speed": result["significant_slow_speed"],
            "found_by": result["found_by"],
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
            "preprocessing": self.smoothing_.to_dict(),
        }
