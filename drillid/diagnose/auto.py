"""``drillid diagnose --auto``: add significant effects one at a time until none is left.

Each step runs a full :class:`~drillid.diagnose.candidates.Diagnosis` from the current model,
adds its verdict (the best candidate that is significant *and* identifiable) and repeats from
the refitted model, until the verdict is None or ``max_steps`` is reached. Every step keeps
the same folds' rule (contiguous blocks, the gap set on the first step), so the errors of the
successive model versions are comparable; the record of each step holds its cross-validated
error with the fold spread, what was added and why, and what was rejected and why.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.load import Measurements
from drillid.diagnose.candidates import Diagnosis
from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["AutoDiagnosis", "AutoStep"]


@dataclass
class AutoStep:
    """One model version of the loop.

    Attributes
    ----------
    label
        The model (``base+hysteresis+stiction``).
    cv_rmse_Nm, fold_rmse_Nm, fit_rmse_Nm
        Its cross-validated error, per-fold errors and in-sample error.
    added
        The effect added to reach the *next* version (None on the last step).
    diagnosis
        The diagnosis run from this version.
    """

    label: str
    effects: list[str]
    cv_rmse_Nm: float
    fold_rmse_Nm: list[float]
    fit_rmse_Nm: float
    added: str | None
    diagnosis: dict[str, Any] = field(repr=False, default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)


class AutoDiagnosis:
    """Greedy forward selection of effects by blocked cross-validation.

    Parameters
    ----------
    law
        Starting structure (``"paper"``, ``"base"`` or a :class:`BitRockLaw`).
    values
        Calibrated starting values (see :class:`Diagnosis`).
    max_steps
        Most effects added.
    options
        Passed to every :class:`Diagnosis` (``effects``, ``n_folds``, ``gap_s``, ``threshold``,
        data preparation).

    Attributes
    ----------
    steps_ : list of AutoStep
        One per model version, the starting model first.
    diagnoses_ : list of Diagnosis
        The fitted diagnosis of each step (same order), for figures and further analysis.
    added_ : list of str
        Effects added, in order.
    final_law_ : BitRockLaw
    final_values_ : dict
    """

    def __init__(self, law: str | BitRockLaw = "paper", values: dict[str, float] | None = None,
                 max_steps: int = 5, effects: Sequence[str] | None = None,
                 **options: Any) -> None:
        self.law = law
        self.values = values
        self.max_steps = max_steps
        self.effects = effects
        self.options = options

    def fit(self, data: Measurements | pd.DataFrame) -> AutoDiagnosis:
        """Run the loop; returns self."""
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ConfigError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        law = self.law if isinstance(self.law, BitRockLaw) else BitRockLaw.named(self.law)
        values = self.values
        steps: list[AutoStep] = []
        diagnoses: list[Diagnosis] = []
        self.options = dict(self.options)
        gap = self.options.pop("gap_s", None)
        effects = list(self.effects) if self.effects is not None else None
        for _ in range(self.max_steps + 1):
            remaining = None if effects is None else [e for e in effects
                                                      if e not in law.effect_names]
            diagnosis = Diagnosis(law, values=values, effects=remaining, gap_s=gap,
                                  **self.options).fit(data)
            gap = diagnosis.gap_s_  # keep the first step's gap for comparable versions
            if diagnosis.smoothing_.window_s is not None:
                # ... and its smoothing: every version is scored on the same samples.
                self.options["smoothing"] = diagnosis.smoothing_.window_s
            report = diagnosis.to_dict()
            step = AutoStep(law.label, law.effect_names, diagnosis.baseline_["cv_rmse_Nm"],
                            diagnosis.baseline_["fold_rmse_Nm"],
                            diagnosis.baseline_["fit_rmse_Nm"], diagnosis.verdict_, report,
                            dict(diagnosis.baseline_["parameters"]))
            steps.append(step)
            diagnoses.append(diagnosis)
            logger.info("auto step %d: %s, CV RMSE %.4g N m, adds %s", len(steps), law.label,
                        step.cv_rmse_Nm, step.added)
            if diagnosis.verdict_ is None or len(steps) > self.max_steps:
                step.added = None if len(steps) > self.max_steps else step.added
                break
            winner = next(c for c in diagnosis.candidates_ if c["effect"] == diagnosis.verdict_)
            # The next version starts from the winner's fit on the whole record.
            values = {**diagnosis.scores_[winner["effect"]].full.values}
            law = law.with_effects(diagnosis.verdict_)
        self.steps_ = steps
        self.diagnoses_ = diagnoses
        self.added_ = [s.added for s in steps if s.added is not None]
        self.final_law_ = law
        self.final_values_ = dict(steps[-1].parameters)
        return self

    def table(self) -> pd.DataFrame:
        """One row per model version: label, CV RMSE, fold spread, in-sample RMSE, added."""
        rows = []
        for step in self.steps_:
            folds = np.array(step.fold_rmse_Nm)
            rows.append({"model": step.label, "cv_rmse_Nm": step.cv_rmse_Nm,
                         "fold_min_Nm": float(folds.min()), "fold_max_Nm": float(folds.max()),
                         "fit_rmse_Nm": step.fit_rmse_Nm, "adds": step.added or ""})
        return pd.DataFrame(rows)

    def to_dict(self) -> dict[str, Any]:
        return {"steps": [{"model": s.label, "effects": s.effects, "cv_rmse_Nm": s.cv_rmse_Nm,
                           "fold_rmse_Nm": s.fold_rmse_Nm, "fit_rmse_Nm": s.fit_rmse_Nm,
                           "adds": s.added, "parameters": s.parameters,
                           "diagnosis": s.diagnosis} for s in self.steps_],
                "added": self.added_, "final_model": self.final_law_.label}
