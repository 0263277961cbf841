"""The weighted least-squares NLP of a bit-rock law, built once and solved with Ipopt.

Both the calibration (:class:`drillid.identify.lawfit.LawFit`) and the diagnosis
(:class:`drillid.diagnose.fitting.WeightedLawProblem`) fit a law to torque samples by this NLP;
they differ only in the options (Hessian, iteration budgets, warm starts, scaling of the
unknowns), which :class:`LawProblem` takes as arguments.

Formulation
-----------
For samples ``i`` with speed ``w_i``, acceleration ``a_i``, time ``t_i``, channels ``c_i`` and
measured torque ``T_i``, and weights ``v_i >= 0``::

    minimise  sum_i 0.5 v_i (T_i / s_T - T_law(w_i, a_i, t_i, c_i; p(z)) / s_T)^2 / sum_i v_i
    over      z,  with  lower <= z <= upper  and  b5 - b4 >= EXPONENT_GAP

* ``s_T`` is the RMS measured torque: the objective is O(1) whatever the torque level (3 N m on
  a lab rig, 10 kN m in the field) and the sample count.
* The unknowns are normalised, ``p_k = fixed_k + scale_k z_k`` with ``scale_k`` a typical
  magnitude of parameter ``k`` (:func:`normalising_scales`), so every ``z`` is O(1). The law
  itself always receives parameters in their physical units; only its output is divided by
  ``s_T``. (Dividing the torque-valued parameters by ``s_T`` instead is right only when every
  torque-carrying parameter has the unit N m; the viscous coefficient, N m s/rad, does not.)
* ``0 < b4 < b5`` (Eq. 11) is the linear constraint above, present when the law has both.

Fit coordinates (``parameterisation="amplitudes"``, the default)
-----------------------------------------------------------------
On every slip sample ``tanh(b1 w)`` is about 1, so the paper's ``b0`` and ``b0 b2`` act as two
linear amplitudes: the Coulomb level and the level of the speed term. In the paper's
coordinates the pair ``(b0, b2)`` is nearly degenerate wherever the fit makes ``b0`` small and
``b2`` large (measured: correlation +1.0000 on the lab record, ``b0 = -15, b2 = 963`` on a
twin): the curvature is singular along the hyperbola ``b0 b2 = const``, which is an artefact of
the coordinates, not of the data. The NLP therefore works in

    coulomb_Nm = -b0,   speed_Nm = -b0 b2

(both torques, positive), in which the law is linear in the two amplitudes and the curvature
is well conditioned (:func:`drillid.identify.policy.determined_combinations` still names a
genuine degeneracy such as ``beta1 beta2`` for a slow switch). ``b2``'s bounds become the
linear constraints ``b2_lower coulomb <= speed <= b2_upper coulomb``. Results are reported in
the paper's parameters; :meth:`LawProblem.values_of` projects them onto their bounds (Ipopt may
stop a hair outside).

Construction: one sample's loss with its gradient and Hessian (exact, or Gauss-Newton
``v J^T J``) is an SX function, mapped over the samples with ``z`` shared and the outputs
summed (``Function.map(n, ...)`` with reduction). Ipopt gets that map as its ``grad_f`` and
``hess_lag``: a tight loop of compiled-graph calls, far cheaper than differentiating a mapped
MX graph (about 20 times per Ipopt iteration, measured). The samples are embedded in the graph
and only the weights are an NLP parameter, so one solver serves every start, every fold of a
cross-validation and every bootstrap replicate. Solvers are built on first use, one per
(Hessian, Ipopt options) pair.
"""

from __future__ import annotations

import logging
import math
import time as timer
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from drillid.errors import ConfigError, DataError, FitError
from drillid.identify.policy import project
from drillid.model.law import BitRockLaw
from drillid.toolchain import find_compiler, jit_dir

logger = logging.getLogger(__name__)

__all__ = [
    "EXPONENT_GAP",
    "SUCCESS",
    "WARM_START_OPTIONS",
    "LawProblem",
    "LawSamples",
    "Solution",
    "jit_options",
    "normalising_scales",
]

