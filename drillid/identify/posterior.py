"""Posterior of the bit-rock law's and the PSD's parameters given one record.

A calibration gives point values with HAC standard errors; a design that treats them as exact
ignores what the record leaves undetermined. :class:`Posterior` turns a fitted
:class:`~drillid.identify.lawfit.LawFit` and :class:`~drillid.identify.psdfit.PSDFit` into
draws of every parameter (:class:`~drillid.model.draws.ParameterDraws`), by one of two methods:

``laplace``
    A Gaussian in the fit's own coordinates (the amplitudes ``coulomb_Nm, speed_Nm`` and the
    other free parameters; ``A0, a, b`` and the noise floor for the PSD) with the fit's
    sandwich covariance: the HAC covariance of the law fit (residuals correlated over seconds
    by eta) and the bin-correlated sandwich of the PSD fit. Draws outside the prior's support
    are rejected. Costs a few likelihood evaluations (for its check), nothing else.

``emcee``
    The affine-invariant ensemble sampler of Goodman and Weare (2010), as implemented in emcee
    (Foreman-Mackey et al. 2013). Why emcee: the posterior has 4-8 dimensions, no gradients are
    needed (the likelihood is a compiled CasADi map over the samples), and its stretch move is
    insensitive to the strong linear correlations the fit's coordinates still carry; a
    Hamiltonian sampler (PyMC, NumPyro) would need the law re-expressed in its own graph
    language. Walkers start from Laplace draws; the chain runs in chunks until it holds at
    least 20 integrated autocorrelation times and the requested effective sample size.

Likelihood honest about correlated residuals
    The Gaussian log-likelihood of independent residuals, ``-SSR / (2 sigma^2)``, has the
    curvature ``J'J / sigma^2``; with residuals correlated over many samples it is far too
    sharp (the HAC errors are 5-15 times the naive ones here). The sampler uses the
    curvature-adjusted likelihood of Chandler and Bate (2007, Biometrika 94, 167-183; also
    Ribatet, Cooley and Davison 2012): ``l_adj(x) = l(x_hat + C (x - x_hat))`` with
    ``C = M^-1 M_A``, ``M'M = J'J / sigma^2`` and ``M_A'M_A = V^-1`` (``V`` the sandwich
    covariance). Its curvature at the fit is ``V^-1``, so it agrees with the Laplace
    approximation where that is right, and keeps the likelihood's own shape (its skew, its
    curved ridges, the bounds) where it is not.

Priors
    Flat over the parameter records' bounds, in the fit coordinates (for the amplitudes: the
    bounds of ``b0`` and ``b2`` as the fit's linear constraints), with ``b4 < b5``; the PSD's
    flat over the bounds of ``A0, a, b`` with the floor ``N >= 0`` and the break ``f0`` inside
    the band the PSD fit resolved, with two bins below it and three above (a break outside the
    band leaves a branch of Eq. (15) unseen by the record).

Not drawn
    Fixed parameters (``b1`` by default, and any ``--fix``) and parameters the fit holds because
    the model does not depend on them at any fitted sample (``held_flat_``, e.g. ``beta2`` once
    the turning points are out) keep their values in every draw; the posterior's
    ``not_drawn`` says which and why. Their uncertainty is not in the draws.

Diagnostics
    Laplace: Pareto-smoothed importance sampling of the adjusted posterior against the Gaussian
    (Vehtari et al. 2024, JMLR 25; arviz's ``psislw``): ``k_hat > 0.7`` means the Gaussian is a
    poor proposal and the method ``auto`` switches to the sampler. Sampler: rank-normalised
    split R-hat and bulk effective sample size (Vehtari et al. 2021, arviz) with the walkers as
    chains, and emcee's integrated autocorrelation time; converged when R-hat <= 1.01 and the
    bulk ESS >= :data:`MIN_ESS` for every drawn coordinate and the chain holds
    :data:`MIN_TAU_MULTIPLE` autocorrelation times.
"""

from __future__ import annotations

import logging
import math
import time as timer
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from drillid.errors import ConfigError, FitError
from drillid.model.draws import MIN_DRAWS, PSD_COLUMNS, ParameterDraws

