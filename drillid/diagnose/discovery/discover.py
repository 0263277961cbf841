"""Open-world discovery: what the model misses when the effect library does not hold it.

:class:`Discovery` takes a fitted model and the record it was fitted to and answers, in order:

1. **Where it lives** (:mod:`~drillid.diagnose.discovery.dependence`): which variables the
   residual depends on, each finding with its kind, the variance it explains out of sample and
   a family-wise p-value against nulls built on the record.
2. **The form** (:mod:`~drillid.diagnose.discovery.form`): a sparse regression of the residual
   on candidate terms of the variables found, as a formula with values and intervals; written
   as an effect module by :mod:`~drillid.diagnose.discovery.writer`.
3. **The budget** (:mod:`~drillid.diagnose.discovery.budget`): how much of the residual's
   variance the noise model does not explain, with its interval, and the frequency bands where
   the residual exceeds it. Without a noise model given (a parameter file's), it is fitted to
   the residual with the form's terms removed: a noise model fitted to the raw residual would
   take up the excess as eta.

The clock's candidates (trends and steps in time and depth) are tested against surrogates of a
*preliminary* noise model fitted to the raw residual; the motion's and the channels' against the
record's own residual shifted in time.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.prepared import PreparedData
from drillid.diagnose.crossval import DEFAULT_FOLDS, MIN_GAP_S, block_folds
from drillid.diagnose.discovery.budget import DEFAULT_SURROGATES, ResidualBudget, residual_budget
from drillid.diagnose.discovery.dependence import (
    DEFAULT_LEVEL,
    DEFAULT_NULLS,
    MIN_EXPLAINED,
    DependenceSearch,
    Finding,
)
from drillid.diagnose.discovery.form import DiscoveredForm, fit_form, term_library
from drillid.diagnose.discovery.noise import NoiseModel
from drillid.diagnose.discovery.variables import RecordVariables, record_variables
from drillid.errors import ConfigError, FitError
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["Discovery", "budget_of", "discover_diagnosis", "judged_record", "law_slope",
           "record_validity"]

#: Speed step of the law's numerical slope dT/dw [rad/s].
SLOPE_STEP = 1e-3


def law_slope(law: BitRockLaw, values: Mapping[str, float], prepared: PreparedData) -> np.ndarray:
    """dT/dw of the law at every sample (central difference, one-sided near zero speed)."""
    w, a = prepared.speed, prepared.acceleration
    up = law.evaluate(w + SLOPE_STEP, a, values, prepared.time, prepared.channels)
    down_speed = np.maximum(w - SLOPE_STEP, 0.5 * w)
    down = law.evaluate(down_speed, a, values, prepared.time, prepared.channels)
    return (up - down) / (w + SLOPE_STEP - down_speed)


class Discovery:
    """The open-world loop's analysis of one model and one record (module docstring).

    Parameters
    ----------
    n_folds, gap_s
        Contiguous blocks of the out-of-sample scores and the gap around each (default
        :data:`~drillid.diagnose.crossval.MIN_GAP_S`).
    n_null
        Null residuals of the dependence search (each of shifts and surrogates).
    n_surrogates
        Surrogate residuals of the budget.
    level
        Family-wise false-finding rate of the search; also the budget's significance level.
    min_explained
        Variance a finding must explain out of sample.
    seed
        Seed of the nulls and surrogates (results are a function of it).
    max_rate_hz
        The judged samples are thinned to about this rate for the search.

    Attributes
    ----------
    findings_ : list of Finding
    form_ : DiscoveredForm
    budget_ : ResidualBudget
    noise_ : NoiseModel
        The budget's noise model.
    variables_ : RecordVariables
    search_ : DependenceSearch
    skipped_ : dict
        Variables not tested and why.
    """

    def __init__(self, n_folds: int = DEFAULT_FOLDS, gap_s: float = MIN_GAP_S,
                 n_null: int = DEFAULT_NULLS, n_surrogates: int = DEFAULT_SURROGATES,
                 level: float = DEFAULT_LEVEL, min_explained: float = MIN_EXPLAINED,
                 seed: int = 0, max_rate_hz: float = 10.0) -> None:
        self.n_folds = n_folds
        self.gap_s = gap_s
        self.n_null = n_null
        self.n_surrogates = n_surrogates
        self.level = level
        self.min_explained = min_explained
        self.seed = seed
        self.max_rate_hz = max_rate_hz

    def _check(self) -> None:
        if not (0 < self.level < 1):
            raise ConfigError(f"level must be a fraction in (0, 1), got {self.level!r}")
        for name in ("n_null", "n_surrogates"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 19):
                raise ConfigError(f"{name} must be an integer of at least 19 (the smallest "
                                  f"p-value is 1 / (n + 1)), got {value!r}")
        if not (0 <= self.min_explained < 1):
            raise ConfigError(f"min_explained must be in [0, 1), got {self.min_explained!r}")

    def fit(self, prepared: PreparedData, frame: pd.DataFrame, law: BitRockLaw,
            values: Mapping[str, float], noise: NoiseModel | None = None,
            valid: dict[str, np.ndarray] | None = None) -> Discovery:
        """Analyse the residual of ``law`` with ``values`` on ``prepared``; returns self.

        Parameters
        ----------
        prepared
            The record as the fit saw it (its ``used`` samples are judged; not thinned).
        frame
            The loaded record's columns (WOB, top speed, depth).
        law, values
            The fitted model.
        noise
            The noise model of the budget (a parameter file's); None fits it (module
            docstring).
        valid
            Channel -> mask of its trustworthy samples.
        """
        self._check()
        values = law.parameters.resolve(values)
        model = law.evaluate(prepared.speed, prepared.acceleration, values, prepared.time,
                             prepared.channels)
        slope = law_slope(law, values, prepared)
        variables = record_variables(prepared, frame, model, slope, valid, self.max_rate_hz)
        full = record_variables(prepared, frame, model, slope, valid, math.inf)
        if variables.n < 50:
            raise FitError(f"only {variables.n} judged samples: the discovery needs a longer "
                           "record")
        span = (float(prepared.time[0]), float(prepared.time[-1]))
        folds = block_folds(variables.time, self.n_folds, self.gap_s, span=span)
        rate = prepared.sample_rate_hz
        preliminary = noise
        if preliminary is None:
            preliminary = NoiseModel.fit(full.full_residual, model, full.full_used, rate,
                                         "fitted to the raw residual (preliminary)")
        filled_model = np.asarray(model, dtype=float)

        def surrogate(count: int) -> np.ndarray:
            drawn = preliminary.surrogates(filled_model, rate, count, seed=self.seed + 1)
            return drawn[:, variables.positions]

        search = DependenceSearch(self.n_null, self.level, self.min_explained,
                                  self.seed).fit(variables, folds, surrogate)
        findings = search.findings_
        if findings:
            form = fit_form(findings, variables, folds)
        else:
            form = DiscoveredForm([], np.zeros(0), np.zeros(0), 0.0, math.nan, [])
        if noise is None:
            cleaned = full.full_residual - self._prediction(form, findings, full)
            noise = NoiseModel.fit(cleaned, model, full.full_used, rate,
                                   "fitted to the residual with the discovered terms removed"
                                   if not form.empty else "fitted to the residual")
        self.budget_ = residual_budget(full, noise, self.n_surrogates, self.seed + 2,
                                       self.level)
        self.budget_.suggest = False  # this is the command it would suggest
        self.noise_ = noise
        self.search_ = search
        self.findings_ = findings
        self.form_ = form
        self.variables_ = variables
        self.full_variables_ = full
        self.skipped_ = dict(variables.skipped)
        self.law_ = law
        self.values_ = dict(values)
        return self

    @staticmethod
    def _prediction(form: DiscoveredForm, findings: list[Finding],
                    full: RecordVariables) -> np.ndarray:
        """The form's terms at every sample of the record (NaN where not judged)."""
        out = np.full(full.full_residual.size, np.nan)
        if form.empty:
            return np.where(full.full_used, 0.0, np.nan)
        library = {term.key: term for term in term_library(findings, full)}
        total = np.zeros(full.n)
        for term, value in zip(form.terms, form.coefficients, strict=True):
            if term.key in library:
                total += value * library[term.key].column
        out[full.positions] = total - np.mean(total)
        return out

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict[str, Any]:
        """The ``discovery`` object of ``drillid diagnose --discover``'s JSON."""
        if not hasattr(self, "budget_"):
            raise FitError("this Discovery is not fitted yet; call fit(...) first")
        return {
            "unexplained_fraction": self.budget_.unexplained_fraction,
            "unexplained_interval": list(self.budget_.interval),
            "budget": self.budget_.to_dict(),
            "findings": [finding.to_dict() for finding in self.findings_],
            "form": self.form_.to_dict(),
            "skipped": dict(self.skipped_),
            "candidates": list(self.search_.scores_),
            "settings": {"n_folds": self.n_folds, "gap_s": self.gap_s, "n_null": self.n_null,
                         "n_surrogates": self.n_surrogates, "level": self.level,
                         "min_explained": self.min_explained, "seed": self.seed,
                         "max_rate_hz": self.max_rate_hz},
        }

    def lines(self) -> list[str]:
        """What the discovery found, in lines for the terminal."""
        out = [self.budget_.sentence()]
        if self.findings_:
            out.append("the residual depends on (best first):")
            for finding in self.findings_:
                out.append(f"  - {finding.words()}")
            out.append("form: " + self.form_.formula())
        else:
            out.append("no variable explains the residual beyond its nulls (family-wise level "
                       f"{self.level:g}, at least {self.min_explained:.0%} of its variance)")
        for key, why in self.form_.not_writable.items():
            out.append(f"  not expressible as a law effect: {key}: {why}")
        for name, why in self.skipped_.items():
            out.append(f"  not tested: {name} ({why})")
        return out