#: Smallest gap kept between b4 and b5 (Eq. 11 asks 0 < b4 < b5).
EXPONENT_GAP = 1e-3
#: Ipopt return statuses counted as converged.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Ipopt options that keep a warm start where it is. Ipopt's defaults (barrier mu_init = 0.1,
#: start pushed 1e-2 into the box) throw a warm start away: the first barrier steps pull the
#: unknowns towards the middle of their bounds, and with an iteration cap a fit can end far
#: *worse* than its start (measured: train RMSE 242 -> 415 N m for stiction on 200 s of the
#: synthetic record). A small initial barrier and bound push avoid that.
WARM_START_OPTIONS: dict[str, float] = {"mu_init": 1e-6, "bound_push": 1e-8, "bound_frac": 1e-8}
#: Options every solver gets (silent Ipopt).
_QUIET = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}

Hessian = Literal["exact", "gauss_newton"]
Scaling = Literal["start", "guarded"]
Parameterisation = Literal["amplitudes", "paper"]
#: Names of the amplitude coordinates that replace b0 and b2 in the NLP.
AMPLITUDES = {"b0": "coulomb_Nm", "b2": "speed_Nm"}


def jit_options() -> dict[str, Any]:
    """Options that JIT-compile the per-sample loss with the system C compiler.

    CasADi writes the generated files to a folder beside the kernel cache, never to the working
    directory, and removes them itself when the function is freed; without a compiler the loss
    runs in CasADi's virtual machine (slower, same numbers).
    """
    if find_compiler() is None:
        logger.warning("no C compiler found: the law fits run without JIT (slower)")
        return {}
    return {"jit": True, "compiler": "shell",
            "jit_options": {"flags": ["-O2"], "verbose": False, "directory": str(jit_dir())}}


@dataclass(frozen=True)
class LawSamples:
    """The samples a law is fitted to (1-D arrays of equal length).

    Attributes
    ----------
    speed, acceleration, time
        Bit speed [rad/s], bit acceleration [rad/s^2], time [s].
    torque
        Measured torque on bit [N m].
    channels
        Extra inputs the law's effects need, by canonical name (``law.channels``).
    """

    speed: np.ndarray
    acceleration: np.ndarray
    time: np.ndarray
    torque: np.ndarray
    channels: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        columns = {"speed": self.speed, "acceleration": self.acceleration, "time": self.time,
                   "torque": self.torque, **{f"channel {k}": v for k, v in self.channels.items()}}
        sizes = {name: np.shape(values) for name, values in columns.items()}
        first = sizes["speed"]
        if len(first) != 1 or any(size != first for size in sizes.values()):
            raise DataError(f"the fit samples must be 1-D arrays of one length, got shapes "
                            f"{sizes}")
        for name, values in columns.items():
            bad = int(np.count_nonzero(~np.isfinite(np.asarray(values, dtype=float))))
            if bad:
                raise DataError(f"{bad} fit sample(s) have a non-finite {name}; mask or fill "
                                "them before fitting (drillid.data.prepare_data "
                                "does)")

    @property
    def n(self) -> int:
        return int(np.shape(self.speed)[0])

    def every(self, stride: int) -> LawSamples:
        """Every ``stride``-th sample (an evenly decimated subset)."""
        return LawSamples(self.speed[::stride], self.acceleration[::stride],
                          self.time[::stride], self.torque[::stride],
                          {k: v[::stride] for k, v in self.channels.items()})


@dataclass
class Solution:
    """One Ipopt solve.

    Attributes
    ----------
    z
        Normalised unknowns at Ipopt's last iterate.
    objective
        Objective there (half the weighted mean squared residual, in RMS-torque units).
    status
        Ipopt return status.
    success
        Status in :data:`SUCCESS` and a finite objective.
    iterations
        Ipopt iterations.
    seconds
        Wall time of the call.
    evaluation_seconds
        Part of it spent evaluating the NLP functions (Ipopt's ``t_wall_nlp_*``).
    """

    z: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    seconds: float
    evaluation_seconds: float