logger = logging.getLogger(__name__)

__all__ = ["METHODS", "MIN_ESS", "AdjustedLikelihood", "Block", "Posterior", "law_block",
           "psd_block"]

#: Posterior methods (``auto``: Laplace, the sampler when Laplace's check fails).
METHODS = ("auto", "laplace", "emcee")

#: Bulk effective sample size every drawn coordinate needs for the sampler to be converged.
MIN_ESS = 200

#: The PSD block's step cap in units of the law block's (:attr:`Block.step_factor`): on the
#: shipped record's first 300 s its chain reached R-hat 1.014 at 20000 steps (bulk ESS
#: 1486), in about 20 s.
PSD_STEP_FACTOR = 3.0

#: Gaussian draws the PSIS check of the Laplace approximation is made on (at least).
PSIS_DRAWS = 400

#: R-hat above this is not converged (Vehtari et al. 2021).
MAX_R_HAT = 1.01

#: PSIS shape above which the Laplace approximation is not trusted (Vehtari et al. 2024).
MAX_K_HAT = 0.7

#: Chain length in integrated autocorrelation times: 20 (2 burnt, 18 kept) gives ESS >= 200
#: with 16 or more walkers; convergence itself is judged by R-hat and the bulk ESS.
MIN_TAU_MULTIPLE = 20.0


class AdjustedLikelihood:
    """Curvature-adjusted log-likelihood ``l(centre + C (x - centre))`` (Chandler & Bate 2007).

    Parameters
    ----------
    log_likelihood
        The unadjusted log-likelihood (of independent residuals) of one point.
    centre
        Its maximiser (the fit).
    naive_hessian
        Minus its Hessian at ``centre`` (Gauss-Newton: ``J'J / sigma^2``).
    covariance
        The honest covariance at ``centre`` (a sandwich): the adjusted curvature is its
        inverse.
    """

    def __init__(self, log_likelihood: Callable[[NDArray[np.float64]], float],
                 centre: NDArray[np.float64], naive_hessian: NDArray[np.float64],
                 covariance: NDArray[np.float64]) -> None:
        self.log_likelihood = log_likelihood
        self.centre = np.asarray(centre, dtype=float)
        try:
            naive = np.linalg.cholesky(np.asarray(naive_hessian, dtype=float)).T
            honest = np.linalg.cholesky(np.linalg.inv(np.asarray(covariance, dtype=float))).T
        except np.linalg.LinAlgError:
            raise FitError("the fit's curvature or covariance is not positive definite: the "
                           "record does not determine every drawn parameter; fix the "
                           "undetermined ones (the fit's warnings name them)") from None
        # C' (M'M) C = M_A' M_A = V^-1.
        self.adjustment = np.linalg.solve(naive, honest)
        self.at_centre = float(log_likelihood(self.centre))

    def __call__(self, x: NDArray[np.float64]) -> float:
        moved = self.centre + self.adjustment @ (np.asarray(x, dtype=float) - self.centre)
        return float(self.log_likelihood(moved)) - self.at_centre


