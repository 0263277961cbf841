"""Weighted law fits for the diagnosis: one compiled NLP per law, reused for every fold.

Why not :class:`drillid.identify.lawfit.LawFit` directly
--------------------------------------------------------
Cross-validation fits the same law many times on the same record with different samples held
out. Here the NLP (:class:`drillid.identify.problem.LawProblem`, the one LawFit solves too) is
built once per law over *all* usable samples and a fold is a weight vector (zero on the
held-out block and its gaps), so the Ipopt solver, its compiled derivatives and the data table
are shared by the full fit and every fold: a fold costs Ipopt iterations only. The diagnosis
uses the exact Hessian with a JIT-compiled per-sample loss (many solves share it), a
warm-start solver for folds and continuations, and holds ``b1`` at its default because slip
samples do not determine it. LawFit builds a new problem per fit, which is right for one
calibration but would make a cross-validated diagnosis several times slower.

Data-derived constants of effects (``Effect.fixed``, e.g. the median WOB) are set by
``effect.guess`` on the *whole* record and held fixed in every fold, so a fold never moves the
reference point of an effect.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from drillid.data.prepared import PreparedData
from drillid.errors import DataError, FitError
from drillid.identify.problem import WARM_START_OPTIONS, LawProblem, LawSamples
from drillid.model.law import BitRockLaw

logger = logging.getLogger(__name__)

__all__ = ["FOLD_MAX_ITER", "MAX_ITER", "FitOutcome", "WeightedLawProblem"]

#: Ipopt iteration caps of the full fits and of the warm-started fold fits. Measured on the real
#: lab record (``drillid -v diagnose-lab-report``, 4 steps, 5 folds): with caps of 150 and 60
#: (drillid up to 21f2ec8), 118 fits logged "did not converge" and rejected candidates' scores
#: were distorted (viscous at step 0: -12.1 % instead of 0.0 %); with 3000 and 1000 every fit
#: converges (the page says so), the verdicts and the steps' errors are unchanged to four
#: digits, and the run takes about 100 s instead of 88 s.
MAX_ITER = 3000
FOLD_MAX_ITER = 1000


@dataclass
class FitOutcome:
    """Result of one weighted fit.

    Attributes
    ----------
    values
        Every law parameter (fitted and fixed), by name.
    objective
        Weighted mean squared residual in units of the RMS torque squared (half of it).
    status
        Ipopt return status.
    success
        True when Ipopt converged.
    z
        Normalised unknowns at the optimum (used as warm start).
    """

    values: dict[str, float]
    objective: float
    status: str
    success: bool
    z: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))


class WeightedLawProblem:
    """A least-squares law fit over the usable samples of a record, reusable with weights.

    A thin layer over :class:`drillid.identify.problem.LawProblem` (exact Hessian, JIT-compiled
    per-sample loss, the "guarded" scaling rule) that adds the diagnosis's solve policy: a cold
    and a warm-start solve from every start, a continuation when none converges, and never a
    result worse than its start.

    Parameters
    ----------
    law
        The law to fit.
    prepared
        The record (:func:`drillid.data.prepared.prepare_data`); its ``used`` samples enter.
    fixed
        Parameters held fixed, by name (:func:`drillid.identify.policy.held_fixed`).
    scale_values
        Magnitudes used to normalise the unknowns (a typical start); defaults from the law.
    max_iter, tol
        Ipopt settings.
    fold_max_iter
        Iteration cap of warm-started fold fits (``solve(..., fold=True)``).
    """

    def __init__(self, law: BitRockLaw, prepared: PreparedData, fixed: Mapping[str, float],
                 scale_values: Mapping[str, float] | None = None, max_iter: int = MAX_ITER,
                 tol: float = 1e-8, fold_max_iter: int = FOLD_MAX_ITER) -> None:
        self.law = law
        self.prepared = prepared
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.fold_max_iter = int(fold_max_iter)
        n_free = sum(1 for name in law.parameters.names if name not in fixed)
        used = prepared.used
        self.positions = np.flatnonzero(used)
        n = self.positions.size
        if n_free and n <= 4 * n_free:
            raise DataError(
                f"only {n} usable slip samples for {n_free} parameters; use a longer "
                "record or check the stick threshold and masks"
            )
        samples = LawSamples(prepared.speed[used], prepared.acceleration[used],
                             prepared.time[used], prepared.torque[used],
                             {c: prepared.channels[c][used] for c in law.channels})
        self.core = LawProblem(
            law, samples, fixed, scale_values=scale_values, scaling="guarded", hessian="exact",
            jit=True, name="diagnose_fit",
            ipopt_options={"max_iter": self.max_iter, "tol": self.tol, "acceptable_tol": 1e-6,
                           "acceptable_iter": 5},
        )
        # Fold fits start at the full fit's optimum, a few Ipopt iterations away from theirs;
        # a tighter iteration cap bounds the cost of flat ridges, and the warm-start options
        # keep the start where it is.
        self._fold_options = {**WARM_START_OPTIONS, "max_iter": self.fold_max_iter}
        core = self.core
        self.n = core.n
        self.names = core.names
        self.fixed = core.fixed
        self.free = core.free
        self.torque_scale = core.torque_scale
        self.scales = core.scales
        self.lower = core.lower
        self.upper = core.upper

    def z_of(self, values: Mapping[str, float]) -> np.ndarray:
        return self.core.z_of(values)

    def values_of(self, z: np.ndarray) -> dict[str, float]:
        return self.core.values_of(z)

    # ------------------------------------------------------------------ use
    def solve(self, starts: Sequence[Mapping[str, float] | np.ndarray],
              weights: np.ndarray | None = None, fold: bool = False) -> FitOutcome:
        """Best of the fits from ``starts`` (values or normalised vectors) with ``weights``.

        ``weights`` (one per usable sample, >= 0) select a fold; None uses every sample.
        ``fold`` uses the iteration cap of warm-started fold fits.
        """
        options = self._fold_options if fold else {}
        # Checked once here so that a bad weight vector fails before any solve.
        self.core.normalised_weights(weights)
        outcomes = []
        for start in starts:
            z0 = np.clip(np.asarray(start, dtype=float) if isinstance(start, np.ndarray)
                         else self.z_of(start), self.lower, self.upper)
            solution = self.core.solve(z0, weights, options=options)
            z, objective, status = solution.z, solution.objective, solution.status
            converged = solution.success
            if not converged:
                # A fit stopped early (iteration cap, restoration failure) returns Ipopt's last
                # iterate, which can be worse than where it started; a fit never should be.
                start_objective = self.core.objective(z0, weights)
                if math.isfinite(start_objective) and not start_objective >= objective:
                    z, objective = z0, start_objective
                    status = f"{status} (start kept: better than the last iterate)"
            outcomes.append(FitOutcome(self.values_of(z), objective, status, converged, z))
        if not fold:
            # Starts are often a parent model's optimum with the new effect off. Ipopt's cold
            # barrier pushes such a start off its ridge, and it then converges to a worse local
            # minimum (measured on the 600-s synthetic record: sensor_lag started at lag 0 fitted
            # *worse* than the law without it, RMSE 356 vs 311 N m). The warm-start solver
            # from the same starts keeps them; the best converged point of both is returned.
            for start in starts:
                outcomes.append(self.solve([start], weights, fold=True))
        good = [o for o in outcomes if o.success]
        if not good and not fold:
            # The cold-start fit of hysteresis laws often stops at the iteration cap on a flat
            # ridge; a continuation from its best point with the warm-start solver (small
            # barrier) usually converges in a few tens of iterations.
            best = min((o for o in outcomes if math.isfinite(o.objective)),
                       key=lambda o: o.objective, default=None)
            if best is not None:
                outcomes.append(self.solve([best.z], weights, fold=True))
                good = [o for o in outcomes if o.success]
        if not good:
            # An iteration limit or a restoration failure still leaves a usable point when the
            # objective is finite; prefer it to no answer, but say so.
            finite = [o for o in outcomes if math.isfinite(o.objective)]
            if not finite:
                raise FitError(
                    f"Ipopt failed from every start fitting {self.law.label} "
                    f"({', '.join(o.status for o in outcomes)}); check the data's units and "
                    "masks or use fewer effects"
                )
            best = min(finite, key=lambda o: o.objective)
            log = logger.info if fold else logger.warning
            log("fit of %s did not converge (%s); using the best point found",
                self.law.label, best.status)
            return best
        return min(good, key=lambda o: o.objective)

    def predict(self, z: np.ndarray) -> np.ndarray:
        """Model torque [N m] at every usable sample for normalised unknowns ``z``."""
        return self.core.model(z) * self.torque_scale

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d(model / RMS torque) / dz at every usable sample, shape (n, n_free)."""
        return self.core.jacobian(z)

    @property
    def free_names(self) -> list[str]:
        return self.core.free_names

    @property
    def measured(self) -> np.ndarray:
        return self.prepared.torque[self.prepared.used]
