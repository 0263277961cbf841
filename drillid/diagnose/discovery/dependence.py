"""Where the unexplained residual lives: its dependence on every variable, tested.

Each *candidate* is a variable of :mod:`~drillid.diagnose.discovery.variables` with a *kind*
of dependence and a small basis of columns:

``level``
    a piecewise-linear function of the variable (hat functions on its quintiles): speed,
    acceleration, torque level, WOB, top speed; the cycle phase by its first three harmonics;
``trend``
    a quadratic in time or depth;
``step``
    one step in time or depth, its position chosen on the training samples of every fold;
``order k``
    the bit angle's k-th order, ``T_model sin(k theta)`` and ``T_model cos(k theta)`` for
    ``k = 1 ..`` :data:`MAX_ORDER` (a torque modulated k times per revolution);
``interaction``
    a product: WOB times speed, WOB times the torque level, the branch times speed;
``lag``
    the speed channel recorded ``tau`` late: ``tau a dT/dw`` (a delay of the torque channel is
    the same with ``tau < 0``).

The statistic is the **variance explained out of sample**: contiguous time blocks with a gap
(the diagnosis's folds, :func:`drillid.diagnose.crossval.block_folds`), least squares on the
training blocks, ``1 - SSE / SST`` pooled over the test blocks, SST about the training mean.

One finding at a time
---------------------
The search runs in rounds: the best candidate of a round is a finding when it passes the
test below; its fit is then taken out of the residual and the next round searches what is
left, so that a dependence the first one induces (a modulated torque makes the bit's
acceleration follow it) is not reported as a second finding. A finding's variance explained
is its round's score times the share of the original residual's variance left at that round.
The candidate table (``scores_``) is the first round's: every candidate on the raw residual.

Null
----
Every candidate is scored on ``n_null`` null residuals too, and the largest score over all
candidates of each null residual forms the null distribution of the *maximum*: a finding's
p-value is the fraction of null maxima at least as large (with the +1 rule), which holds the
family-wise false-finding rate of the whole search at ``level``. The null residuals are built
the same way on the record:

* for variables of the motion and the channels, the record's own residual **shifted in time**
  circularly (a blocked permutation: the residual keeps its spectrum and every structure of its
  own, and only its alignment with the variable is broken);
* for the clock (time, depth), a shift would move a step inside the record; those candidates
  are scored on **surrogate residuals** of the noise model
  (:meth:`~drillid.diagnose.discovery.noise.NoiseModel.surrogates`), whose slow wander is what
  eta gives.

A finding also needs :data:`MIN_EXPLAINED` of the variance out of sample: a long record makes a
negligible dependence significant, and a diagnosis must not send the user after it. A law
fitted to noisy records leaves a little structure of its own (its parameters' and the
acceleration estimate's errors repeat with the stick-slip cycle), which the shifted residual
keeps but no longer aligns: measured on records with nothing hidden, it explains up to about
2.5 % out of sample (the cycle's phase), hence 5 %.

The angle domain
----------------
For the orders, the residual is also resampled uniformly in the bit's angle (order tracking)
and Thomson's harmonic F-test (:func:`drillid.diagnose.spectral.harmonic_f_test`) gives the
line at each order; a time-domain spectrum smears it over every speed the bit turns at. Its
F statistic and p-value are reported in the finding's ``detail``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from drillid.diagnose.crossval import Fold
from drillid.diagnose.discovery.variables import RecordVariables

logger = logging.getLogger(__name__)

__all__ = ["DEFAULT_LEVEL", "DEFAULT_NULLS", "MAX_ORDER", "MIN_EXPLAINED", "Candidate",
           "DependenceSearch", "Finding", "candidates", "order_spectrum"]

#: Family-wise false-finding rate of the search.
DEFAULT_LEVEL = 0.05
#: Null residuals (shifted and surrogate) per search.
DEFAULT_NULLS = 199
#: Fraction of the residual's variance a finding must explain out of sample.
MIN_EXPLAINED = 0.05
#: Highest order of the bit angle tested.
MAX_ORDER = 4
#: Most findings of one search (one round each).
MAX_FINDINGS = 4
#: Knots of the piecewise-linear level bases (quantiles of the variable).
LEVEL_QUANTILES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
#: Candidate step positions per fold (quantiles of the training samples' coordinate).
STEP_POSITIONS = 40
#: Shortest stretch of samples on either side of a step (fraction of the training samples).
STEP_MARGIN = 0.05
#: Angle-domain samples per revolution of the order spectrum.
ANGLE_SAMPLES_PER_REVOLUTION = 16


@dataclass
class Candidate:
    """One (variable, kind) of the search.

    Attributes
    ----------
    variable
        The variable (or ``a x b`` for an interaction).
    kind
        ``level``, ``trend``, ``step``, ``order k``, ``interaction`` or ``lag``.
    description
        In words, for reports.
    basis
        Columns (n, p), without the intercept; None for a step (chosen per fold).
    null
        ``"shift"`` or ``"surrogate"`` (module docstring).
    coordinate
        For a step: the coordinate the step is in.
    """

    variable: str
    kind: str
    description: str
    basis: np.ndarray | None
    null: str = "shift"
    coordinate: np.ndarray | None = None


@dataclass
class Finding:
    """A dependence of the residual the null does not explain.

    Attributes
    ----------
    variable, kind
        As in :class:`Candidate`.
    variance_explained
        Fraction of the residual's variance explained out of sample.
    p_value
        Family-wise p-value (module docstring).
    detail
        Kind-specific: the order's F-test, a step's position, a lag's delay, the fitted
        coefficients and the description.
    """

    variable: str
    kind: str
    variance_explained: float
    p_value: float
    detail: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"variable": self.variable, "kind": self.kind,
                "variance_explained": self.variance_explained, "p_value": self.p_value,
                "detail": dict(self.detail)}

    def words(self) -> str:
        """The finding in one line."""
        text = self.detail.get("description", f"{self.kind} in {self.variable}")
        return (f"{text}: explains {self.variance_explained:.1%} of the residual's variance out "
                f"of sample (p = {self.p_value:.2g})")


# ---------------------------------------------------------------------------------- bases
def _hats(x: np.ndarray) -> np.ndarray | None:
    """Piecewise-linear hat functions on the quantile knots of ``x``, one dropped (the
    intercept takes it); None when ``x`` has too few distinct values."""
    knots = np.unique(np.quantile(x, LEVEL_QUANTILES))
    if knots.size < 3:
        return None
    columns = []
    for k in range(1, knots.size):
        hat = np.zeros_like(x, dtype=float)
        left, centre = knots[k - 1], knots[k]
        rising = (x >= left) & (x <= centre)
        hat[rising] = (x[rising] - left) / (centre - left)
        if k + 1 < knots.size:
            right = knots[k + 1]
            falling = (x > centre) & (x <= right)
            hat[falling] = (right - x[falling]) / (right - centre)
        else:
            hat[x > centre] = 1.0
        columns.append(hat)
    return np.column_stack(columns)


def _standard(x: np.ndarray) -> np.ndarray:
    spread = float(np.std(x))
    return (x - float(np.mean(x))) / (spread if spread > 0 else 1.0)


def candidates(variables: RecordVariables, max_order: int = MAX_ORDER) -> list[Candidate]:
    """Every candidate the record's variables allow (module docstring)."""
    values = variables.values
    model = variables.model_torque
    level = model / float(np.mean(model))
    found: list[Candidate] = []

    def add_level(name: str, words: str) -> None:
        basis = _hats(values[name])
        if basis is not None:
            found.append(Candidate(name, "level", f"the residual varies with {words}", basis))

    add_level("bit_speed_rad_s", "the bit speed")
    add_level("bit_acceleration_rad_s2", "the bit acceleration")
    add_level("torque_model_Nm", "the torque level")
    speed = _standard(values["bit_speed_rad_s"])
    branch = values["branch"]
    found.append(Candidate("branch x bit_speed_rad_s", "interaction",
                           "the two branches of the torque-speed loop differ, by speed",
                           np.column_stack([branch, branch * speed])))
    for name, words in (("wob_N", "the weight on bit"), ("top_speed_rad_s", "the top speed")):
        if name in values:
            add_level(name, words)
    if "wob_N" in values:
        wob = _standard(values["wob_N"])
        found.append(Candidate("wob_N x bit_speed_rad_s", "interaction",
                               "the residual grows with the weight on bit times the bit speed",
                               np.column_stack([wob, wob * speed])))
        found.append(Candidate("wob_N x torque_model_Nm", "interaction",
                               "the torque scales with the weight on bit",
                               np.column_stack([wob, wob * level])))
    for name, words in (("time_s", "time"), ("depth_m", "depth")):
        if name not in values:
            continue
        coordinate = values[name]
        x = _standard(coordinate)
        found.append(Candidate(name, "trend", f"the residual trends with {words}",
                               np.column_stack([x, x**2]), null="surrogate"))
        found.append(Candidate(name, "step", f"the torque steps at one {words}", None,
                               null="surrogate", coordinate=coordinate))
    angle = values["bit_angle_rad"]
    for order in range(1, max_order + 1):
        found.append(Candidate(
            "bit_angle_rad", f"order {order}",
            "the torque is modulated " + {1: "once", 2: "twice"}.get(order, f"{order} times")
            + " per bit revolution",
            np.column_stack([level * np.sin(order * angle), level * np.cos(order * angle)])))
    if "cycle_phase" in values:
        phase = values["cycle_phase"]
        good = np.isfinite(phase)
        phase = np.where(good, phase, 0.0)
        columns = []
        for harmonic in (1, 2, 3):
            columns += [np.sin(2 * np.pi * harmonic * phase) * good,
                        np.cos(2 * np.pi * harmonic * phase) * good]
        columns.append(good.astype(float))
        found.append(Candidate("cycle_phase", "level",
                               "the residual repeats with the stick-slip cycle",
                               np.column_stack(columns)))
    slope = variables.law_slope
    if slope.size and np.all(np.isfinite(slope)):
        found.append(Candidate("bit_speed_rad_s", "lag",
                               "the speed channel is recorded late (or the torque channel early)",
                               (slope * values["bit_acceleration_rad_s2"])[:, None]))
    return found


