"""The form of the missing term: a sparse regression of the residual on candidate terms.

From the findings of :mod:`~drillid.diagnose.discovery.dependence`, a library of candidate
terms is built on the variables found (:func:`term_library`): powers and saturations of the
speed and Stribeck-like decays ``exp(-w / v)``, the acceleration and the branch, sines and
cosines of the angle orders found, products with the weight on bit, trends and the step found
in time or depth, the lag of the speed channel. Each term is written three ways: as a column of
numbers on the judged samples (its value per unit coefficient, in N m), as a formula a person
reads, and as the CasADi expression of an effect hook (:mod:`drillid.diagnose.discovery.writer`).
A term either adds a torque (``extra_torque``, its coefficient in N m per unit of the term),
scales the whole torque (``torque_scale``, dimensionless: the column is ``T_model f``) or
changes the speed the law sees (``kinematics``: a delayed speed channel).

The regression is scikit-learn's :class:`~sklearn.linear_model.LassoCV` on standardised columns
with the diagnosis's contiguous time blocks as its folds (random K-fold would put every test
sample's correlated neighbours into the training set, and the lasso would keep terms that fit
eta). scikit-learn rather than pysindy: the target here is a residual torque, a static map of
measured variables, not a time derivative; what is needed is a lasso path with cross-validated
sparsity on *given* splits, which :class:`LassoCV` takes as ``cv=`` directly, while pysindy's
thresholded least squares is built around derivative estimation and has no blocked
cross-validation of its own. The selected terms are refitted by ordinary least squares (the
lasso shrinks what it keeps), with delete-a-block jackknife standard errors over
:data:`JACKKNIFE_BLOCKS` contiguous blocks (the residual is correlated over seconds); while the
weakest term's 95 % interval holds zero it is dropped and the rest refitted (the lasso keeps
correlated look-alikes together, a step both as a scale and as an added torque).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drillid.diagnose.crossval import Fold
from drillid.diagnose.discovery.dependence import Finding
from drillid.diagnose.discovery.variables import RecordVariables

logger = logging.getLogger(__name__)

__all__ = ["JACKKNIFE_BLOCKS", "DiscoveredForm", "Term", "fit_form", "term_library"]

#: Contiguous blocks of the jackknife standard errors.
JACKKNIFE_BLOCKS = 10
#: Stribeck-like decay speeds [rad/s] of the speed terms.
DECAY_SPEEDS = (0.5, 1.0, 2.0, 4.0)
#: Width of the smooth sign of the acceleration [rad/s^2].
BRANCH_WIDTH = 0.05
#: Two selected terms whose columns correlate beyond this are look-alikes: the weaker goes.
LOOK_ALIKE = 0.95
#: A selected term is kept only when its value is this many jackknife standard errors from
#: zero (its 95 % interval excludes zero); the weakest is dropped and the rest refitted.
MIN_T = 1.96


@dataclass(frozen=True)
class Constant:
    """A data constant of a term (a reference WOB, a step position): held in every fit."""

    name: str
    value: float
    unit: str
    description: str
    #: How a new record sets it (``"median wob_N"``, ``"centre time_s"``, ...); "" keeps the
    #: value found.
    rule: str = ""


@dataclass(frozen=True)
class Term:
    """One candidate term (module docstring).

    Attributes
    ----------
    key
        The coefficient's local parameter name.
    variable
        The variable it belongs to.
    hook
        ``extra_torque``, ``torque_scale`` or ``kinematics``.
    formula
        Readable, with ``{c}`` where the coefficient goes.
    unit
        The coefficient's unit.
    expression
        CasADi source of the term per unit coefficient, in ``w``, ``a``, ``t``, ``ch[...]``,
        ``p[...]``.
    requires
        Channels it reads.
    constants
        Its data constants.
    column
        Its value per unit coefficient on the judged samples [N m].
    description
        In words.
    """

    key: str
    variable: str
    hook: str
    formula: str
    unit: str
    expression: str
    requires: tuple[str, ...]
    constants: tuple[Constant, ...]
    column: np.ndarray = field(repr=False, compare=False)
    description: str = ""


def _times(order: int) -> str:
    return {1: "once", 2: "twice"}.get(order, f"{order} times")


def _centre_and_half(x: np.ndarray) -> tuple[float, float]:
    low, high = float(np.min(x)), float(np.max(x))
    return 0.5 * (low + high), max(0.5 * (high - low), 1e-9 * max(abs(low), abs(high), 1.0))


def term_library(findings: Sequence[Finding], variables: RecordVariables) -> list[Term]:
    """The candidate terms of the variables found (module docstring)."""
    values = variables.values
    model = variables.model_torque
    w = values["bit_speed_rad_s"]
    a = values["bit_acceleration_rad_s2"]
    terms: dict[str, Term] = {}

    def add(term: Term) -> None:
        terms.setdefault(term.key, term)

    def speed_terms() -> None:
        add(Term("viscous", "bit_speed_rad_s", "extra_torque", "{c} w", "N m s/rad", "w", (), (),
                 w, "a torque proportional to the bit speed"))
        add(Term("speed_squared", "bit_speed_rad_s", "extra_torque", "{c} w^2", "N m s^2/rad^2",
                 "w * w", (), (), w**2, "a torque growing with the square of the speed"))
        add(Term("speed_root", "bit_speed_rad_s", "extra_torque", "{c} sqrt(w)",
                 "N m (s/rad)^0.5", "ca.sqrt(ca.fmax(w, 0.0))", (), (),
                 np.sqrt(np.maximum(w, 0.0)), "a torque growing with the root of the speed"))
        for v in DECAY_SPEEDS:
            key = f"decay_{str(v).replace('.', 'p')}"
            add(Term(key, "bit_speed_rad_s", "extra_torque", f"{{c}} exp(-w / {v:g})", "N m",
                     f"ca.exp(-w / {v!r})", (), (), np.exp(-w / v),
                     f"a Stribeck-like torque decaying over {v:g} rad/s"))

    def relative(name: str, symbol: str, unit: str, rule: str, words: str) -> tuple[str, np.ndarray,
                                                                                   Constant]:
        reference = float(np.median(values[name]))
        reference = reference if reference != 0 else 1.0
        constant = Constant(f"{symbol}_reference", reference, unit, f"reference {words}", rule)
        expression = f"(ch[{name!r}] - p[{constant.name!r}]) / p[{constant.name!r}]"
        return expression, (values[name] - reference) / reference, constant

    for finding in findings:
        variable, kind = finding.variable, finding.kind
        if variable == "bit_speed_rad_s" and kind == "lag":
            add(Term("delay_s", "bit_speed_rad_s", "kinematics", "w(t + {c})", "s", "",
                     (), (), variables.law_slope * a,
                     "the speed channel is recorded c seconds late (the law sees w + c a)"))
        elif variable == "bit_speed_rad_s":
            speed_terms()
        elif variable == "bit_acceleration_rad_s2":
            add(Term("acceleration", variable, "extra_torque", "{c} a", "N m s^2/rad", "a", (), (),
                     a, "a torque proportional to the acceleration"))
            add(Term("acceleration_saturated", variable, "extra_torque", "{c} tanh(a / 0.5)",
                     "N m", "ca.tanh(a / 0.5)", (), (), np.tanh(a / 0.5),
                     "a torque that saturates with the acceleration"))
        elif variable.startswith("branch"):
            sign = np.tanh(a / BRANCH_WIDTH)
            add(Term("branch", "branch", "extra_torque", f"{{c}} tanh(a / {BRANCH_WIDTH:g})", "N m",
                     f"ca.tanh(a / {BRANCH_WIDTH!r})", (), (), sign,
                     "a torque of opposite sign on the two branches"))
            add(Term("branch_speed", "branch", "extra_torque",
                     f"{{c}} tanh(a / {BRANCH_WIDTH:g}) w", "N m s/rad",
                     f"ca.tanh(a / {BRANCH_WIDTH!r}) * w", (), (), sign * w,
                     "a branch difference growing with speed"))
        elif variable.startswith("wob_N"):
            expression, x, constant = relative("wob_N", "wob", "N", "median wob_N",
                                               "weight on bit (the record's median)")
            add(Term("wob_scale", "wob_N", "torque_scale", "{c} (W - W_ref) / W_ref", "1",
                     expression, ("wob_N",), (constant,), model * x,
                     "the torque scales with the weight on bit"))
            add(Term("wob_speed", "wob_N", "extra_torque", "{c} (W - W_ref) / W_ref w",
                     "N m s/rad", f"{expression} * w", ("wob_N",), (constant,), x * w,
                     "a torque in weight on bit times speed"))
            add(Term("wob_offset", "wob_N", "extra_torque", "{c} (W - W_ref) / W_ref", "N m",
                     expression, ("wob_N",), (constant,), x,
                     "a torque that grows with the weight on bit"))
            if "x bit_speed" in variable:
                add(Term("viscous", "bit_speed_rad_s", "extra_torque", "{c} w", "N m s/rad", "w",
                         (), (), w, "a torque proportional to the bit speed"))
        elif variable == "top_speed_rad_s":
            expression, x, constant = relative("top_speed_rad_s", "top_speed", "rad/s",
                                               "median top_speed_rad_s", "top speed")
            add(Term("top_speed_scale", variable, "torque_scale", "{c} (W_top - W_ref) / W_ref",
                     "1", expression, (variable,), (constant,), model * x,
                     "the torque scales with the top speed"))
        elif variable in ("time_s", "depth_m"):
            symbol = "time" if variable == "time_s" else "depth"
            unit = "s" if variable == "time_s" else "m"
            source = "t" if variable == "time_s" else "ch['depth_m']"
            requires = () if variable == "time_s" else ("depth_m",)
            coordinate = values[variable]
            if kind == "step":
                position = float(finding.detail["position"])
                constant = Constant(f"{symbol}_step_{unit}", position, unit,
                                    f"the {symbol} of the step found")
                expression = f"ca.if_else({source} > p[{constant.name!r}], 1.0, 0.0)"
                above = (coordinate > position).astype(float)
                add(Term(f"{symbol}_step_scale", variable, "torque_scale",
                         f"{{c}} H({symbol} - {position:.6g})", "1", expression, requires,
                         (constant,), model * above,
                         f"the torque scales up by c past {symbol} {position:.6g} {unit}"))
                add(Term(f"{symbol}_step", variable, "extra_torque",
                         f"{{c}} H({symbol} - {position:.6g})", "N m", expression, requires,
                         (constant,), above, f"a torque step past {symbol} {position:.6g} {unit}"))
            else:
                centre, half = _centre_and_half(coordinate)
                constants = (Constant(f"{symbol}_centre_{unit}", centre, unit,
                                      f"middle of the record's {symbol}", f"centre {variable}"),
                             Constant(f"{symbol}_half_span_{unit}", half, unit,
                                      f"half the record's {symbol} span", f"half-span {variable}"))
                x = (coordinate - centre) / half
                u = (f"(({source}) - p[{constants[0].name!r}]) / p[{constants[1].name!r}]")
                add(Term(f"{symbol}_trend", variable, "torque_scale", f"{{c}} u, u = ({symbol} - "
                         "centre) / half span", "1", u, requires, constants, model * x,
                         f"the torque drifts linearly with {symbol}"))
                add(Term(f"{symbol}_curvature", variable, "torque_scale", "{c} u^2", "1",
                         f"({u}) ** 2", requires, constants, model * x**2,
                         f"the torque drifts quadratically with {symbol}"))
        elif variable == "bit_angle_rad" and kind.startswith("order"):
            order = int(kind.split()[1])
            theta = values["bit_angle_rad"]
            for function in ("sin", "cos"):
                add(Term(f"order{order}_{function}", variable, "torque_scale",
                         f"{{c}} {function}({order} theta)", "1",
                         f"ca.{function}({order} * ch['bit_angle_rad'])", ("bit_angle_rad",),
                         (), model * getattr(np, function)(order * theta),
                         f"a relative torque modulation {_times(order)} per revolution"))
    return list(terms.values())


@dataclass
class DiscoveredForm:
    """The selected terms with their values and intervals.

    Attributes
    ----------
    terms
        The selected terms.
    coefficients, std_errors
        Their least-squares values and jackknife standard errors (the terms' units).
    variance_explained
        Of the residual, out of sample (the lasso's blocked CV at its chosen penalty).
    alpha
        The lasso's penalty chosen by cross-validation.
    library
        Keys of every candidate term.
    not_writable
        Findings no term can express (the torque level, the cycle phase), with the reason.
    """

    terms: list[Term]
    coefficients: np.ndarray
    std_errors: np.ndarray
    variance_explained: float
    alpha: float
    library: list[str]
    not_writable: dict[str, str] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return not self.terms

    def formula(self) -> str:
        """The correction as one formula with values and 95 % intervals."""
        if self.empty:
            return "no term selected"
        parts = {"torque_scale": [], "extra_torque": [], "kinematics": []}
        for term, value, error in zip(self.terms, self.coefficients, self.std_errors,
                                      strict=True):
            unit = "" if term.unit == "1" else f" {term.unit}"
            interval = f"({value:.4g} +/- {1.96 * error:.2g}{unit})"
            parts[term.hook].append(term.formula.format(c=interval))
        text = "T = T_law"
        if parts["kinematics"]:
            text = "T = T_law(" + ", ".join(parts["kinematics"]) + ")"
        if parts["torque_scale"]:
            text += " x (1 + " + " + ".join(parts["torque_scale"]) + ")"
        if parts["extra_torque"]:
            text += " + " + " + ".join(parts["extra_torque"])
        return text

    def to_dict(self) -> dict[str, Any]:
        return {
            "formula": self.formula(),
            "terms": [{"key": t.key, "variable": t.variable, "hook": t.hook,
                       "formula": t.formula, "unit": t.unit, "value": float(v),
                       "std_error": float(e), "description": t.description}
                      for t, v, e in zip(self.terms, self.coefficients, self.std_errors,
                                         strict=True)],
            "variance_explained": self.variance_explained,
            "alpha": self.alpha,
            "library": list(self.library),
            "not_writable": dict(self.not_writable),
        }


def _jackknife(design: np.ndarray, y: np.ndarray, blocks: int = JACKKNIFE_BLOCKS) -> np.ndarray:
    n = y.size
    edges = np.linspace(0, n, blocks + 1).astype(int)
    estimates = []
    for k in range(blocks):
        keep = np.ones(n, dtype=bool)
        keep[edges[k]:edges[k + 1]] = False
        coefficients, *_ = np.linalg.lstsq(design[keep], y[keep], rcond=None)
        estimates.append(coefficients)
    estimates = np.array(estimates)
    return np.sqrt((blocks - 1) / blocks
                   * np.sum((estimates - estimates.mean(axis=0)) ** 2, axis=0))


def fit_form(findings: Sequence[Finding], variables: RecordVariables,
             folds: Sequence[Fold]) -> DiscoveredForm:
    """The sparse regression of the module docstring."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.linear_model import LassoCV

    not_writable = {f"{f.variable} ({f.kind})": reason for f in findings
                    for reason in [_not_writable(f)] if reason}
    library = term_library(findings, variables)
    if not library:
        return DiscoveredForm([], np.zeros(0), np.zeros(0), 0.0, math.nan, [], not_writable)
    y = np.asarray(variables.residual, dtype=float)
    columns = np.column_stack([term.column for term in library])
    scale = np.std(columns, axis=0)
    usable = scale > 0
    library = [term for term, keep in zip(library, usable, strict=True) if keep]
    columns, scale = columns[:, usable], scale[usable]
    standard = (columns - columns.mean(axis=0)) / scale
    splits = [(np.flatnonzero(f.train), np.flatnonzero(f.test)) for f in folds]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        lasso = LassoCV(cv=splits, alphas=40, max_iter=5000, random_state=0).fit(standard, y)
    selected = np.flatnonzero(np.abs(lasso.coef_) > 1e-12)
    # The variance the lasso explains out of sample at its chosen penalty.
    best = int(np.argmin(lasso.mse_path_.mean(axis=1)))
    pooled_mse = float(np.mean(lasso.mse_path_[best]))
    explained = 1.0 - pooled_mse / float(np.var(y))
    if selected.size == 0:
        logger.info("form: the lasso keeps no term (alpha %.3g)", lasso.alpha_)
        return DiscoveredForm([], np.zeros(0), np.zeros(0), explained, float(lasso.alpha_),
                              [t.key for t in library], not_writable)
    selected = _distinct(list(selected), columns, np.abs(lasso.coef_))
    while True:
        design = np.column_stack([np.ones(y.size), columns[:, selected]])
        coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
        errors = _jackknife(design, y)
        t_values = np.abs(coefficients[1:]) / np.where(errors[1:] > 0, errors[1:], np.inf)
        weakest = int(np.argmin(t_values))
        # The lasso keeps correlated look-alikes together (a step as a scale and as an added
        # torque); the least determined is dropped while its interval holds zero.
        if len(selected) == 1 or t_values[weakest] >= MIN_T:
            break
        selected.pop(weakest)
    chosen = [library[i] for i in selected]
    logger.info("form: %d of %d terms kept (%s)", len(chosen), len(library),
                ", ".join(t.key for t in chosen))
    return DiscoveredForm(chosen, coefficients[1:], errors[1:], explained,
                          float(lasso.alpha_), [t.key for t in library], not_writable)


def _distinct(selected: list[int], columns: np.ndarray, weight: np.ndarray) -> list[int]:
    """The selected terms without look-alikes: a term whose column correlates with a kept
    one's beyond :data:`LOOK_ALIKE` is dropped (kept first: the larger standardised lasso
    coefficient). Two such terms are one term twice (a step as a scale and as an added torque)
    and their refitted values trade off without end."""
    kept: list[int] = []
    for index in sorted(selected, key=lambda i: -weight[i]):
        column = columns[:, index]
        if all(abs(np.corrcoef(column, columns[:, other])[0, 1]) <= LOOK_ALIKE
               for other in kept):
            kept.append(index)
    return sorted(kept)


def _not_writable(finding: Finding) -> str:
    if finding.variable == "torque_model_Nm":
        return ("a dependence on the model's own torque level is a change of the law's shape or "
                "scale: refit the law, or look at the speed and WOB findings")
    if finding.variable == "cycle_phase":
        return ("the phase of the stick-slip cycle is a state of the string, not an input of "
                "the bit-rock law: look at the speed and acceleration findings")
    return ""
