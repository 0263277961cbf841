"""Is an effect that the cross-validation finds present also identifiable on the record?

Two questions are kept apart: is the *effect* present, and is each of *its parameters*
separately determined. Presence is decided by the cross-validated error (the significance rule
of :mod:`drillid.diagnose.crossval`, applied by :class:`drillid.diagnose.candidates.Diagnosis`).
Evaluated on the fit with the effect over the whole record (:func:`identifiability`), the
effect is then **vetoed** (not identifiable) only when

* **the base law can absorb it**: its torque sensitivities lie in the span of the other
  parameters' (measured in the normalised fit coordinates of :mod:`drillid.identify.problem`,
  where the law's amplitudes are separate coordinates). The number is ``R``, the cosine of the
  largest principal angle between the span of the effect's columns of the Jacobian and the span
  of all other columns: even the change of torque the effect makes that the law's own
  parameters can least reproduce is reproduced to ``R``. ``R > 0.99``
  (:data:`drillid.identify.policy.CORRELATION_LIMIT`) vetoes: some change of the law's own
  shape does what the effect does (a viscous term ``c w`` at the bit is such a case). ``R`` is a
  property of the subspaces, so a trade-off *among the effect's own parameters* (``beta1`` and
  ``beta2`` when the fitted switch is slow and only ``beta1 beta2`` is determined) leaves it
  unchanged: such trade-offs are reported in ``notes`` ("fix beta2 or report beta1 beta2"),
  and the verdict stands. Degeneracies among the base law's own parameters do not count either;
* **the effect is off**: every parameter whose range contains zero (its "off" value) is within
  :data:`ZERO_SIGMAS` delete-a-block jackknife standard errors of zero, or sits on that bound;
* the torque depends on none of its parameters on these data.

A parameter of the effect on another bound (a switch that wants to be sharper than its bound)
is a note, not a veto. A parameter whose sensitivity is below :data:`SENSITIVITY_FLOOR` of the
effect's largest is listed as *undetermined* (a note).

The effect's ``confounded_with`` text is quoted in every explanation of the diagnosis.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from drillid.diagnose.crossval import CVScore
from drillid.diagnose.fitting import WeightedLawProblem
from drillid.identify.policy import CORRELATION_LIMIT, bound_side
from drillid.model.effects import get_effect

__all__ = ["EFFECT_DIRECTION_FLOOR", "SENSITIVITY_FLOOR", "ZERO_SIGMAS", "absorption",
           "identifiability"]

#: A parameter whose torque sensitivity (normalised units) is below this fraction of the
#: effect's largest is "undetermined by these data" and left out of the correlation test.
SENSITIVITY_FLOOR = 1e-3
#: Strength below this many jackknife standard errors is indistinguishable from zero.
ZERO_SIGMAS = 2.0


def _basis(matrix: np.ndarray, tolerance: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of the column span of ``matrix``: directions whose singular value is
    above ``tolerance`` times the largest (SVD)."""
    if matrix.shape[1] == 0:
        return np.zeros((matrix.shape[0], 0))
    u, singular, _ = np.linalg.svd(matrix, full_matrices=False)
    if singular.size == 0 or singular[0] == 0:
        return np.zeros((matrix.shape[0], 0))
    rank = int(np.sum(singular > tolerance * singular[0]))
    return u[:, :rank]


#: Directions of an effect's span weaker than this fraction of its strongest are left out of
#: :func:`absorption`: a near-exact trade-off among the effect's own parameters leaves a
#: direction that the data barely see, and whether the base law reproduces it says nothing
#: about the effect.
EFFECT_DIRECTION_FLOOR = 1e-3


def absorption(jacobian: np.ndarray, own: Sequence[int]) -> float:
    """``R``: how well the other columns of ``jacobian`` reproduce the span of columns ``own``.

    The cosine of the largest principal angle between the two spans (1: every change the
    effect makes is a change the other parameters can make; 0: some change is orthogonal to
    all of theirs). Invariant to any reparameterisation within either group.
    """
    others = [j for j in range(jacobian.shape[1]) if j not in set(own)]
    effect_basis = _basis(jacobian[:, list(own)], EFFECT_DIRECTION_FLOOR)
    other_basis = _basis(jacobian[:, others])
    if effect_basis.shape[1] == 0:
        return 1.0
    if other_basis.shape[1] == 0:
        return 0.0
    cosines = np.linalg.svd(effect_basis.T @ other_basis, compute_uv=False)
    if cosines.size < effect_basis.shape[1]:
        return 0.0  # more effect directions than other parameters: some are outside
    return float(np.clip(np.min(cosines), 0.0, 1.0))