# ---------------------------------------------------------------------------------- scoring
def _fold_scores(basis: np.ndarray, y: np.ndarray, folds: Sequence[Fold]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Pooled SSE and SST over the folds' test blocks for every column of ``y`` (n, m)."""
    sse = np.zeros(y.shape[1])
    sst = np.zeros(y.shape[1])
    design = np.column_stack([np.ones(basis.shape[0]), basis])
    for fold in folds:
        train, test = fold.train, fold.test
        coefficients, *_ = np.linalg.lstsq(design[train], y[train], rcond=None)
        error = y[test] - design[test] @ coefficients
        sse += np.sum(error**2, axis=0)
        sst += np.sum((y[test] - np.mean(y[train], axis=0)) ** 2, axis=0)
    return sse, sst


def _step_scores(coordinate: np.ndarray, y: np.ndarray, folds: Sequence[Fold]
                 ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Pooled SSE and SST of the best single step (chosen on each fold's training samples),
    and the chosen positions per fold."""
    sse = np.zeros(y.shape[1])
    sst = np.zeros(y.shape[1])
    chosen = []
    for fold in folds:
        train = np.flatnonzero(fold.train)
        order = train[np.argsort(coordinate[train], kind="stable")]
        x = coordinate[order]
        yt = y[order]
        n = x.size
        cumulative = np.cumsum(yt, axis=0)
        total = cumulative[-1]
        margin = max(2, int(STEP_MARGIN * n))
        splits = np.unique(np.linspace(margin, n - margin, STEP_POSITIONS).astype(int))
        left_n = splits.astype(float)[:, None]
        left_sum = cumulative[splits - 1]
        right_sum = total[None, :] - left_sum
        # Between-group sum of squares: the SSE reduction of a step at each split.
        gain = left_sum**2 / left_n + right_sum**2 / (n - left_n) - total[None, :] ** 2 / n
        best = np.argmax(gain, axis=0)
        position = 0.5 * (x[splits[best] - 1] + x[splits[best]])
        chosen.append(position)
        left_mean = left_sum[best, np.arange(y.shape[1])] / left_n[best, 0]
        right_mean = right_sum[best, np.arange(y.shape[1])] / (n - left_n[best, 0])
        test = np.flatnonzero(fold.test)
        above = coordinate[test][:, None] > position[None, :]
        predicted = np.where(above, right_mean[None, :], left_mean[None, :])
        sse += np.sum((y[test] - predicted) ** 2, axis=0)
        sst += np.sum((y[test] - np.mean(y[train], axis=0)) ** 2, axis=0)
    return sse, sst, chosen


def _explained(candidate: Candidate, y: np.ndarray, folds: Sequence[Fold]) -> np.ndarray:
    if candidate.kind == "step":
        sse, sst, _ = _step_scores(candidate.coordinate, y, folds)
    else:
        sse, sst = _fold_scores(candidate.basis, y, folds)
    return 1.0 - sse / np.where(sst > 0, sst, np.inf)


def _fitted(candidate: Candidate, y: np.ndarray, detail: dict[str, Any]) -> np.ndarray:
    """The least-squares fit of ``candidate`` to ``y`` on every sample, without its mean."""
    if candidate.kind == "step":
        basis = (candidate.coordinate > detail["position"]).astype(float)[:, None]
    else:
        basis = candidate.basis
    design = np.column_stack([np.ones(y.size), basis])
    coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
    return design[:, 1:] @ coefficients[1:]


def order_spectrum(variables: RecordVariables, max_order: int = MAX_ORDER
                   ) -> dict[int, dict[str, float]]:
    """Thomson's harmonic F-test at each order, on the residual resampled in the angle domain.

    The relative residual on the judged samples is interpolated onto a uniform grid of the bit
    angle (:data:`ANGLE_SAMPLES_PER_REVOLUTION` per revolution) where the angle increases; the
    F-test's "frequency" is then in cycles per radian and order ``k`` sits at ``k / (2 pi)``.
    """
    from drillid.diagnose.spectral import harmonic_f_test

    angle = variables.values["bit_angle_rad"]
    relative = variables.residual / variables.model_torque
    order = np.argsort(angle, kind="stable")
    angle, relative = angle[order], relative[order]
    keep = np.concatenate([[True], np.diff(angle) > 1e-9])
    angle, relative = angle[keep], relative[keep]
    per_radian = ANGLE_SAMPLES_PER_REVOLUTION / (2.0 * np.pi)
    n = int((angle[-1] - angle[0]) * per_radian)
    if n < 64:
        return {}
    grid = angle[0] + np.arange(n) / per_radian
    resampled = np.interp(grid, angle, relative)
    spectrum = harmonic_f_test(resampled, per_radian)
    result = {}
    for k in range(1, max_order + 1):
        target = k / (2.0 * np.pi)
        index = int(np.argmin(np.abs(spectrum.frequency_hz - target)))
        statistic = float(spectrum.f_statistic[index])
        result[k] = {"f_statistic": statistic, "p_value": spectrum.p_value(statistic),
                     "relative_amplitude": float(spectrum.amplitude[index])}
    return result


@dataclass
class DependenceSearch:
    """The search of the module docstring on one record.

    Parameters
    ----------
    n_null
        Null residuals (each kind).
    level
        Family-wise false-finding rate.
    min_explained
        Variance a finding must explain out of sample.
    seed
        Seed of the shifts.

    Attributes
    ----------
    findings_ : list of Finding
        Best first (by variance explained); empty when nothing is found.
    scores_ : list of dict
        Every candidate's variable, kind, variance explained and p-value.
    null_maxima_ : ndarray
        The null distribution of the maximum.
    """

    n_null: int = DEFAULT_NULLS
    level: float = DEFAULT_LEVEL
    min_explained: float = MIN_EXPLAINED
    seed: int = 0

    def fit(self, variables: RecordVariables, folds: Sequence[Fold],
            surrogate: Callable[[int], np.ndarray] | None = None) -> DependenceSearch:
        """Search the residual's dependences, one finding at a time (module docstring);
        ``surrogate(count)`` gives noise-model residuals on the judged samples, shape
        (count, n) (None: the clock's candidates use shifts too)."""
        y0 = np.asarray(variables.residual, dtype=float)
        total = float(np.var(y0))
        found = candidates(variables)
        drawn = None if surrogate is None else np.asarray(surrogate(self.n_null)).T
        remaining = list(range(len(found)))
        current = y0.copy()
        findings: list[Finding] = []
        rounds = []
        for _ in range(MAX_FINDINGS):
            observed, maxima = self._round(found, remaining, current, drawn, folds)
            share = float(np.var(current)) / total if total > 0 else 0.0
            rounds.append({"candidates": [(found[i].variable, found[i].kind) for i in remaining],
                           "explained": (observed * share).tolist(),
                           "null_quantile": float(np.quantile(maxima, 1 - self.level)) * share})
            if not findings:
                self.null_maxima_ = maxima
                self.scores_ = sorted(
                    ({"variable": found[i].variable, "kind": found[i].kind,
                      "variance_explained": float(observed[k]),
                      "p_value": float((1 + np.sum(maxima >= observed[k])) / (1 + self.n_null))}
                     for k, i in enumerate(remaining)), key=lambda s: -s["variance_explained"])
            best = int(np.argmax(observed))
            index = remaining[best]
            p_value = float((1 + np.sum(maxima >= observed[best])) / (1 + self.n_null))
            explained = float(observed[best]) * share
            if p_value > self.level or explained < self.min_explained:
                break
            candidate = found[index]
            view = replace(variables, residual=current)
            detail = self._detail(candidate, view, folds)
            detail["round"] = len(findings) + 1
            findings.append(Finding(candidate.variable, candidate.kind, explained, p_value,
                                    detail))
            # The next round looks at what this finding leaves: a dependence it induces (the
            # bit's acceleration follows a modulated torque) is not a finding of its own.
            current = current - _fitted(candidate, current, detail)
            remaining.pop(best)
            if not remaining:
                break
        if any(f.variable == "bit_angle_rad" for f in findings):
            spectrum = order_spectrum(variables)
            for finding in findings:
                if finding.variable == "bit_angle_rad":
                    order = int(finding.kind.split()[1])
                    finding.detail["angle_domain_f_test"] = spectrum.get(order, {})
        self.candidates_ = found
        self.rounds_ = rounds
        self.findings_ = findings
        logger.info("dependence search: %d candidates, %d findings in %d rounds", len(found),
                    len(findings), len(rounds))
        return self

    def _round(self, found: Sequence[Candidate], remaining: Sequence[int], y: np.ndarray,
               drawn: np.ndarray | None, folds: Sequence[Fold]) -> tuple[np.ndarray, np.ndarray]:
        """Every remaining candidate's out-of-sample score on ``y`` and the null maxima."""
        n = y.size
        rng = np.random.default_rng(np.random.SeedSequence([int(self.seed), 104729]))
        shifts = rng.integers(n // 10, n - n // 10, size=self.n_null)
        shifted = np.column_stack([y] + [np.roll(y, int(s)) for s in shifts])
        surrogates = None if drawn is None else np.column_stack([y, drawn])
        observed = np.empty(len(remaining))
        null = np.full((len(remaining), self.n_null), -np.inf)
        for k, i in enumerate(remaining):
            candidate = found[i]
            source = (surrogates if candidate.null == "surrogate" and surrogates is not None
                      else shifted)
            explained = _explained(candidate, source, folds)
            observed[k] = explained[0]
            null[k] = explained[1:]
        return observed, np.max(null, axis=0)

    @staticmethod
    def _detail(candidate: Candidate, variables: RecordVariables,
                folds: Sequence[Fold]) -> dict[str, Any]:
        y = variables.residual
        detail: dict[str, Any] = {"description": candidate.description, "null": candidate.null}
        if candidate.kind == "step":
            everything = [Fold(0, 0.0, 0.0, np.ones(y.size, bool), np.ones(y.size, bool))]
            _, _, chosen = _step_scores(candidate.coordinate, y[:, None], everything)
            position = float(chosen[0][0])
            above = candidate.coordinate > position
            detail.update({"position": position,
                           "change_Nm": float(np.mean(y[above]) - np.mean(y[~above]))})
        elif candidate.basis is not None:
            design = np.column_stack([np.ones(y.size), candidate.basis])
            coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
            detail["coefficients"] = [float(c) for c in coefficients[1:]]
            if candidate.kind == "lag":
                detail["delay_s"] = float(coefficients[1])
            if candidate.kind.startswith("order"):
                # The columns are T_model / mean(T_model) times sin and cos.
                amplitude = float(np.hypot(*coefficients[1:3]))
                detail["amplitude_Nm"] = amplitude
                detail["relative_amplitude"] = amplitude / float(np.mean(variables.model_torque))
                detail["phase_rad"] = float(math.atan2(coefficients[2], coefficients[1]))
        return detail
