"""Robust design over several variables: top speed, a weight-on-bit scale, controller gains.

Design vector x = (Omega, s) by default, where ``s`` scales the law's ``b0`` (the torque level
grows with the weight on bit: Detournay & Defourny's drag-bit model makes the torque
proportional to WOB at a given depth of cut). Any parameter of the string's top drive
(:mod:`drillid.model.drives`, e.g. ``kp_N_m_s_rad``) can be a design variable too: the
cheapest remedy a driller has is a controller setting. Problem:

    minimise    Omega                    (objective "min-omega", the lowest safe speed)
    or maximise Omega * s                (objective "max-rop", a rate-of-penetration proxy:
                                          faster and heavier drills faster)
    subject to  upper confidence bound of P(gamma > threshold | x)  <= risk
                mean gamma(x)                                         <= gamma_max
                Omega, s within their bounds

P and the mean gamma come from **surrogates fitted to simulations** on a design grid with
common random numbers: a logistic regression (maximum likelihood, Ipopt through CasADi) with
quadratic features for P, and a quadratic least-squares model for the mean. The delta method
on the logistic model's parameter covariance gives the upper bound. The optimum is then found
with Ipopt on the surrogate, from several starts, and **verified** with fresh simulations at
the optimum. The result names the active constraints (multiplier or slack test).
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.stats

from drillid.design.robust_speed import one_sided_bounds
from drillid.design.sampler import CommonRandomSampler
from drillid.errors import DesignError

logger = logging.getLogger(__name__)

OBJECTIVES = ("min-omega", "max-rop")
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.max_iter": 500}


#: Design variables that are not a drive parameter: the top speed and the WOB scale on b0.
SPEED, WOB_SCALE = "omega", "wob_scale"
#: Most Ipopt starts on the surrogate (a grid of 3 levels per variable, thinned beyond it).
MAX_STARTS = 27


@dataclass(frozen=True)
class DesignVariable:
    """One design variable: ``omega``, ``wob_scale`` or a top-drive parameter's name.

    Attributes
    ----------
    name
        The variable.
    low, high
        Its bounds (a driller's settings for a gain).
    levels
        Grid levels of the surrogate's design points (at least 3 for a quadratic).
    """

    name: str
    low: float
    high: float
    levels: int = 4

    def check(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise DesignError(f"the bounds {self.low}:{self.high} of {self.name} are empty or "
                              "reversed")
        if self.name in (SPEED, WOB_SCALE) and self.low <= 0:
            raise DesignError(f"{self.name} must stay positive, got the lower bound {self.low}")
        if self.low < 0:
            raise DesignError(f"the gain {self.name} cannot be negative (lower bound "
                              f"{self.low}); a driller sets values >= 0")
        if self.levels < 3:
            raise DesignError(f"{self.name}: a quadratic surrogate needs at least 3 grid "
                              f"levels, got {self.levels}")


def _features(x, centre, half):
    """Quadratic features in normalised coordinates (works on numbers and CasADi symbols)."""
    u = [(x[k] - centre[k]) / half[k] for k in range(len(centre))]
    pairs = [u[i] * u[j] for i in range(len(u)) for j in range(i, len(u))]
    return [1.0, *u, *pairs]


@dataclass
class DesignVectorStudy:
    """Minimum top speed with other design variables, under a risk and a mean-severity bound.

    Parameters
    ----------
    omega_range, scale_range
        Bounds of the default design variables (rad/s; scale on b0), with ``grid``.
    variables
        The design variables instead (the first must be ``omega``): for instance
        ``(DesignVariable("omega", 4, 14), DesignVariable("kp_N_m_s_rad", 100, 5000))`` with a
        string whose ``[top_drive]`` is ``pi``.
    threshold, risk, confidence
        The risk constraint: upper bound of P(gamma > threshold) <= risk at ``confidence``.
    gamma_max
        Bound on the mean severity.
    grid
        Design-grid size (n_omega, n_scale) for the surrogates.
    samples
        Realizations per design point (common random numbers across points).
    verify_samples
        Fresh realizations at the optimum to check it.
    ridge
        Ridge penalty on the logistic coefficients (keeps the fit finite when the design data
        are separable, as they are when P jumps from 0 to 1 between grid points).
    objective
        ``"min-omega"`` or ``"max-rop"`` (see the module docstring).
    allow_bistable
        Accept an optimum where the deterministic model from rest and from a kicked steady
        rotation end in different regimes (the realizations' start decides which one they
        show); by default such an optimum fails its verification (``risk_met`` False,
        ``bistable`` True), as robust-speed does not call a bistable speed safe.
    """

    omega_range: tuple[float, float] = (4.0, 9.0)
    scale_range: tuple[float, float] = (0.6, 1.2)
    threshold: float = 0.5
    risk: float = 0.05
    confidence: float = 0.95
    gamma_max: float = 0.4
    grid: tuple[int, int] = (6, 4)
    samples: int = 30
    verify_samples: int = 100
    ridge: float = 1e-2
    objective: str = "min-omega"
    variables: tuple[DesignVariable, ...] = ()
    allow_bistable: bool = False
    data_: list[dict] = field(default_factory=list, init=False)

    def _validate(self) -> None:
        for name, (low, high) in (("omega_range", self.omega_range),
                                  ("scale_range", self.scale_range)):
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
                raise DesignError(f"{name} {low}:{high} is empty or reversed")
        self.variables_ = tuple(self.variables) or (
            DesignVariable(SPEED, *self.omega_range, self.grid[0]),
            DesignVariable(WOB_SCALE, *self.scale_range, self.grid[1]))
        names = [v.name for v in self.variables_]
        if names[0] != SPEED:
            raise DesignError(f"the first design variable must be {SPEED} (the objective is "
                              f"the top speed), got {', '.join(names)}")
        if len(set(names)) != len(names):
            raise DesignError(f"a design variable is named twice: {', '.join(names)}")
        if self.objective == "max-rop" and WOB_SCALE not in names:
            raise DesignError(f"objective max-rop maximises Omega x {WOB_SCALE}: include "
                              f"{WOB_SCALE} among the design variables")
        for variable in self.variables_:
            variable.check()
        if not 0 < self.risk < 1:
            raise DesignError(f"risk must lie strictly between 0 and 1, got {self.risk}")
        if not self.threshold > 0:
            raise DesignError(f"threshold must be positive, got {self.threshold}")
        if self.objective not in OBJECTIVES:
            raise DesignError(f"objective must be one of {', '.join(OBJECTIVES)}, got "
                              f"{self.objective!r}")
        if self.samples < 1 or self.verify_samples < 1:
            raise DesignError("samples and verify_samples must be at least 1")

    @property
    def names(self) -> list[str]:
        return [variable.name for variable in self.variables_]

    def gammas(self, sampler, point: np.ndarray, n: int) -> np.ndarray:
        """Gamma of realizations 0..n-1 at the design ``point`` (common random numbers)."""
        return self._gammas(sampler, point, n)

    def _gammas(self, sampler, point: np.ndarray, n: int) -> np.ndarray:
        """Gamma of realizations 0..n-1 at the design ``point`` (common random numbers)."""
        values = dict(zip(self.names, (float(v) for v in point), strict=True))
        changes = {}
        if WOB_SCALE in values:
            changes["b0"] = sampler.parameters.values["b0"] * values[WOB_SCALE]
        drive = {name: value for name, value in values.items()
                 if name not in (SPEED, WOB_SCALE)}
        if drive:
            return sampler.gammas(values[SPEED], n, changes, drive=drive)
        return sampler.gammas(values[SPEED], n, changes)

    # ------------------------------------------------------------------ fit
    def fit(self, sampler: CommonRandomSampler, progress=None) -> DesignVectorStudy:
        self._validate()
        say = progress or (lambda message: None)
        levels = [np.linspace(v.low, v.high, v.levels) for v in self.variables_]
        self.data_ = []
        for point in itertools.product(*levels):
            point = np.array(point, dtype=float)
            gammas = self._gammas(sampler, point, self.samples)
            severe = int(np.sum(~(gammas <= self.threshold)))
            mean = float(np.nanmean(gammas))
            entry = dict(zip(self.names, (float(v) for v in point), strict=True))
            if WOB_SCALE in entry:
                entry["scale"] = entry[WOB_SCALE]  # the name earlier results used
            self.data_.append({**entry, "point": point.tolist(), "severe": severe,
                               "n": self.samples, "gamma_mean": mean})
            shown = ", ".join(f"{name} = {value:.4g}" for name, value in
                              zip(self.names, point, strict=True))
            say(f"design point {shown}: {severe}/{self.samples} severe, mean gamma {mean:.3f}")
        self.centre_ = np.array([(v.low + v.high) / 2 for v in self.variables_])
        self.half_ = np.array([(v.high - v.low) / 2 for v in self.variables_])
        self._fit_logistic()
        self._fit_mean()
        self._optimise()
        self._verify(sampler)
        self.realizations_ = sampler.computed
        return self

    def _design_matrix(self) -> np.ndarray:
        return np.array([_features(d["point"], self.centre_, self.half_) for d in self.data_],
                        dtype=float)

    def _fit_logistic(self) -> None:
        features = self._design_matrix()
        severe = np.array([d["severe"] for d in self.data_], dtype=float)
        trials = np.array([d["n"] for d in self.data_], dtype=float)
        theta = ca.MX.sym("theta", features.shape[1])
        eta = ca.mtimes(ca.DM(features), theta)
        # Binomial negative log-likelihood, written with log1p(exp) in a stable form.
        softplus = ca.fmax(eta, 0) + ca.log1p(ca.exp(-ca.fabs(eta)))
        objective = ca.sum1(trials * softplus - severe * eta) + self.ridge * ca.sumsqr(theta)
        solver = ca.nlpsol("logistic", "ipopt", {"x": theta, "f": objective}, IPOPT_OPTIONS)
        solution = solver(x0=np.zeros(features.shape[1]))
        status = solver.stats()["return_status"]
        if not solver.stats()["success"]:
            raise DesignError(f"the logistic surrogate fit failed (Ipopt: {status})")
        self.theta_ = np.asarray(solution["x"]).ravel()
        hessian = ca.Function("h", [theta], [ca.hessian(objective, theta)[0]])
        self.theta_covariance_ = np.linalg.inv(np.asarray(hessian(self.theta_)))
        self.logistic_status_ = status

    def _fit_mean(self) -> None:
        features = self._design_matrix()
        means = np.array([d["gamma_mean"] for d in self.data_])
        self.mean_coefficients_, *_ = np.linalg.lstsq(features, means, rcond=None)
        fitted = features @ self.mean_coefficients_
        self.mean_rmse_ = float(np.sqrt(np.mean((fitted - means) ** 2)))

    # ------------------------------------------------------------------ surrogate
    def probability_bounds(self, *x: float) -> tuple[float, float, float]:
        """Surrogate P and its two-sided delta-method band (lower, estimate, upper) at the
        design point ``x`` (one value per design variable, in order)."""
        phi = np.array(_features(x, self.centre_, self.half_))
        linear = float(phi @ self.theta_)
        spread = math.sqrt(max(float(phi @ self.theta_covariance_ @ phi), 0.0))
        z = float(scipy.stats.norm.ppf(self.confidence))

        def expit(value):
            return 1 / (1 + math.exp(-value))

        return expit(linear - z * spread), expit(linear), expit(linear + z * spread)

    def mean_gamma(self, *x: float) -> float:
        phi = np.array(_features(x, self.centre_, self.half_))
        return float(phi @ self.mean_coefficients_)

    def _optimise(self) -> None:
        dimension = len(self.variables_)
        x = ca.MX.sym("x", dimension)
        phi = ca.vertcat(*_features([x[k] for k in range(dimension)], self.centre_, self.half_))
        z = float(scipy.stats.norm.ppf(self.confidence))
        linear = ca.dot(phi, ca.DM(self.theta_))
        spread = ca.sqrt(ca.mtimes([phi.T, ca.DM(self.theta_covariance_), phi]) + 1e-12)
        upper_logit = linear + z * spread
        mean = ca.dot(phi, ca.DM(self.mean_coefficients_))
        risk_logit = math.log(self.risk / (1 - self.risk))
        constraints = ca.vertcat(upper_logit - risk_logit, mean - self.gamma_max)
        objective = (x[0] if self.objective == "min-omega" else
                     -x[0] * x[self.names.index(WOB_SCALE)])
        solver = ca.nlpsol("design", "ipopt", {"x": x, "f": objective, "g": constraints},
                           IPOPT_OPTIONS)
        lbx = [v.low for v in self.variables_]
        ubx = [v.high for v in self.variables_]
        # Starts: 4 speeds (3 levels for one variable more, fewer beyond) over the box.
        per_variable = [4] + [3] * (dimension - 1)
        starts = list(itertools.product(*(np.linspace(v.low, v.high, k) for v, k in
                                          zip(self.variables_, per_variable, strict=True))))
        if len(starts) > MAX_STARTS:
            starts = starts[:: math.ceil(len(starts) / MAX_STARTS)]
        best = None
        for start in starts:
            solution = solver(x0=list(start), lbx=lbx, ubx=ubx,
                              ubg=[0.0, 0.0], lbg=[-ca.inf, -ca.inf])
            stats = solver.stats()
            if not stats["success"]:
                continue
            value = float(solution["f"])
            if best is None or value < best[0] - 1e-9:
                best = (value, solution, stats["return_status"])
        if best is None:
            self.status_ = "infeasible"
            self.x_ = None
            self.active_constraints_ = []
            self.message_ = (
                "no design in the box meets the risk and mean-severity constraints on the "
                "surrogate: widen the bounds or relax a constraint"
            )
            return
        _, solution, status = best
        self.status_ = "optimal"
        self.ipopt_status_ = status
        # Ipopt may return a hair outside a bound: project, never report a point off the box.
        self.x_ = np.clip(np.asarray(solution["x"]).ravel(), lbx, ubx)
        g = np.asarray(solution["g"]).ravel()
        lam_g = np.asarray(solution["lam_g"]).ravel()
        lam_x = np.asarray(solution["lam_x"]).ravel()
        active = []
        names = ["risk: P(gamma > threshold) upper bound <= risk",
                 "mean gamma <= gamma_max"]
        for k, name in enumerate(names):
            if abs(g[k]) < 1e-5 or abs(lam_g[k]) > 1e-6:
                active.append(name)
        labels = {SPEED: "Omega", WOB_SCALE: "weight-on-bit scale"}
        for k, variable in enumerate(self.variables_):
            name = labels.get(variable.name, variable.name)
            if abs(self.x_[k] - variable.low) < 1e-6 * max(1, abs(variable.low)):
                active.append(f"{name} at its lower bound {variable.low:g}")
            elif abs(self.x_[k] - variable.high) < 1e-6 * max(1, abs(variable.high)):
                active.append(f"{name} at its upper bound {variable.high:g}")
            elif abs(lam_x[k]) > 1e-6:
                active.append(f"{name} bound")
        self.active_constraints_ = active
        others = [f"{labels.get(v.name, v.name)} {value:.4g}" for v, value in
                  zip(self.variables_[1:], self.x_[1:], strict=True)]
        self.message_ = (f"Omega = {self.x_[0]:.3f} rad/s with {', '.join(others)}; "
                         f"active: {', '.join(active) or 'none'}")

    def _verify(self, sampler: CommonRandomSampler) -> None:
        if self.x_ is None:
            self.verification_ = None
            return
        # Fresh draws: samples beyond those used on the design grid.
        total = self.samples + self.verify_samples
        gammas = self._gammas(sampler, self.x_, total)[self.samples:]
        severe = int(np.sum(~(gammas <= self.threshold)))
        low, high = one_sided_bounds(severe, len(gammas), self.confidence)
        design = dict(zip(self.names, (float(v) for v in self.x_), strict=True))
        if WOB_SCALE in design:
            design["scale"] = design[WOB_SCALE]
        bistability = self._bistability(sampler, design)
        bistable = bool(bistability and bistability["bistable"])
        self.verification_ = {
            **design, "samples": len(gammas), "severe": severe,
            "p_hat": severe / len(gammas), "p_low": low, "p_high": high,
            "gamma_mean": float(np.nanmean(gammas)),
            "risk_met": bool(high <= self.risk and (self.allow_bistable or not bistable)),
            "mean_met": bool(np.nanmean(gammas) <= self.gamma_max),
            "bistable": bistable, "bistability": bistability,
        }
        if bistable:
            logger.warning("the optimum Omega = %g rad/s is bistable: %s", design[SPEED],
                           bistability)

    def _bistability(self, sampler: CommonRandomSampler, design: dict[str, float]
                     ) -> dict | None:
        """The deterministic model's bistability check at the optimum (None when it cannot be
        told: a top drive, or a sampler without the check)."""
        check = getattr(sampler, "bistability", None)
        drive = [name for name in design if name not in (SPEED, WOB_SCALE, "scale")]
        if check is None or drive:
            return None
        changes = ({"b0": sampler.parameters.values["b0"] * design[WOB_SCALE]}
                   if WOB_SCALE in design else None)
        result = check(design[SPEED], self.threshold, changes)
        return None if result is None else result.to_dict()

    def to_dict(self) -> dict:
        result = {
            "status": self.status_,
            "objective": self.objective,
            "message": self.message_,
            "design": None if self.x_ is None else dict(
                zip(self.names, (float(v) for v in self.x_), strict=True)),
            "active_constraints": self.active_constraints_,
            "verification": self.verification_,
            "realizations": self.realizations_,
            "surrogate": {"logistic_theta": self.theta_.tolist(),
                          "mean_gamma_rmse": self.mean_rmse_,
                          "design_points": self.data_},
            "constraints": {"threshold": self.threshold, "risk": self.risk,
                            "confidence": self.confidence, "gamma_max": self.gamma_max},
            "bounds": {v.name: [v.low, v.high] for v in self.variables_},
        }
        return result