def identifiability(problem: WeightedLawProblem, score: CVScore, effect_name: str,
                    improvement: float) -> tuple[bool, list[str], dict[str, Any]]:
    """Identifiability of ``effect_name`` on its full fit (module docstring).

    Returns
    -------
    (identifiable, reasons, details)
        ``reasons`` are the vetoes; ``details["notes"]`` the non-vetoing findings (trade-offs
        among the effect's own parameters, bounds, undetermined parameters).
    """
    effect = get_effect(effect_name)
    prefix = effect.parameter_prefix()
    own = [prefix + p.name for p in effect.parameters if p.name not in effect.fixed]
    own = [name for name in own if name in problem.free_names]
    free = problem.free_names
    jacobian = problem.jacobian(score.full.z)
    reasons: list[str] = []
    notes: list[str] = []
    details: dict[str, Any] = {"jackknife_std": {}, "tradeoffs": [], "on_bounds": {}}
    # Sensitivities in normalised units are comparable between the effect's parameters. A
    # parameter with (almost) none, such as the sharpness of a switch saturated on every sample,
    # is undetermined by these data but says nothing about whether the effect is present.
    norms = {name: float(np.linalg.norm(jacobian[:, free.index(name)])) for name in own}
    largest = max(norms.values(), default=0.0)
    sensitive = [n for n in own if norms[n] > SENSITIVITY_FLOOR * largest]
    details["undetermined"] = [n for n in own if n not in sensitive]
    for name in details["undetermined"]:
        notes.append(f"{name} is undetermined by these data (the torque barely depends on it)")
    if not sensitive:
        reasons.append("the torque does not depend on any of its parameters on these data")
    r = absorption(jacobian, [free.index(n) for n in sensitive]) if sensitive else 1.0
    details["absorption"] = r
    if sensitive and r > CORRELATION_LIMIT:
        reasons.append(f"the base law's own parameters reproduce every change of torque it makes "
                       f"(R = {r:.4f} > {CORRELATION_LIMIT}): the law's shape absorbs it")
    # Trade-offs among the effect's own parameters: reported, never a veto.
    covariance = np.linalg.pinv(jacobian.T @ jacobian)
    scale = np.sqrt(np.clip(np.diag(covariance), 1e-300, None))
    correlation = covariance / np.outer(scale, scale)
    for i, a in enumerate(sensitive):
        for b in sensitive[i + 1:]:
            rho = float(correlation[free.index(a), free.index(b)])
            if abs(rho) > CORRELATION_LIMIT:
                kind = "product" if rho < 0 else "ratio"
                combined = f"{a} {b}" if kind == "product" else f"{a}/{b}"
                details["tradeoffs"].append({"parameters": [a, b], "correlation": rho,
                                             "determined": combined})
                notes.append(f"{a} and {b} trade off (correlation {rho:+.4f}): only {combined} "
                             f"is determined; fix {b} or report {combined}")
    for name in own:
        details["jackknife_std"][name] = score.jackknife_std(name)
    zero_capable = [n for n in own
                    if problem.law.parameters[n].lower <= 0.0 <= problem.law.parameters[n].upper]
    off = []
    for name in own:
        parameter = problem.law.parameters[name]
        value = score.full.values[name]
        side = bound_side(value, parameter.lower, parameter.upper,
                          scale=float(problem.scales[free.index(name)]))
        if side is None:
            continue
        bound = parameter.lower if side == "lower" else parameter.upper
        details["on_bounds"][name] = side
        if bound == 0.0:
            off.append(name)
        else:
            notes.append(f"{name} = {value:.4g} sits on its {side} bound {bound:g}: only a "
                         f"{'lower' if side == 'upper' else 'upper'} limit of it is determined")
    details["condition_number"] = float(np.linalg.cond(jacobian.T @ jacobian))
    if zero_capable and all(
            n in off or abs(score.full.values[n]) < ZERO_SIGMAS * details["jackknife_std"][n]
            for n in zero_capable):
        listed = ", ".join(f"{n} = {score.full.values[n]:.3g} +/- "
                           f"{details['jackknife_std'][n]:.2g}" for n in zero_capable)
        reasons.append(f"its strength is indistinguishable from zero ({listed}, block "
                       "jackknife)")
    details["improvement"] = improvement
    details["notes"] = notes
    return (not reasons), reasons, details