def normalising_scales(law: BitRockLaw, names: Sequence[str], values: Mapping[str, float],
                       torque_scale: float, rule: Scaling = "guarded") -> np.ndarray:
    """Magnitudes ``s_k`` of the normalised unknowns ``z_k = p_k / s_k``.

    Parameters
    ----------
    law
        The law (for units and bounds).
    names
        The fitted parameters.
    values
        Typical values, e.g. a start.
    torque_scale
        RMS measured torque [N m].
    rule
        ``"start"``: ``|value|``, 1 where the value is zero. ``"guarded"``: ``|value|``, but a
        torque (unit N m) at least ``1e-3`` RMS torque (``0.1`` RMS torque when zero) and any
        other zero value replaced by a tenth of its bound range (1 when unbounded), so that an
        effect starting "off" still gets a scale of its physical size.
    """
    if rule not in ("start", "guarded"):
        raise ConfigError(f"scaling rule must be 'start' or 'guarded', got {rule!r}")
    scales = []
    for name in names:
        magnitude = abs(float(values[name]))
        parameter = law.parameters[name]
        if rule == "start":
            scales.append(magnitude if magnitude != 0 else 1.0)
            continue
        if parameter.unit == "N m":
            magnitude = magnitude if magnitude > 0 else 0.1 * torque_scale
            magnitude = max(magnitude, 1e-3 * torque_scale)
        elif magnitude == 0:
            span = parameter.upper - parameter.lower
            magnitude = max(span if math.isfinite(span) else 1.0, 1e-12) * 0.1
        scales.append(magnitude)
    return np.array(scales, dtype=float)


