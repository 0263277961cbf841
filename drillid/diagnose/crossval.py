"""Cross-validation over contiguous time blocks, and the significance rule of the diagnosis.

Why blocks, and why a gap
-------------------------
The residual of a law fit is dominated by the fluctuation eta (Eq. 13-15), a correlated process
whose PSD peaks near 0.27 Hz: neighbouring samples carry nearly the same residual. Random
K-fold splits would put the neighbours of every test sample into the training set, and a model
with one more parameter would "predict" them by fitting the local eta; information criteria
(AIC, BIC) count 30 000 samples where there are a few hundred independent ones and find
effects that are not there. drillid therefore splits the record into ``n_folds`` contiguous
time blocks of equal length; fold ``k`` is tested on block ``k`` and trained on every usable
sample farther than ``gap_s`` from it, so no autocorrelated neighbour leaks across the edge.

The default gap is three correlation times of the baseline residual (:func:`correlation_time`,
the integral of its autocorrelation up to the first zero crossing), at least
:data:`MIN_GAP_S` = 5 s (a bit more than the 3.7-s period at the peak of eta's PSD, 0.27 Hz,
and about half a field stick-slip cycle), and at most a quarter of a block.

The significance rule
---------------------
Let ``MSE_k`` be the test mean-square error of fold ``k``. A candidate model

* removes a fraction ``improvement = 1 - sum_k n_k MSE_k(cand) / sum_k n_k MSE_k(base)`` of
  the cross-validated mean-square error (pooled over folds, ``n_k`` test samples), and
* improves fold ``k`` when its ``MSE_k`` is lower than the baseline's by more than the
  threshold (relative).

It is **significant** when ``improvement > threshold`` **and** it improves at least
:func:`required_folds` ``(K) = max(2, ceil(0.75 K))`` folds (4 of 5 by default). The
threshold is :data:`IMPROVEMENT_THRESHOLD` = 2 % of the mean-square error. Why these numbers:

* *Most folds, not the mean.* An effect that is really missing improves every part of the
  record; a spurious one absorbs a slow wander of eta in some blocks and loses in others. A mean
  over folds can be carried by one block with a large eta excursion; the fold count cannot.
* *2 %.* A 2 % reduction of the mean-square error is a 1 % reduction of the RMS error, about
  the size of eta's own modelling uncertainty at the paper's PSD (std 1.4 %); on records with no
  hidden effect the largest spurious pooled improvement measured over the whole library was
  below 0.3 % (:mod:`tests.diagnose.test_hidden_effects` checks the null cases at 1 and 5 times
  the paper's eta).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from drillid.diagnose.fitting import FitOutcome, WeightedLawProblem
from drillid.errors import ConfigError, DataError

logger = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_FOLDS",
    "IMPROVEMENT_THRESHOLD",
    "CVScore",
    "Fold",
    "block_folds",
    "check_folds",
    "compare_scores",
    "correlation_time",
    "cross_validate",
    "required_folds",
    "significance",
]

#: Default number of contiguous blocks.
DEFAULT_FOLDS = 5
#: Minimum relative reduction of the mean-square error (pooled, and per improved fold).
IMPROVEMENT_THRESHOLD = 0.02
#: Smallest gap between a test block and its training samples [s].
MIN_GAP_S = 5.0
#: Number of correlation times in the default gap.
GAP_CORRELATION_TIMES = 3.0


def check_folds(n_folds: object) -> int:
    """``n_folds`` as an int if it is a usable number of cross-validation blocks.

    Raises
    ------
    ConfigError
        Unless ``n_folds`` is an integer of at least 2: each block is predicted by a fit on the
        others, so one block leaves nothing to fit on (and none divides the record by zero).
    """
    if isinstance(n_folds, bool) or not isinstance(n_folds, int | np.integer) or n_folds < 2:
        raise ConfigError(f"the cross-validation needs an integer number of blocks of at least "
                          f"2 (n_folds, --folds), got {n_folds!r}; the default is "
                          f"{DEFAULT_FOLDS}")
    return int(n_folds)


def required_folds(n_folds: int) -> int:
    """Folds that must improve for a candidate to be significant: ``max(2, ceil(0.75 K))``."""
    return max(2, math.ceil(0.75 * n_folds))


@dataclass
class Fold:
    """One fold over the usable samples of a record.

    Attributes
    ----------
    index
        Fold number (0-based).
    start_s, end_s
        Time span of the test block.
    test
        Mask over the usable samples: the test block.
    train
        Mask over the usable samples: the training set (outside the block and its gaps).
    """

    index: int
    start_s: float
    end_s: float
    test: np.ndarray
    train: np.ndarray


def correlation_time(residual: np.ndarray, dt: float) -> float:
    """Integral correlation time [s] of ``residual``, up to the first zero of its autocorrelation.

    The residual is taken as a sequence on a grid of step ``dt`` (gaps from masked stick
    samples are ignored: the estimate only sets the gap between blocks).
    """
    x = np.asarray(residual, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 16:
        return 0.0
    x = x - x.mean()
    n = x.size
    size = 1 << (2 * n - 1).bit_length()
    spectrum = np.fft.rfft(x, size)
    acf = np.fft.irfft(spectrum * np.conj(spectrum), size)[:n]
    if acf[0] <= 0:
        return 0.0
    acf = acf / acf[0]
    below = np.flatnonzero(acf <= 0.0)
    last = int(below[0]) if below.size else n
    return float(dt * (0.5 + np.sum(acf[1:last])))


def block_folds(time: np.ndarray, n_folds: int = DEFAULT_FOLDS, gap_s: float = 0.0,
                span: tuple[float, float] | None = None) -> list[Fold]:
    """Contiguous, equal-length time blocks over ``span`` (default the range of ``time``).

    Parameters
    ----------
    time
        Times of the usable samples.
    n_folds
        Number of blocks (at least 2).
    gap_s
        Samples closer than this to a test block are left out of its training set.
    span
        Time range split into blocks (the whole record, so blocks have equal durations even
        when stick phases remove samples unevenly).
    """
    n_folds = check_folds(n_folds)
    if not (math.isfinite(gap_s) and gap_s >= 0):
        raise ConfigError(f"gap_s must be a non-negative number of seconds, got {gap_s!r}")
    time = np.asarray(time, dtype=float)
    start, end = (float(time.min()), float(time.max())) if span is None else span
    edges = np.linspace(start, end, n_folds + 1)
    block = (end - start) / n_folds
    if gap_s > 0.5 * block:
        raise ConfigError(
            f"the gap of {gap_s:g} s is more than half a block ({block:g} s); use fewer folds "
            "or a shorter gap"
        )
    folds = []
    for k in range(n_folds):
        low, high = edges[k], edges[k + 1]
        test = (time >= low) & ((time < high) if k < n_folds - 1 else (time <= high))
        train = (time < low - gap_s) | (time > high + gap_s)
        if test.sum() < 10 or train.sum() < 10:
            raise DataError(
                f"fold {k + 1} of {n_folds} has {int(test.sum())} test and {int(train.sum())} "
                "training samples; use fewer folds or a longer record"
            )
        folds.append(Fold(k, float(low), float(high), test, train))
    return folds


@dataclass
class CVScore:
    """Cross-validated error of one model.

    Attributes
    ----------
    fold_mse
        Test mean-square error of every fold [N m^2].
    fold_counts
        Test samples in every fold.
    fold_values
        Fitted parameters of every fold.
    full
        The fit on every usable sample.
    fold_converged
        Whether Ipopt converged on each fold's fit (an unconverged fit keeps its best point).
    """

    fold_mse: np.ndarray
    fold_counts: np.ndarray
    fold_values: list[dict[str, float]]
    full: FitOutcome
    fit_rmse_Nm: float
    residual: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    fold_converged: list[bool] = field(default_factory=list)

    @property
    def converged(self) -> bool:
        """Every fit of this score (the full one and each fold's) converged."""
        return bool(self.full.success and all(self.fold_converged))

    @property
    def cv_mse(self) -> float:
        return float(np.sum(self.fold_counts * self.fold_mse) / np.sum(self.fold_counts))

    @property
    def cv_rmse_Nm(self) -> float:
        return math.sqrt(self.cv_mse)

    @property
    def fold_rmse_Nm(self) -> np.ndarray:
        return np.sqrt(self.fold_mse)

    def jackknife_std(self, name: str) -> float:
        """Delete-a-block jackknife standard error of parameter ``name`` over the folds.

        Each fold leaves one block (and its gaps) out, so the spread of the fold estimates
        measures the parameter's uncertainty with the residual autocorrelation included.
        """
        values = np.array([v[name] for v in self.fold_values])
        k = values.size
        return float(math.sqrt((k - 1) / k * np.sum((values - values.mean()) ** 2)))


def cross_validate(problem: WeightedLawProblem, folds: Sequence[Fold],
                   starts: Sequence[dict[str, float] | np.ndarray],
                   full: FitOutcome | None = None) -> CVScore:
    """Fit on every sample and on each fold's training set; score on the test blocks.

    Fold fits start from the full fit's optimum (a warm start: it only saves iterations; the
    held-out block does not enter the fold's objective). ``starts`` are used for the full fit
    when ``full`` is not given.
    """
    if full is None:
        full = problem.solve(starts)
    measured = problem.measured
    fit_residual = measured - problem.predict(full.z)
    fold_mse, counts, values, converged = [], [], [], []
    for fold in folds:
        outcome = problem.solve([full.z], weights=fold.train.astype(float), fold=True)
        predicted = problem.predict(outcome.z)
        error = measured[fold.test] - predicted[fold.test]
        fold_mse.append(float(np.mean(error**2)))
        counts.append(int(fold.test.sum()))
        values.append(outcome.values)
        converged.append(bool(outcome.success))
    return CVScore(np.array(fold_mse), np.array(counts), values, full,
                   float(np.sqrt(np.mean(fit_residual**2))), fit_residual, converged)


def significance(base_fold_mse: np.ndarray, candidate_fold_mse: np.ndarray,
                 counts: np.ndarray | None = None,
                 threshold: float = IMPROVEMENT_THRESHOLD) -> dict[str, float | int | bool]:
    """The significance rule (module docstring) on per-fold mean-square errors.

    ``counts`` weights the folds in the pooled improvement (test samples per fold; equal
    weights when None). Shared by the law level (torque errors) and the dynamic level
    (:mod:`drillid.diagnose.dynamic`, slow-speed errors).
    """
    base = np.asarray(base_fold_mse, dtype=float)
    candidate = np.asarray(candidate_fold_mse, dtype=float)
    if base.shape != candidate.shape:
        raise ConfigError("the two scores were computed on different folds")
    weights = np.ones_like(base) if counts is None else np.asarray(counts, dtype=float)
    improvement = 1.0 - np.sum(weights * candidate) / np.sum(weights * base)
    per_fold = 1.0 - candidate / base
    improved = int(np.sum(per_fold > threshold))
    n_folds = int(per_fold.size)
    return {
        "improvement": float(improvement),
        "fold_improvements": per_fold.tolist(),
        "folds_improved": improved,
        "n_folds": n_folds,
        "folds_required": required_folds(n_folds),
        "significant": bool(improvement > threshold and improved >= required_folds(n_folds)),
    }


def compare_scores(base: CVScore, candidate: CVScore,
                   threshold: float = IMPROVEMENT_THRESHOLD) -> dict[str, float | int | bool]:
    """Improvement of ``candidate`` over ``base`` and the significance rule (module docstring)."""
    if not np.array_equal(base.fold_counts, candidate.fold_counts):
        raise ConfigError("the two scores were computed on different folds")
    return significance(base.fold_mse, candidate.fold_mse, base.fold_counts, threshold)
