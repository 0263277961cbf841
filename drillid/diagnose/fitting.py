"""Weighted law fits for the diagnosis: one compiled NLP per law, reused for every fold.

Why not :class:`drillid.identify.lawfit.LawFit` directly
--------------------------------------------------------
Cross-validation fits the same law many times on the same record with different samples held
out. Here the NLP is built once per law over *all* usable samples and a fold is a weight vector
(zero on the held-out block and its gaps), so the Ipopt solver, its compiled derivatives and the
data table are shared by the full fit and every fold: a fold costs Ipopt iterations only. The
formulation follows LawFit's (normalised unknowns, torque in RMS units, exact Hessian from one
SX sample mapped over the record, ``b5 - b4 >= 1e-3``, ``b1`` fixed at its default because slip
samples do not determine it). LawFit builds a new NLP per fit, which is right for one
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

import casadi as ca
import numpy as np

from drillid.errors import DataError, FitError
from drillid.identify.lawfit import PreparedData
from drillid.model.law import BitRockLaw
from drillid.simulate.compiler import cache_dir, find_compiler

logger = logging.getLogger(__name__)

__all__ = ["FitOutcome", "WeightedLawProblem", "default_fixed", "guess_values"]

#: Smallest gap kept between b4 and b5 (Eq. 11 asks 0 < b4 < b5).
EXPONENT_GAP = 1e-3
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
def jit_options() -> dict:
    """Options that JIT-compile the per-sample loss with the system C compiler.

    CasADi writes the generated files to a folder beside the kernel cache, never to the working
    directory, and removes them itself when the function is freed; without a compiler the loss
    runs in CasADi's virtual machine (slower, same numbers).
    """
    if find_compiler() is None:
        logger.warning("no C compiler found: the diagnosis fits run without JIT (slower)")
        return {}
    folder = cache_dir().parent / "jit"
    folder.mkdir(parents=True, exist_ok=True)
    return {"jit": True, "compiler": "shell",
            "jit_options": {"flags": ["-O2"], "verbose": False, "directory": str(folder)}}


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


def default_fixed(law: BitRockLaw, data_frame) -> dict[str, float]:
    """Parameters a diagnosis fit holds: ``b1`` at its default and every effect's data constants.

    ``data_frame`` is what :meth:`Effect.guess` reads (a frame of the usable samples).
    """
    fixed = {"b1": float(law.parameters["b1"].default)}
    for effect in law.effects:
        names = getattr(effect, "fixed", ())
        if not names:
            continue
        guessed = effect.guess(data_frame)
        prefix = effect.parameter_prefix()
        for name in names:
            fixed[prefix + name] = float(guessed[name])
    return fixed


def guess_values(law: BitRockLaw, prepared: PreparedData, fixed: Mapping[str, float],
                 base: Mapping[str, float] | None = None) -> dict[str, float]:
    """Starting values: defaults, effect guesses, then ``base`` (e.g. a fitted parent model).

    Without ``base``, ``beta2`` is set to ``3 / median |a|`` (so the switch ``tanh(beta2 a)``
    acts over the record's accelerations) and ``b0`` to the least-squares torque scale (the law
    is linear in ``b0``), as :meth:`LawFit.guess` does.
    """
    used = prepared.used
    values = law.parameters.defaults()
    frame = prepared.frame[used]
    for effect in law.effects:
        for name, value in effect.guess(frame).items():
            values[effect.parameter_prefix() + name] = float(value)
    if base is None and "beta2" in values:
        typical = float(np.median(np.abs(prepared.acceleration[used])))
        if typical > 0:
            parameter = law.parameters["beta2"]
            values["beta2"] = float(np.clip(3.0 / typical, parameter.lower, parameter.upper))
    if base is not None:
        values.update({k: float(v) for k, v in base.items() if k in values})
    values.update({k: float(v) for k, v in fixed.items()})
    if base is None:
        unit = law.evaluate(prepared.speed[used], prepared.acceleration[used],
                            {**values, "b0": -1.0}, prepared.time[used],
                            {c: v[used] for c, v in prepared.channels.items()})
        denominator = float(np.dot(unit, unit))
        if denominator > 0 and math.isfinite(denominator):
            parameter = law.parameters["b0"]
            b0 = -float(np.dot(unit, prepared.torque[used])) / denominator
            values["b0"] = float(np.clip(b0, parameter.lower, parameter.upper))
    return values


class WeightedLawProblem:
    """A least-squares law fit over the usable samples of a record, reusable with weights.

    Parameters
    ----------
    law
        The law to fit.
    prepared
        The record (:func:`drillid.identify.lawfit.prepare_data`); its ``used`` samples enter.
    fixed
        Parameters held fixed, by name (see :func:`default_fixed`).
    scale_values
        Magnitudes used to normalise the unknowns (a typical start); defaults from the law.
    max_iter, tol
        Ipopt settings.
    fold_max_iter
        Iteration cap of warm-started fold fits (``solve(..., fold=True)``).
    """

    def __init__(self, law: BitRockLaw, prepared: PreparedData, fixed: Mapping[str, float],
                 scale_values: Mapping[str, float] | None = None, max_iter: int = 150,
                 tol: float = 1e-8, fold_max_iter: int = 60) -> None:
        self.law = law
        self.prepared = prepared
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.fold_max_iter = int(fold_max_iter)
        self.fixed = {k: float(v) for k, v in fixed.items()}
        names = law.parameters.names
        unknown = sorted(set(self.fixed) - set(names))
        if unknown:
            raise FitError(f"fixed names {unknown} are not parameters of {law.label}")
        self.names = names
        self.free = [i for i, n in enumerate(names) if n not in self.fixed]
        if not self.free:
            raise FitError("every parameter is fixed: nothing to fit")
        used = prepared.used
        self.positions = np.flatnonzero(used)
        n = self.positions.size
        if n <= 4 * len(self.free):
            raise DataError(
                f"only {n} usable slip samples for {len(self.free)} parameters; use a longer "
                "record or check the stick threshold and masks"
            )
        self.n = n
        torque = prepared.torque[used]
        self.torque_scale = float(np.sqrt(np.mean(torque**2)))
        if not self.torque_scale > 0:
            raise DataError("the measured torque is zero at every usable sample")
        defaults = law.parameters.defaults()
        scale_values = {**defaults, **(scale_values or {})}
        scales = []
        for i in self.free:
            name = names[i]
            magnitude = abs(float(scale_values[name]))
            if law.parameters[name].unit == "N m":
                magnitude = magnitude if magnitude > 0 else 0.1 * self.torque_scale
                magnitude = max(magnitude, 1e-3 * self.torque_scale)
            elif magnitude == 0:
                magnitude = max(abs(law.parameters[name].upper - law.parameters[name].lower)
                                if math.isfinite(law.parameters[name].upper
                                                 - law.parameters[name].lower) else 1.0,
                                1e-12) * 0.1
            scales.append(magnitude)
        self.scales = np.array(scales)
        self.lower = np.array([law.parameters[names[i]].lower for i in self.free]) / self.scales
        self.upper = np.array([law.parameters[names[i]].upper for i in self.free]) / self.scales
        channels = (np.vstack([prepared.channels[c][used] for c in law.channels])
                    if law.channels else np.zeros((0, n)))
        self._table = np.vstack([prepared.speed[used][None, :],
                                 prepared.acceleration[used][None, :],
                                 prepared.time[used][None, :], channels,
                                 (torque / self.torque_scale)[None, :]])
        self._build()

    # ------------------------------------------------------------------ NLP
    def _build(self) -> None:
        law, n = self.law, self.n
        n_channels = len(law.channels)
        z1 = ca.SX.sym("z", len(self.free))
        w, a, t, channels, _ = law.symbols()
        torque, weight = ca.SX.sym("T"), ca.SX.sym("weight")
        p1 = self._parameters_of(z1)
        model1 = law.expression(w, a, t, channels, p1) / self.torque_scale
        residual1 = torque - model1
        loss1 = 0.5 * weight * residual1**2
        inputs1 = [z1, w, a, t, channels, torque, weight]
        # One SX sample with exact gradient and Hessian, mapped with the unknowns shared and the
        # outputs summed: a compiled-graph loop, far cheaper than differentiating a mapped MX.
        sample = ca.Function("sample", inputs1, [loss1, ca.gradient(loss1, z1),
                                                 ca.hessian(loss1, z1)[0]], jit_options())
        per_sample = ca.Function("per_sample", inputs1[:-1],
                                 [model1, ca.jacobian(model1, z1)])
        summed = sample.map(n, [True] + [False] * 6, [True, True, True])
        each = per_sample.map(n, [True] + [False] * 5, [False, False])
        z = ca.MX.sym("z", len(self.free))
        weights = ca.MX.sym("weights", 1, n)
        table = ca.DM(self._table)
        chan = table[3:3 + n_channels, :] if n_channels else ca.DM(0, n)
        args = [z, table[0, :], table[1, :], table[2, :], chan, table[3 + n_channels, :]]
        loss, gradient, hessian = summed(*args, weights)
        model, jacobian = each(*args)
        p = self._parameters_of(z)
        constraints = []
        if "b4" in self.names and "b5" in self.names:
            constraints.append(p[self.names.index("b5")] - p[self.names.index("b4")])
        g = ca.vertcat(*constraints) if constraints else ca.MX(0, 1)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", g.numel())
        hess_lag = ca.Function("hess_lag", [z, weights, lam_f, lam_g],
                               [ca.triu(lam_f * hessian)],
                               ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        grad_f = ca.Function("grad_f", [z, weights], [loss, gradient], ["x", "p"],
                             ["f", "grad_f_x"])
        options = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                   "ipopt.max_iter": self.max_iter, "ipopt.tol": self.tol,
                   "ipopt.acceptable_tol": 1e-6, "ipopt.acceptable_iter": 5,
                   "hess_lag": hess_lag, "grad_f": grad_f}
        nlp = {"x": z, "p": weights, "f": loss, "g": g}
        self._solver = ca.nlpsol("diagnose_fit", "ipopt", nlp, options)
        # Fold fits start at the full fit's optimum, a few Ipopt iterations away from theirs;
        # a separate solver with a tighter iteration cap bounds the cost of flat ridges.
        # Ipopt's defaults (barrier mu_init = 0.1, start pushed 1e-2 into the box) throw a warm
        # start away: the first barrier steps pull the unknowns towards the middle of their
        # bounds, and with the iteration cap the fold fit ended far *worse* than its start
        # (measured: train RMSE 242 -> 415 N m for stiction on 200 s of the synthetic record).
        # A small initial barrier and bound push keep the warm start where it is.
        self._fold_solver = ca.nlpsol("diagnose_fold_fit", "ipopt", nlp, {
            **options, "ipopt.max_iter": self.fold_max_iter, "ipopt.mu_init": 1e-6,
            "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8})
        self._loss = ca.Function("loss", [z, weights], [loss])
        self._n_constraints = len(constraints)
        self._model = ca.Function("model", [z], [model.T])
        # Mapped outputs are concatenated horizontally: (1, n * n_free) -> (n, n_free).
        self._jacobian = ca.Function("jacobian", [z],
                                     [ca.reshape(jacobian, len(self.free), n).T])

    def _parameters_of(self, z):
        selection = np.zeros((len(self.names), len(self.free)))
        for j, index in enumerate(self.free):
            selection[index, j] = self.scales[j]
        base = np.array([self.fixed.get(name, 0.0) for name in self.names])
        return ca.DM(base) + ca.mtimes(ca.DM(selection), z)

    def z_of(self, values: Mapping[str, float]) -> np.ndarray:
        z = np.array([float(values[self.names[i]]) for i in self.free]) / self.scales
        return np.clip(z, self.lower, self.upper)

    def values_of(self, z: np.ndarray) -> dict[str, float]:
        values = dict(self.fixed)
        for j, i in enumerate(self.free):
            values[self.names[i]] = float(z[j] * self.scales[j])
        return {name: values[name] for name in self.names}

    # ------------------------------------------------------------------ use
    def solve(self, starts: Sequence[Mapping[str, float] | np.ndarray],
              weights: np.ndarray | None = None, fold: bool = False) -> FitOutcome:
        """Best of the fits from ``starts`` (values or normalised vectors) with ``weights``.

        ``weights`` (one per usable sample, >= 0) select a fold; None uses every sample.
        ``fold`` uses the iteration cap of warm-started fold fits.
        """
        solver = self._fold_solver if fold else self._solver
        weights = np.ones(self.n) if weights is None else np.asarray(weights, dtype=float)
        if weights.shape != (self.n,) or weights.sum() <= 0:
            raise FitError(f"weights must have shape ({self.n},) and a positive sum")
        p = (weights / weights.sum())[None, :]
        g_bounds = ([EXPONENT_GAP], [math.inf]) if self._n_constraints else ([], [])
        outcomes = []
        for start in starts:
            z0 = np.clip(np.asarray(start, dtype=float) if isinstance(start, np.ndarray)
                         else self.z_of(start), self.lower, self.upper)
            result = solver(x0=z0, p=p, lbx=self.lower, ubx=self.upper,
                                  lbg=g_bounds[0], ubg=g_bounds[1])
            status = str(solver.stats().get("return_status", "unknown"))
            z = np.asarray(result["x"]).ravel()
            objective = float(result["f"])
            converged = status in SUCCESS and math.isfinite(objective)
            if not converged:
                # A fit stopped early (iteration cap, restoration failure) returns Ipopt's last
                # iterate, which can be worse than where it started; a fit never should be.
                start_objective = float(self._loss(z0, p))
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
        return np.asarray(self._model(z)).ravel() * self.torque_scale

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d(model / RMS torque) / dz at every usable sample, shape (n, n_free)."""
        return np.asarray(self._jacobian(z))

    @property
    def free_names(self) -> list[str]:
        return [self.names[i] for i in self.free]

    @property
    def measured(self) -> np.ndarray:
        return self.prepared.torque[self.prepared.used]