class LawProblem:
    """The weighted least-squares NLP of ``law`` over fixed samples (see the module docstring).

    Parameters
    ----------
    law
        The law to fit.
    samples
        The samples (channels must include every name in ``law.channels``).
    fixed
        Parameters held fixed, by name; all others are fitted.
    scale_values
        Typical values that set the normalisation (a start); missing names take the law's
        defaults.
    scaling
        Rule of :func:`normalising_scales`.
    bounds
        ``{name: (lower, upper)}`` of fitted parameters replacing the declared bounds.
    torque_scale
        The torque unit of the objective [N m]; None for the RMS of ``samples.torque`` (give
        the full record's when ``samples`` is a subset of it, so both objectives agree).
    hessian
        Default Hessian of :meth:`solve`: ``"exact"`` or ``"gauss_newton"`` (``v J^T J``,
        positive semi-definite, exact at zero residual).
    jit
        JIT-compile the per-sample loss with the C compiler (worth it when many solves share
        the problem; costs one C compilation per Hessian kind).
    ipopt_options
        Ipopt options of every solve (without the ``ipopt.`` prefix), e.g. ``max_iter``,
        ``tol``; :meth:`solve` may add to them.
    name
        Name of the CasADi solvers (shows in CasADi messages).
    parameterisation
        ``"amplitudes"`` (default: ``b0`` and ``b2`` replaced by the amplitudes of the module
        docstring when both are fitted) or ``"paper"`` (the paper's coordinates).

    Attributes
    ----------
    law, samples, fixed, n, torque_scale
        As given or derived (``n`` samples).
    names
        The law's parameter names, in its vector order.
    free
        Indices (into ``names``) of the fitted parameters; ``free_names`` their names.
    scales
        ``p = fixed + scales * z`` for the fitted parameters.
    lower, upper
        Bounds of ``z``.
    torque
        Measured torque in units of ``torque_scale``.
    """

    def __init__(self, law: BitRockLaw, samples: LawSamples, fixed: Mapping[str, float], *,
                 scale_values: Mapping[str, float] | None = None, scaling: Scaling = "guarded",
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 torque_scale: float | None = None, hessian: Hessian = "exact",
                 jit: bool = False, ipopt_options: Mapping[str, Any] | None = None,
                 name: str = "law_fit",
                 parameterisation: Parameterisation = "amplitudes") -> None:
        self.law = law
        self.names = law.parameters.names
        self.fixed = {k: float(v) for k, v in fixed.items()}
        unknown = sorted(set(self.fixed) - set(self.names))
        if unknown:
            raise FitError(f"fixed names {unknown} are not parameters of {law.label}")
        self.free = [i for i, n in enumerate(self.names) if n not in self.fixed]
        if not self.free:
            raise FitError("every parameter is fixed: nothing to fit")
        self._check_hessian(hessian)
        self.hessian = hessian
        missing = [c for c in law.channels if c not in samples.channels]
        if missing:
            raise DataError(f"the law {law.label} needs channel(s) {', '.join(missing)} that the "
                            "fit samples lack; add them to the record")
        self.samples = samples
        self.n = samples.n
        if self.n < 1:
            raise DataError("no samples to fit")
        if torque_scale is None:
            torque_scale = float(np.sqrt(np.mean(np.asarray(samples.torque, dtype=float) ** 2)))
            if not torque_scale > 0:
                raise DataError("the measured torque is zero at every fitted sample")
        elif not (math.isfinite(torque_scale) and torque_scale > 0):
            raise ConfigError(f"torque_scale must be a positive torque [N m], got {torque_scale}")
        self.torque_scale = float(torque_scale)
        self.torque = np.asarray(samples.torque, dtype=float) / self.torque_scale
        if parameterisation not in ("amplitudes", "paper"):
            raise ConfigError(f"parameterisation must be 'amplitudes' or 'paper', got "
                              f"{parameterisation!r}")
        free_names = self.free_names
        self.amplitudes = (parameterisation == "amplitudes" and "b0" in free_names
                           and "b2" in free_names)
        self.fit_names = [AMPLITUDES.get(n, n) if self.amplitudes else n for n in free_names]
        declared = {p.name: (p.lower, p.upper) for p in law.parameters}
        unknown = sorted(set(bounds or {}) - set(self.names))
        if unknown:
            raise ConfigError(f"bounds name unknown parameter(s) {unknown} of {law.label}")
        self.bounds = {**declared, **{k: (float(v[0]), float(v[1]))
                                      for k, v in (bounds or {}).items()}}
        values = {**law.parameters.defaults(), **(scale_values or {})}
        scales = normalising_scales(law, free_names, values, self.torque_scale, scaling)
        limits = [self.bounds[n] for n in free_names]
        if self.amplitudes:
            i0, i2 = free_names.index("b0"), free_names.index("b2")
            # Both amplitudes in units of the RMS torque: a small Coulomb level (15 N m under a
            # 7 kN m torque) is then a small coordinate, not a coordinate of small effect, and
            # the curvature stays well conditioned.
            scales[i0] = scales[i2] = self.torque_scale
            lower0, upper0 = self.bounds["b0"]
            lower2, upper2 = self.bounds["b2"]
            limits[i0] = (-upper0, -lower0)
            limits[i2] = (0.0 if lower2 >= 0 else -math.inf, math.inf)
        self.scales = np.asarray(scales, dtype=float)
        self.lower = np.array([lim[0] for lim in limits]) / self.scales
        self.upper = np.array([lim[1] for lim in limits]) / self.scales
        self.jit = bool(jit)
        self.ipopt_options = dict(ipopt_options or {})
        self.name = name
        self._constrained = ("b4" in self.free_names or "b5" in self.free_names) and (
            "b4" in self.names and "b5" in self.names)
        self._g_lower: list[float] = []
        self._functions: dict[str, dict[str, Any]] = {}
        self._solvers: dict[tuple[str, str], Any] = {}
        self._sum_of_squares: Any = None
        self._build_sensitivities()

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _check_hessian(hessian: str) -> None:
        if hessian not in ("exact", "gauss_newton"):
            raise ConfigError(f"hessian must be 'exact' or 'gauss_newton', got {hessian!r}")

    @property
    def free_names(self) -> list[str]:
        return [self.names[i] for i in self.free]

    def _parameters_of(self, z: Any) -> Any:
        """The law's parameter vector (paper's coordinates) as an expression of ``z``."""
        u = [z[j] * float(self.scales[j]) for j in range(len(self.free))]
        position = {self.names[i]: j for j, i in enumerate(self.free)}
        entries = []
        for name in self.names:
            if name not in position:
                entries.append(self.fixed[name])
            elif self.amplitudes and name == "b0":
                entries.append(-u[position["b0"]])
            elif self.amplitudes and name == "b2":
                entries.append(u[position["b2"]] / u[position["b0"]])
            else:
                entries.append(u[position[name]])
        return ca.vertcat(*entries)

    def _constraints(self, z: Any) -> tuple[list[Any], list[float]]:
        """Linear constraints ``g(z) >= lower``: Eq. (11)'s ``b4 < b5`` and, in amplitude
        coordinates, ``b2``'s bounds."""
        u = {self.names[i]: z[j] * float(self.scales[j]) for j, i in enumerate(self.free)}
        fixed = self.fixed
        g, lower = [], []
        if self._constrained:
            b4 = u.get("b4", fixed.get("b4"))
            b5 = u.get("b5", fixed.get("b5"))
            g.append(b5 - b4)
            lower.append(EXPONENT_GAP)
        if self.amplitudes:
            lower2, upper2 = self.bounds["b2"]
            if math.isfinite(upper2):
                g.append(upper2 * u["b0"] - u["b2"])
                lower.append(0.0)
            if lower2 > 0:
                g.append(u["b2"] - lower2 * u["b0"])
                lower.append(0.0)
        return g, lower

    def _sample_symbols(self) -> tuple[list[Any], Any, Any]:
        """Inputs ``[z, w, a, t, channels, T]`` of one sample, its model and its weight."""
        z1 = ca.SX.sym("z", len(self.free))
        w, a, t, channels, _ = self.law.symbols()
        torque = ca.SX.sym("T")
        model1 = self.law.expression(w, a, t, channels, self._parameters_of(z1))
        return [z1, w, a, t, channels, torque], model1 / self.torque_scale, ca.SX.sym("weight")

    def _data_arguments(self) -> list[Any]:
        """The samples as rows ``[w, a, t, channels, T / s_T]`` of one embedded table."""
        samples, n = self.samples, self.n
        n_channels = len(self.law.channels)
        channels = (np.vstack([np.asarray(samples.channels[c], dtype=float)[None, :]
                               for c in self.law.channels]) if n_channels
                    else np.zeros((0, n)))
        table = ca.DM(np.vstack([np.asarray(samples.speed, dtype=float)[None, :],
                                 np.asarray(samples.acceleration, dtype=float)[None, :],
                                 np.asarray(samples.time, dtype=float)[None, :], channels,
                                 self.torque[None, :]]))
        chan = table[3:3 + n_channels, :] if n_channels else ca.DM(0, n)
        return [table[0, :], table[1, :], table[2, :], chan, table[3 + n_channels, :]]

    def _build_sensitivities(self) -> None:
        inputs1, model1, _ = self._sample_symbols()
        z1 = inputs1[0]
        per_sample = ca.Function("per_sample", inputs1[:-1],
                                 [model1, ca.jacobian(model1, z1)])
        each = per_sample.map(self.n, [True] + [False] * 4, [False, False])
        z = ca.MX.sym("z", len(self.free))
        model, jacobian = each(z, *self._data_arguments()[:-1])
        self._model = ca.Function("model", [z], [model.T])
        # Mapped outputs are concatenated horizontally: (1, n * n_free) -> (n, n_free).
        self._jacobian = ca.Function("jacobian", [z],
                                     [ca.reshape(jacobian, len(self.free), self.n).T])

    def _nlp(self, hessian: Hessian) -> dict[str, Any]:
        """The NLP and its derivative functions for one kind of Hessian (built once)."""
        if hessian in self._functions:
            return self._functions[hessian]
        inputs1, model1, weight = self._sample_symbols()
        z1, torque = inputs1[0], inputs1[-1]
        residual1 = torque - model1
        loss1 = 0.5 * weight * residual1**2
        if hessian == "exact":
            hessian1 = ca.hessian(loss1, z1)[0]
        else:
            # Positive semi-definite, so Ipopt needs no inertia correction on the long curved
            # valleys of this law (b0-b2-beta1).
            sensitivity = ca.jacobian(model1, z1)
            hessian1 = weight * ca.mtimes(sensitivity.T, sensitivity)
        options = jit_options() if self.jit else {}
        # One per-sample function per thing Ipopt asks for: a call computes every output of
        # its function, so one function of loss, gradient and Hessian made each f evaluation
        # (several per iteration, in the line search) pay for the gradient and the Hessian,
        # and each iteration compute all three twice (grad_f, then hess_lag); measured: about
        # 70 % of a quick smoothing-selection fit. Same expressions, same operations, same
        # reduction order: every value is the same, bit for bit.
        reduce_in = [True] + [False] * 6
        sample_loss = ca.Function("sample_loss", [*inputs1, weight], [loss1], options)
        sample_gradient = ca.Function("sample_gradient", [*inputs1, weight],
                                      [loss1, ca.gradient(loss1, z1)], options)
        sample_hessian = ca.Function("sample_hessian", [*inputs1, weight], [hessian1], options)
        z = ca.MX.sym("z", len(self.free))
        weights = ca.MX.sym("weights", 1, self.n)
        data = self._data_arguments()
        loss = sample_loss.map(self.n, reduce_in, [True])(z, *data, weights)
        loss_with_gradient, gradient = sample_gradient.map(self.n, reduce_in, [True, True])(
            z, *data, weights)
        hessian_matrix = sample_hessian.map(self.n, reduce_in, [True])(z, *data, weights)
        constraints, self._g_lower = self._constraints(z)
        g = ca.vertcat(*constraints) if constraints else ca.MX(0, 1)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", g.numel())
        # The constraints are linear, so only the objective contributes to the Hessian.
        hess_lag = ca.Function("hess_lag", [z, weights, lam_f, lam_g],
                               [ca.triu(lam_f * hessian_matrix)],
                               ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        # Gradient and loss from one call (the loss is the same number as ``loss``).
        grad_f = ca.Function("grad_f", [z, weights], [loss_with_gradient, gradient],
                             ["x", "p"], ["f", "grad_f_x"])
        built = {"nlp": {"x": z, "p": weights, "f": loss, "g": g}, "hess_lag": hess_lag,
                 "grad_f": grad_f, "loss": ca.Function("loss", [z, weights], [loss])}
        self._functions[hessian] = built
        return built

    def solver(self, hessian: Hessian | None = None,
               options: Mapping[str, Any] | None = None) -> Any:
        """The CasADi Ipopt solver for ``hessian`` and extra ``options`` (built on first use).

        Call it ahead of :meth:`solve` to build (and time) the solver separately.
        """
        hessian = self.hessian if hessian is None else hessian
        self._check_hessian(hessian)
        merged = {**self.ipopt_options, **(options or {})}
        key = (hessian, repr(sorted(merged.items())))
        if key not in self._solvers:
            built = self._nlp(hessian)
            settings = {**_QUIET, **{f"ipopt.{k}": v for k, v in merged.items()},
                        "hess_lag": built["hess_lag"], "grad_f": built["grad_f"]}
            self._solvers[key] = ca.nlpsol(self.name, "ipopt", built["nlp"], settings)
        return self._solvers[key]

    # ------------------------------------------------------------------ values <-> z
    def fit_coordinates(self, values: Mapping[str, float]) -> np.ndarray:
        """The fit coordinates ``u`` of ``values`` (order of :attr:`fit_names`)."""
        u = []
        for name in self.free_names:
            if self.amplitudes and name == "b0":
                u.append(-float(values["b0"]))
            elif self.amplitudes and name == "b2":
                u.append(-float(values["b0"]) * float(values["b2"]))
            else:
                u.append(float(values[name]))
        return np.array(u)

    def z_of(self, values: Mapping[str, float]) -> np.ndarray:
        """Normalised unknowns of ``values`` (by name), clipped to the bounds."""
        return np.clip(self.fit_coordinates(values) / self.scales, self.lower, self.upper)

    def values_of(self, z: np.ndarray) -> dict[str, float]:
        """Every law parameter (fitted from ``z``, fixed as given), in the law's order,
        projected onto its bounds (Ipopt may stop a hair outside them)."""
        u = np.asarray(z, dtype=float) * self.scales
        values = dict(self.fixed)
        for j, name in enumerate(self.free_names):
            values[name] = float(u[j])
        if self.amplitudes:
            coulomb = u[self.free_names.index("b0")]
            coulomb = coulomb if coulomb > 0 else float(self.lower[self.free_names.index("b0")]
                                                        * self.scales[self.free_names.index("b0")])
            values["b0"] = -float(coulomb)
            values["b2"] = float(u[self.free_names.index("b2")] / coulomb)
        values = project(values, self.law, self.bounds, EXPONENT_GAP)
        return {name: values[name] for name in self.names}

    def feasible(self, z: np.ndarray) -> bool:
        """True when ``z`` lies inside the bounds and satisfies the linear constraints (the
        support of a flat prior over the parameter records' bounds)."""
        z = np.asarray(z, dtype=float)
        if not (np.all(z >= self.lower) and np.all(z <= self.upper)):
            return False
        g, lower = self._constraints(z)
        return all(float(value) >= bound for value, bound in zip(g, lower, strict=True))

    def physical(self, z: np.ndarray) -> np.ndarray:
        """The fitted parameters' values at ``z`` (paper's coordinates, order of
        :attr:`free_names`)."""
        values = self.values_of(z)
        return np.array([values[name] for name in self.free_names])

    def parameter_jacobian(self, z: np.ndarray) -> np.ndarray:
        """``d p / d u``: paper's parameters (:attr:`free_names`) by fit coordinates ``u``.

        The identity except for the amplitudes (``b0 = -coulomb``, ``b2 = speed / coulomb``);
        carries a covariance from fit coordinates to the paper's, ``G C G^T``.
        """
        k = len(self.free)
        jacobian = np.eye(k)
        if self.amplitudes:
            u = np.asarray(z, dtype=float) * self.scales
            i0, i2 = self.free_names.index("b0"), self.free_names.index("b2")
            coulomb, speed = u[i0], u[i2]
            jacobian[i0, i0] = -1.0
            jacobian[i2, i2] = 1.0 / coulomb
            jacobian[i2, i0] = -speed / coulomb**2
        return jacobian

    # ------------------------------------------------------------------ solve
    def normalised_weights(self, weights: np.ndarray | None) -> np.ndarray:
        """``weights / sum(weights)`` as the NLP parameter; None weighs every sample equally."""
        weights = np.ones(self.n) if weights is None else np.asarray(weights, dtype=float)
        if (weights.shape != (self.n,) or not np.all(np.isfinite(weights))
                or np.any(weights < 0) or weights.sum() <= 0):
            raise FitError(f"weights must have shape ({self.n},), be finite and >= 0, and have "
                           "a positive sum")
        return (weights / weights.sum())[None, :]

    def solve(self, z0: np.ndarray, weights: np.ndarray | None = None, *,
              hessian: Hessian | None = None,
              options: Mapping[str, Any] | None = None) -> Solution:
        """One Ipopt solve from ``z0`` (clipped to the bounds).

        Parameters
        ----------
        z0
            Start in normalised units (:meth:`z_of`).
        weights
            One per sample, >= 0 (zero leaves a sample out); None for equal weights.
        hessian
            Overrides the problem's default.
        options
            Ipopt options added to the problem's (e.g. :data:`WARM_START_OPTIONS`).
        """
        solver = self.solver(hessian, options)
        p = self.normalised_weights(weights)
        x0 = np.clip(np.asarray(z0, dtype=float), self.lower, self.upper)
        self._nlp(hessian or self.hessian)
        g_bounds = (list(self._g_lower), [math.inf] * len(self._g_lower))
        started = timer.perf_counter()
        result = solver(x0=x0, p=p, lbx=self.lower, ubx=self.upper, lbg=g_bounds[0],
                        ubg=g_bounds[1])
        seconds = timer.perf_counter() - started
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        objective = float(result["f"])
        return Solution(
            z=np.asarray(result["x"]).ravel(), objective=objective, status=status,
            success=status in SUCCESS and math.isfinite(objective),
            iterations=int(stats.get("iter_count", 0)), seconds=seconds,
            evaluation_seconds=sum(float(v) for k, v in stats.items()
                                   if k.startswith("t_wall_nlp_")),
        )

    # ------------------------------------------------------------------ evaluate
    def objective(self, z: np.ndarray, weights: np.ndarray | None = None) -> float:
        """The NLP objective at ``z`` (what :meth:`solve` minimises)."""
        return float(self._nlp(self.hessian)["loss"](z, self.normalised_weights(weights)))

    def model(self, z: np.ndarray) -> np.ndarray:
        """Law torque at every sample for ``z``, in units of :attr:`torque_scale`."""
        return np.asarray(self._model(z)).ravel()

    def residual(self, z: np.ndarray) -> np.ndarray:
        """Measured minus law torque at every sample, in units of :attr:`torque_scale`."""
        return self.torque - self.model(z)

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d(law torque / torque_scale) / dz at every sample, shape (n, n_free)."""
        return np.asarray(self._jacobian(z))

    def sum_of_squares(self, z: np.ndarray) -> float:
        """Unweighted sum of squared residuals at ``z``, in units of :attr:`torque_scale`.

        Built on first use as one SX graph of every sample (the map called on SX symbols
        expands): about five times faster per call than the mapped residual, which is what a
        sampler calling it tens of thousands of times needs.
        """
        if self._sum_of_squares is None:
            inputs1, model1, _ = self._sample_symbols()
            residual = inputs1[-1] - model1
            each = ca.Function("square", inputs1, [residual * residual]).map(
                self.n, [True] + [False] * 5, [True])
            z1 = ca.SX.sym("z", len(self.free))
            self._sum_of_squares = ca.Function("sum_of_squares", [z1],
                                               [each(z1, *self._data_arguments())])
        return float(self._sum_of_squares(np.asarray(z, dtype=float)))
