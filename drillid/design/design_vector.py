"""Robust design over several variables: top speed and a weight-on-bit scale.

Design vector x = (Omega, s), where ``s`` scales the law's ``b0`` (the torque level grows with
the weight on bit: Detournay & Defourny's drag-bit model makes the torque proportional to WOB at
a given depth of cut). Problem:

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


def _features(omega, scale, centre, half):
    """Quadratic features in normalised coordinates (works on numbers and CasADi symbols)."""
    u = (omega - centre[0]) / half[0]
    v = (scale - centre[1]) / half[1]
    return [1.0, u, v, u * u, v * v, u * v]


@dataclass
class DesignVectorStudy:
    """Minimum top speed with a weight-on-bit scale, under a risk and a mean-severity bound.

    Parameters
    ----------
    omega_range, scale_range
        Bounds of the design variables (rad/s; scale on b0).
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
    data_: list[dict] = field(default_factory=list, init=False)

    def _validate(self) -> None:
        for name, (low, high) in (("omega_range", self.omega_range),
                                  ("scale_range", self.scale_range)):
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
                raise DesignError(f"{name} {low}:{high} is empty or reversed")
        if not 0 < self.risk < 1:
            raise DesignError(f"risk must lie strictly between 0 and 1, got {self.risk}")
        if not self.threshold > 0:
            raise DesignError(f"threshold must be positive, got {self.threshold}")
        if self.objective not in OBJECTIVES:
            raise DesignError(f"objective must be one of {', '.join(OBJECTIVES)}, got "
                              f"{self.objective!r}")
        if min(self.grid) < 3:
            raise DesignError("a quadratic surrogate needs at least 3 levels per variable")

    # ------------------------------------------------------------------ fit
    def fit(self, sampler: CommonRandomSampler, progress=None) -> DesignVectorStudy:
        self._validate()
        say = progress or (lambda message: None)
        b0 = sampler.parameters.values["b0"]
        omegas = np.linspace(*self.omega_range, self.grid[0])
        scales = np.linspace(*self.scale_range, self.grid[1])
        self.data_ = []
        for omega in omegas:
            for scale in scales:
                gammas = sampler.gammas(float(omega), self.samples, {"b0": b0 * float(scale)})
                severe = int(np.sum(~(gammas <= self.threshold)))
                mean = float(np.nanmean(gammas))
                self.data_.append({"omega": float(omega), "scale": float(scale),
                                   "severe": severe, "n": self.samples, "gamma_mean": mean})
                say(f"design point Omega = {omega:.3g}, s = {scale:.3g}: {severe}/"
                    f"{self.samples} severe, mean gamma {mean:.3f}")
        self.centre_ = np.array([np.mean(self.omega_range), np.mean(self.scale_range)])
        self.half_ = np.array([np.ptp(self.omega_range), np.ptp(self.scale_range)]) / 2
        self._fit_logistic()
        self._fit_mean()
        self._optimise()
        self._verify(sampler, b0)
        self.realizations_ = sampler.computed
        return self

    def _design_matrix(self) -> np.ndarray:
        return np.array([_features(d["omega"], d["scale"], self.centre_, self.half_)
                         for d in self.data_], dtype=float)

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
    def probability_bounds(self, omega: float, scale: float) -> tuple[float, float, float]:
        """Surrogate P and its two-sided delta-method band (lower, estimate, upper)."""
        phi = np.array(_features(omega, scale, self.centre_, self.half_))
        linear = float(phi @ self.theta_)
        spread = math.sqrt(max(float(phi @ self.theta_covariance_ @ phi), 0.0))
        z = float(scipy.stats.norm.ppf(self.confidence))

        def expit(value):
            return 1 / (1 + math.exp(-value))

        return expit(linear - z * spread), expit(linear), expit(linear + z * spread)

    def mean_gamma(self, omega: float, scale: float) -> float:
        phi = np.array(_features(omega, scale, self.centre_, self.half_))
        return float(phi @ self.mean_coefficients_)

    def _optimise(self) -> None:
        x = ca.MX.sym("x", 2)
        phi = ca.vertcat(*_features(x[0], x[1], self.centre_, self.half_))
        z = float(scipy.stats.norm.ppf(self.confidence))
        linear = ca.dot(phi, ca.DM(self.theta_))
        spread = ca.sqrt(ca.mtimes([phi.T, ca.DM(self.theta_covariance_), phi]) + 1e-12)
        upper_logit = linear + z * spread
        mean = ca.dot(phi, ca.DM(self.mean_coefficients_))
        risk_logit = math.log(self.risk / (1 - self.risk))
        constraints = ca.vertcat(upper_logit - risk_logit, mean - self.gamma_max)
        objective = x[0] if self.objective == "min-omega" else -x[0] * x[1]
        solver = ca.nlpsol("design", "ipopt", {"x": x, "f": objective, "g": constraints},
                           IPOPT_OPTIONS)
        lbx = [self.omega_range[0], self.scale_range[0]]
        ubx = [self.omega_range[1], self.scale_range[1]]
        best = None
        for start_omega in np.linspace(*self.omega_range, 4):
            for start_scale in np.linspace(*self.scale_range, 3):
                solution = solver(x0=[start_omega, start_scale], lbx=lbx, ubx=ubx,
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
        self.x_ = np.asarray(solution["x"]).ravel()
        g = np.asarray(solution["g"]).ravel()
        lam_g = np.asarray(solution["lam_g"]).ravel()
        lam_x = np.asarray(solution["lam_x"]).ravel()
        active = []
        names = ["risk: P(gamma > threshold) upper bound <= risk",
                 "mean gamma <= gamma_max"]
        for k, name in enumerate(names):
            if abs(g[k]) < 1e-5 or abs(lam_g[k]) > 1e-6:
                active.append(name)
        for k, (name, bounds) in enumerate((("Omega", self.omega_range),
                                            ("weight-on-bit scale", self.scale_range))):
            if abs(self.x_[k] - bounds[0]) < 1e-6 * max(1, abs(bounds[0])):
                active.append(f"{name} at its lower bound {bounds[0]:g}")
            elif abs(self.x_[k] - bounds[1]) < 1e-6 * max(1, abs(bounds[1])):
                active.append(f"{name} at its upper bound {bounds[1]:g}")
            elif abs(lam_x[k]) > 1e-6:
                active.append(f"{name} bound")
        self.active_constraints_ = active
        self.message_ = (f"Omega = {self.x_[0]:.3f} rad/s with weight-on-bit scale "
                         f"{self.x_[1]:.3f}; active: {', '.join(active) or 'none'}")

    def _verify(self, sampler: CommonRandomSampler, b0: float) -> None:
        if self.x_ is None:
            self.verification_ = None
            return
        omega, scale = float(self.x_[0]), float(self.x_[1])
        # Fresh draws: samples beyond those used on the design grid.
        total = self.samples + self.verify_samples
        gammas = sampler.gammas(omega, total, {"b0": b0 * scale})[self.samples:]
        severe = int(np.sum(~(gammas <= self.threshold)))
        low, high = one_sided_bounds(severe, len(gammas), self.confidence)
        self.verification_ = {
            "omega": omega, "scale": scale, "samples": len(gammas), "severe": severe,
            "p_hat": severe / len(gammas), "p_low": low, "p_high": high,
            "gamma_mean": float(np.nanmean(gammas)),
            "risk_met": bool(high <= self.risk),
            "mean_met": bool(np.nanmean(gammas) <= self.gamma_max),
        }

    def to_dict(self) -> dict:
        result = {
            "status": self.status_,
            "objective": self.objective,
            "message": self.message_,
            "design": None if self.x_ is None else {"omega": float(self.x_[0]),
                                                    "wob_scale": float(self.x_[1])},
            "active_constraints": self.active_constraints_,
            "verification": self.verification_,
            "realizations": self.realizations_,
            "surrogate": {"logistic_theta": self.theta_.tolist(),
                          "mean_gamma_rmse": self.mean_rmse_,
                          "design_points": self.data_},
            "constraints": {"threshold": self.threshold, "risk": self.risk,
                            "confidence": self.confidence, "gamma_max": self.gamma_max},
            "bounds": {"omega": list(self.omega_range), "wob_scale": list(self.scale_range)},
        }
        return result