def record_validity(data: Any) -> dict[str, np.ndarray] | None:
    """Channel -> trustworthy-sample mask of a loaded record (None for a plain frame)."""
    valid_for = getattr(data, "valid_for", None)
    frame = getattr(data, "frame", data)
    if valid_for is None:
        return None
    return {name: np.asarray(valid_for(name), dtype=bool) for name in frame.columns
            if name != "time_s"}


def judged_record(diagnosis: Any) -> PreparedData:
    """The record of a fitted :class:`~drillid.diagnose.candidates.Diagnosis` with every judged
    sample (the fits' thinning undone)."""
    from dataclasses import replace

    return replace(diagnosis.data_, used=np.asarray(diagnosis.judged_, dtype=bool))


def discover_diagnosis(diagnosis: Any, data: Any, **options: Any) -> Discovery:
    """:class:`Discovery` of a fitted diagnosis's starting model (its baseline fit) on the
    record it diagnosed; ``options`` go to :class:`Discovery`."""
    frame = getattr(data, "frame", data)
    return Discovery(**options).fit(judged_record(diagnosis), frame, diagnosis.law_,
                                    diagnosis.baseline_["parameters"],
                                    valid=record_validity(data))


def budget_of(prepared: PreparedData, frame: pd.DataFrame, law: BitRockLaw,
              values: Mapping[str, float], noise: NoiseModel | None = None,
              n_surrogates: int = DEFAULT_SURROGATES, seed: int = 0,
              level: float = DEFAULT_LEVEL) -> ResidualBudget:
    """The residual budget alone (no search): ``noise`` given (a parameter file's), or fitted
    to the residual."""
    values = law.parameters.resolve(values)
    model = law.evaluate(prepared.speed, prepared.acceleration, values, prepared.time,
                         prepared.channels)
    full = record_variables(prepared, frame, model, None, None, math.inf)
    if noise is None:
        noise = NoiseModel.fit(full.full_residual, model, full.full_used,
                               prepared.sample_rate_hz)
    return residual_budget(full, noise, n_surrogates, seed, level)