@dataclass
class Block:
    """Parameters drawn together: their coordinates, Laplace Gaussian and likelihood.

    Attributes
    ----------
    name
        ``"law"`` or ``"psd"``.
    coordinates
        Names of the drawn coordinates.
    centre, covariance
        The fit and its sandwich covariance in these coordinates.
    log_likelihood
        Adjusted log-likelihood of one point (0 at the centre).
    feasible
        The prior's support (flat inside it).
    values
        Coordinates -> parameter values by name (what the draws table holds).
    not_drawn
        ``{name: reason}`` for parameters held at their value in every draw.
    step_factor
        Multiplies the sampler's step cap for this block (the PSD's likelihood over a few
        hundred bins costs a hundredth of the law's over tens of thousands of samples, and its
        curved posterior needs the longer chains).
    """

    name: str
    coordinates: list[str]
    centre: NDArray[np.float64]
    covariance: NDArray[np.float64]
    log_likelihood: Callable[[NDArray[np.float64]], float]
    feasible: Callable[[NDArray[np.float64]], bool]
    values: Callable[[NDArray[np.float64]], dict[str, float]]
    not_drawn: dict[str, str] = field(default_factory=dict)
    step_factor: float = 1.0

    def log_posterior(self, x: NDArray[np.float64]) -> float:
        """Flat prior on :attr:`feasible` times the adjusted likelihood."""
        if not np.all(np.isfinite(x)) or not self.feasible(x):
            return -math.inf
        value = self.log_likelihood(x)
        return value if math.isfinite(value) else -math.inf

    def log_gaussian(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Log density (up to a constant) of the Laplace Gaussian at rows ``x``."""
        offset = np.atleast_2d(x) - self.centre
        return -0.5 * np.einsum("ij,ij->i", offset @ np.linalg.inv(self.covariance), offset)


def law_block(fit: Any) -> Block:
    """The law's block of a fitted :class:`~drillid.identify.lawfit.LawFit`.

    Raises
    ------
    FitError
        The fit is not of the slip samples, or its covariance is unusable.
    """
    if not hasattr(fit, "problem_"):
        raise FitError("the law fit is not fitted yet; call fit first")
    if fit.target != "slip":
        raise FitError("a posterior needs a law fit of the slip samples (target='slip')")
    problem = fit.problem_
    scale = float(fit.torque_scale_Nm_)
    names = list(problem.fit_names)
    kept = [k for k, name in enumerate(names) if name not in fit.held_flat_]
    if not kept:
        raise FitError("the law fit holds every parameter: there is nothing to draw")
    scales = problem.scales
    u_hat = np.asarray(fit.z_, dtype=float) * scales
    covariance = np.asarray(fit.uncertainty_.covariance, dtype=float)[np.ix_(kept, kept)]
    jacobian = np.asarray(fit.jacobian_, dtype=float)[:, kept]
    residual = np.asarray(fit.residuals_, dtype=float)
    sigma2 = float(np.sum(residual**2) / max(residual.size - len(kept), 1))

    def full_z(x: NDArray[np.float64]) -> NDArray[np.float64]:
        u = u_hat.copy()
        u[kept] = x
        return u / scales

    def log_likelihood(x: NDArray[np.float64]) -> float:
        return -0.5 * problem.sum_of_squares(full_z(x)) * scale**2 / sigma2

    def values(x: NDArray[np.float64]) -> dict[str, float]:
        return problem.values_of(full_z(x))

    not_drawn = {name: "fixed" for name in problem.fixed}
    for k, name in enumerate(problem.free_names):
        if names[k] in fit.held_flat_:
            not_drawn[name] = ("held: the model does not depend on it at any fitted sample, "
                               "so the record says nothing about it")
    adjusted = AdjustedLikelihood(log_likelihood, u_hat[kept], jacobian.T @ jacobian / sigma2,
                                  covariance)
    return Block("law", [names[k] for k in kept], u_hat[kept], covariance, adjusted,
                 lambda x: problem.feasible(full_z(x)), values, not_drawn)


def psd_block(fit: Any) -> Block:
    """The PSD's block of a fitted :class:`~drillid.identify.psdfit.PSDFit`.

    Coordinates ``A0, a, b`` and, when the floor is fitted off its bound, ``noise_psd``
    [1/Hz]; ``f0 = exp((A0 - b) / a)`` follows (Eq. 15's continuity).
    """
    from drillid.model.psd import PaperPSD

    covariance = getattr(fit, "covariance_", None)
    if covariance is None:
        raise FitError("the PSD fit has no covariance (its band does not determine A0, a, b): "
                       "it cannot give a posterior; use a longer record")
    covariance = np.asarray(covariance, dtype=float)
    floor_free = covariance.shape[0] == 4
    coordinates = ["A0", "a", "b", *(["noise_psd"] if floor_free else [])]
    params = fit.params_
    centre = np.array([params["A0"], params["a"], params["b"],
                       *([fit.noise_psd_] if floor_free else [])], dtype=float)
    noise = float(fit.noise_psd_)
    x = np.log(np.asarray(fit.frequencies_, dtype=float))
    y = np.log(np.asarray(fit.psd_, dtype=float))
    weights = np.asarray(fit.weights_, dtype=float)

    def log_total(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        floor = theta[3] if floor_free else noise
        return np.log(np.exp(np.minimum(theta[0], theta[1] * x + theta[2])) + floor)

    residual = y - log_total(centre)
    sigma2 = float(np.sum(weights * residual**2) / max(1.0 - len(centre) / x.size, 1e-3))
    h = 1e-6 * np.maximum(np.abs(centre), 1e-8)
    # Gauss-Newton curvature from central differences of the (non-smooth at f0) model.
    columns = [(log_total(centre + h[j] * e) - log_total(centre - h[j] * e)) / (2 * h[j])
               for j, e in enumerate(np.eye(len(centre)))]
    jacobian = np.column_stack(columns)
    naive = jacobian.T @ (weights[:, None] * jacobian) / sigma2
    # The break frequency is known only inside the band the fit resolves: outside it one
    # branch of Eq. (15) is not seen at all, and a flat prior would let the posterior run
    # along that ridge to the bounds (measured on a 300-s record: autocorrelation times of
    # 700-900 steps and no convergence in 20000). The prior therefore keeps two bins below
    # the break and three above it (the fit's own condition for its standard errors).
    bounds = {p.name: (p.lower, p.upper) for p in PaperPSD.PARAMETERS}

    def log_likelihood(theta: NDArray[np.float64]) -> float:
        # Also at the adjusted point: where the break leaves the resolved band, one branch of
        # the model sees no bin and the likelihood has a plateau the chain would wander on.
        if (floor_free and theta[3] < 0) or not _break_resolved(theta):
            return -math.inf
        r = y - log_total(theta)
        return -0.5 * float(np.sum(weights * r**2)) / sigma2

    def _break_resolved(theta: NDArray[np.float64]) -> bool:
        """At least two bins below the break and three above it (what the fit's standard
        errors need too)."""
        if theta[1] >= 0:
            return False
        log_f0 = (theta[0] - theta[2]) / theta[1]
        below = int(np.sum(x < log_f0))
        return below >= 2 and x.size - below >= 3

    def feasible(theta: NDArray[np.float64]) -> bool:
        for j, name in enumerate(("A0", "a", "b")):
            if not bounds[name][0] <= theta[j] <= bounds[name][1]:
                return False
        if floor_free and theta[3] < 0:
            return False
        return _break_resolved(theta)

    def values(theta: NDArray[np.float64]) -> dict[str, float]:
        return {"f0": math.exp((theta[0] - theta[2]) / theta[1]), "A0": float(theta[0]),
                "a": float(theta[1]), "b": float(theta[2])}

    not_drawn = {} if floor_free else {"noise_psd": "the floor sits on its bound 0 or is not "
                                                    "fitted"}
    return Block("psd", coordinates, centre, covariance,
                 AdjustedLikelihood(log_likelihood, centre, naive, covariance), feasible,
                 values, not_drawn, step_factor=PSD_STEP_FACTOR)


class Posterior:
    """Draws of the law's and the PSD's parameters given one record.

    Parameters
    ----------
    n_draws
        Rows of the draws table (>= :data:`~drillid.model.draws.MIN_DRAWS`).
    method
        ``"auto"`` (Laplace, or the sampler when Laplace's PSIS check fails), ``"laplace"`` or
        ``"emcee"``.
    walkers
        Ensemble size of the sampler; None for ``max(4 k, 16)`` with ``k`` coordinates.
    max_steps
        Cap on the sampler's steps per walker (a chain stopped there is flagged not converged);
        the PSD block's is :data:`PSD_STEP_FACTOR` times larger.
    chunk
        Steps between convergence checks.
    seed
        Seed of every random choice.
    progress
        Show the sampler's progress bar.

    Attributes
    ----------
    draws_ : ParameterDraws
        The table (law parameters then ``f0, A0, a, b``) with its metadata.
    method_ : dict
        Method used per block (``law``, ``psd``).
    diagnostics_ : dict
        Per block: Laplace's ``k_hat`` and rejection share; the sampler's ``r_hat``,
        ``ess_bulk``, ``tau`` (per coordinate), steps, acceptance, ``converged``.
    converged_ : bool
        Every block converged (Laplace: its check passed).
    not_drawn_ : dict
        Parameters held at their value in every draw, with the reason.
    warnings_ : list of str
        What the diagnostics flagged.
    seconds_ : dict
        Wall time per block and method [s].
    """

    def __init__(self, n_draws: int = 500, method: Literal["auto", "laplace", "emcee"] = "auto",
                 walkers: int | None = None, max_steps: int = 20000, chunk: int = 500,
                 seed: int = 0, progress: bool = False, independence_share: float = 0.5) -> None:
        self.n_draws = n_draws
        self.independence_share = independence_share
        self.method = method
        self.walkers = walkers
        self.max_steps = max_steps
        self.chunk = chunk
        self.seed = seed
        self.progress = progress

    def _validate(self) -> None:
        if not isinstance(self.n_draws, int | np.integer) or self.n_draws < MIN_DRAWS:
            raise ConfigError(f"a posterior needs at least {MIN_DRAWS} draws, got "
                              f"{self.n_draws}")
        if self.method not in METHODS:
            raise ConfigError(f"posterior method {self.method!r} is not one of "
                              f"{', '.join(METHODS)}")
        if self.walkers is not None and self.walkers < 4:
            raise ConfigError(f"walkers must be at least 4, got {self.walkers}")
        if self.max_steps < self.chunk or self.chunk < 50:
            raise ConfigError("max_steps must be >= chunk >= 50")
        if not 0.0 <= self.independence_share < 1.0:
            raise ConfigError(f"independence_share must lie in [0, 1), got "
                              f"{self.independence_share}")

    def fit(self, law_fit: Any, psd_fit: Any, source: str | None = None) -> Posterior:
        """Draw from the posterior of ``law_fit`` and ``psd_fit``; returns self."""
        import pandas as pd

        self._validate()
        rng = np.random.default_rng(self.seed)
        self.method_, self.diagnostics_, self.seconds_ = {}, {}, {}
        self.warnings_: list[str] = []
        self.not_drawn_: dict[str, str] = {}
        columns: dict[str, list[dict[str, float]]] = {}
        blocks = [law_block(law_fit)]
        if getattr(psd_fit, "covariance_", None) is None:
            # A record too short for the PSD's sandwich (a real lab record of 60 s) still has a
            # posterior of the law: the PSD is held at its fit, and the output says so.
            reason = ("held at its fit: the PSD fit's band does not determine A0, a, b (use a "
                      "longer record for their uncertainty)")
            self.not_drawn_.update({name: reason for name in PSD_COLUMNS})
            self.warnings_.append(f"psd: not drawn, {reason}")
            self.method_["psd"] = "held"
            self.diagnostics_["psd"] = {"method": "held", "converged": True,
                                        "coordinates": []}
            columns["psd"] = [dict(psd_fit.params_)] * self.n_draws
        else:
            blocks.append(psd_block(psd_fit))
        for block in blocks:
            self.not_drawn_.update(block.not_drawn)
            rows, method, diagnostics = self._draw(block, rng)
            self.method_[block.name] = method
            self.diagnostics_[block.name] = diagnostics
            columns[block.name] = [block.values(x) for x in rows]
        law_names = list(law_fit.law_.parameters.names)
        frame = pd.DataFrame(
            [{**{n: law[n] for n in law_names}, **{n: psd[n] for n in PSD_COLUMNS}}
             for law, psd in zip(columns["law"], columns["psd"], strict=True)])
        self.converged_ = all(d.get("converged", False) for d in self.diagnostics_.values())
        for warning in self.warnings_:
            logger.warning("posterior: %s", warning)
        self.draws_ = ParameterDraws(frame, {
            "method": dict(self.method_), "converged": self.converged_,
            "diagnostics": self.diagnostics_, "not_drawn": dict(self.not_drawn_),
            "law": law_fit.law_.label, "source": source, "seed": self.seed,
            "warnings": list(self.warnings_),
        })
        return self

    # ------------------------------------------------------------------ methods
    def _draw(self, block: Block, rng: np.random.Generator
              ) -> tuple[NDArray[np.float64], str, dict[str, Any]]:
        started = timer.perf_counter()
        rows, laplace = self._laplace(block, self.n_draws, rng)
        self.seconds_[f"{block.name}_laplace"] = timer.perf_counter() - started
        use_sampler = self.method == "emcee" or (self.method == "auto"
                                                 and not laplace["converged"])
        if not use_sampler:
            if not laplace["converged"]:
                self.warnings_.append(
                    f"{block.name}: the Laplace approximation is poor (PSIS k_hat "
                    f"{laplace['k_hat']:.2f} > {MAX_K_HAT}, {laplace['rejected_share']:.0%} of "
                    "its draws outside the prior's support); use the sampler "
                    "(--posterior-method emcee)")
            return rows, "laplace", laplace
        started = timer.perf_counter()
        rows, sampler = self._emcee(block, rng)
        self.seconds_[f"{block.name}_emcee"] = timer.perf_counter() - started
        sampler["laplace"] = laplace
        return rows, "emcee", sampler

    @staticmethod
    def _gaussian(block: Block, n: int, rng: np.random.Generator
                  ) -> tuple[NDArray[np.float64], float]:
        """``n`` draws of the Laplace Gaussian inside the prior's support, and the share of
        Gaussian draws rejected for falling outside it."""
        rows: list[NDArray[np.float64]] = []
        tried = 0
        while len(rows) < n and tried < 200 * n:
            batch = rng.multivariate_normal(block.centre, block.covariance, size=n)
            tried += n
            rows.extend(x for x in batch if block.feasible(x))
        if len(rows) < n:
            raise FitError(f"the {block.name} fit's Gaussian puts almost no mass inside the "
                           "prior's bounds (the fit sits on a bound): widen the bounds or fix "
                           "the parameter on its bound")
        return np.array(rows[:n]), 1.0 - len(rows) / tried

    def _laplace(self, block: Block, n: int, rng: np.random.Generator
                 ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """``n`` Gaussian draws inside the support, and the PSIS check of the Gaussian (on at
        least :data:`PSIS_DRAWS` draws: Pareto's shape is not estimable from a few)."""
        arviz = _arviz()

        checked, rejected = self._gaussian(block, max(n, PSIS_DRAWS), rng)
        draws = checked[:n]
        log_target = np.array([block.log_posterior(x) for x in checked])
        log_weights = log_target - block.log_gaussian(checked)
        finite = np.isfinite(log_weights)
        if finite.sum() < 10:
            k_hat = math.inf
        elif np.ptp(log_weights[finite]) < 1e-9:
            k_hat = 0.0  # the Gaussian is the posterior: equal weights
        else:
            _, k_hat = arviz.psislw(log_weights[finite] - np.max(log_weights[finite]))
            k_hat = float(k_hat)
        converged = k_hat <= MAX_K_HAT
        return draws, {"method": "laplace", "k_hat": k_hat, "rejected_share": float(rejected),
                       "converged": bool(converged), "coordinates": list(block.coordinates)}

    def _emcee(self, block: Block, rng: np.random.Generator
               ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        import emcee

        k = len(block.coordinates)
        walkers = self.walkers or max(4 * k, 16)
        walkers += walkers % 2
        start, _ = self._gaussian(block, walkers, rng)
        sampler = emcee.EnsembleSampler(walkers, k, block.log_posterior,
                                        moves=_moves(block, self.independence_share))
        # emcee keeps its own RandomState: seeded from ours, the chain is reproducible.
        sampler.random_state = np.random.RandomState(int(rng.integers(2**31))).get_state()
        state = start
        steps = 0
        cap = int(self.max_steps * block.step_factor)
        while True:
            # A proposal from a walker at -inf (outside the support) gives inf - inf in emcee's
            # acceptance ratio: rejected, as it should be, but NumPy warns.
            with np.errstate(invalid="ignore"):
                state = sampler.run_mcmc(state, self.chunk, progress=self.progress)
            steps += self.chunk
            diagnostics = _chain_diagnostics(sampler, block.coordinates, steps)
            logger.info("posterior %s: %d steps, autocorrelation time %.1f steps, max R-hat "
                        "%.3f, min bulk ESS %.0f", block.name, steps,
                        max(diagnostics["tau"].values()), max(diagnostics["r_hat"].values()),
                        min(diagnostics["ess_bulk"].values()))
            if diagnostics["converged"] or steps + self.chunk > cap:
                break
        converged = diagnostics["converged"]
        r_hats, esses = diagnostics["r_hat"], diagnostics["ess_bulk"]
        tau_max = max(diagnostics["tau"].values())
        if not converged:
            self.warnings_.append(
                f"{block.name}: the sampler has not converged after {steps} steps of {walkers} "
                f"walkers (max R-hat {max(r_hats.values()):.3f}, min bulk ESS "
                f"{min(esses.values()):.0f}, chain {steps / tau_max:.0f} autocorrelation times; "
                f"needed R-hat <= {MAX_R_HAT}, ESS >= {MIN_ESS}, {MIN_TAU_MULTIPLE:.0f} times): "
                "raise --posterior-steps")
        burn = diagnostics["burn"]
        chain = sampler.get_chain(discard=burn)  # (steps, walkers, k)
        flat = chain.reshape(-1, k)
        pick = rng.choice(flat.shape[0], size=self.n_draws, replace=flat.shape[0] < self.n_draws)
        return flat[pick], {
            "method": "emcee", "walkers": walkers, "steps": steps, "burn": burn,
            "acceptance": float(np.mean(sampler.acceptance_fraction)),
            "independence_share": self.independence_share, "tau": diagnostics["tau"],
            "r_hat": r_hats, "ess_bulk": esses, "converged": bool(converged),
            "coordinates": list(block.coordinates),
        }


def _arviz() -> Any:
    """arviz, imported without its announcement of the 1.0 refactor (a FutureWarning printed
    on every import: drillid pins arviz below 1.0)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz
    return arviz


def _chain_diagnostics(sampler: Any, coordinates: Sequence[str], steps: int) -> dict[str, Any]:
    """Autocorrelation time (emcee), split R-hat and bulk ESS (arviz, walkers as chains) of the
    chain after a burn-in (five autocorrelation times, at least a fifth of the chain: walkers
    start from Laplace draws, some of them in the tails), and whether they meet the rule."""
    arviz = _arviz()

    tau = np.asarray(sampler.get_autocorr_time(tol=0, quiet=True), dtype=float)
    burn = min(max(int(math.ceil(5 * float(np.max(tau)))), steps // 5), steps // 2)
    chain = sampler.get_chain(discard=burn)  # (steps, walkers, k)
    data = arviz.convert_to_dataset({name: chain[:, :, j].T
                                     for j, name in enumerate(coordinates)})
    r_hat, ess = arviz.rhat(data), arviz.ess(data, method="bulk")
    r_hats = {n: float(r_hat[n].values) for n in coordinates}
    esses = {n: float(ess[n].values) for n in coordinates}
    converged = (steps >= MIN_TAU_MULTIPLE * float(np.max(tau))
                 and max(r_hats.values()) <= MAX_R_HAT and min(esses.values()) >= MIN_ESS)
    return {"tau": dict(zip(coordinates, tau.tolist(), strict=True)), "burn": burn,
            "r_hat": r_hats, "ess_bulk": esses, "converged": bool(converged)}


def _moves(block: Block, independence_share: float) -> list[tuple[Any, float]]:
    """The sampler's moves: the affine-invariant stretch move, mixed with an independence
    Metropolis move whose proposal is a Student t (4 degrees of freedom) around the fit with
    the Laplace covariance widened by 1.2.

    Each move keeps the posterior invariant, so the mixture does too. Where the Laplace
    approximation is nearly right, the independence move decorrelates a walker in a few steps;
    where it is not, its proposals are rejected and the stretch move does the work.
    """
    import emcee

    if independence_share <= 0:
        return [(emcee.moves.StretchMove(), 1.0)]
    k = len(block.coordinates)
    dof = 4.0
    scale = 1.2**2 * np.asarray(block.covariance, dtype=float)
    cholesky = np.linalg.cholesky(scale)
    precision = np.linalg.inv(scale)

    def log_q(x: NDArray[np.float64]) -> NDArray[np.float64]:
        offset = np.atleast_2d(x) - block.centre
        quadratic = np.einsum("ij,jk,ik->i", offset, precision, offset)
        return -0.5 * (dof + k) * np.log1p(quadratic / dof)

    def propose(x0: NDArray[np.float64], random: Any) -> tuple[NDArray, NDArray]:
        n = x0.shape[0]
        normal = random.standard_normal((n, k)) @ cholesky.T
        chi2 = random.chisquare(dof, size=n)
        proposal = block.centre + normal / np.sqrt(chi2 / dof)[:, None]
        return proposal, log_q(x0) - log_q(proposal)

    return [(emcee.moves.StretchMove(), 1.0 - independence_share),
            (emcee.moves.MHMove(propose), independence_share)]


def draws_summary(draws: ParameterDraws, names: Sequence[str] | None = None
                  ) -> dict[str, dict[str, float]]:
    """Mean, standard deviation and the 2.5 / 97.5 % quantiles of each column."""
    frame = draws.frame if names is None else draws.frame[list(names)]
    return {str(name): {"mean": float(column.mean()), "std": float(column.std(ddof=1)),
                        "q025": float(column.quantile(0.025)),
                        "q975": float(column.quantile(0.975))}
            for name, column in frame.items()}


def posterior_summary(posterior: Posterior) -> dict[str, Any]:
    """Plain-value summary of a fitted :class:`Posterior` (for JSON)."""
    return {
        "n_draws": posterior.draws_.n, "method": dict(posterior.method_),
        "converged": bool(posterior.converged_), "diagnostics": posterior.diagnostics_,
        "not_drawn": dict(posterior.not_drawn_), "warnings": list(posterior.warnings_),
        "seconds": dict(posterior.seconds_), "parameters": draws_summary(posterior.draws_),
    }


def posterior_table(posterior: Posterior) -> str:
    """The draws' spread per parameter and the sampler's diagnostics, as text."""
    draws = posterior.draws_
    diagnostics: dict[str, tuple[str, str]] = {}
    for record in posterior.diagnostics_.values():
        for name in record.get("coordinates", []):
            if record["method"] == "emcee":
                diagnostics[name] = (f"{record['r_hat'][name]:.3f}",
                                     f"{record['ess_bulk'][name]:.0f}")
    methods = ", ".join(f"{block}: {method}" for block, method in posterior.method_.items())
    lines = [f"Posterior: {draws.n} draws ({methods}), "
             + ("converged" if posterior.converged_ else "NOT converged"),
             f"{'parameter':<12}{'mean':>14}{'std':>12}{'2.5 %':>14}{'97.5 %':>14}"]
    for name, row in draws_summary(draws).items():
        note = " (not drawn)" if name in posterior.not_drawn_ else ""
        lines.append(f"{name:<12}{row['mean']:>14.6g}{row['std']:>12.3g}{row['q025']:>14.6g}"
                     f"{row['q975']:>14.6g}{note}")
    for block, record in posterior.diagnostics_.items():
        if record["method"] == "held":
            lines.append(f"{block}: held at its fit (not drawn)")
        elif record["method"] == "laplace":
            lines.append(f"{block}: Laplace, PSIS k_hat {record['k_hat']:.2f} (<= {MAX_K_HAT} "
                         f"trusted), {record['rejected_share']:.1%} of Gaussian draws outside "
                         "the bounds")
        else:
            cells = ", ".join(f"{n} R-hat {r} ESS {e}" for n, (r, e) in diagnostics.items()
                              if n in record["coordinates"])
            lines.append(f"{block}: emcee, {record['walkers']} walkers x {record['steps']} "
                         f"steps (burn {record['burn']}), acceptance "
                         f"{record['acceptance']:.2f}; {cells}")
    return "\n".join(lines)
