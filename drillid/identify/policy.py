"""One fitting policy for every law fit: what is held fixed, what "on a bound" means, the limits.

:class:`drillid.identify.lawfit.LawFit`, the diagnosis (:mod:`drillid.diagnose`) and
``drillid calibrate --effects`` all take these rules from here, so a calibration and the
diagnosis that suggested it fit the same model the same way.

Held fixed (:func:`held_fixed`)
    ``b1`` (the steepness of the Coulomb term at zero speed: slip samples do not determine it,
    see :mod:`drillid.identify.lawfit`) at its default unless the user gives it, and every
    effect's *data-derived constants* (``Effect.fixed``: a median weight on bit, a reference
    time) at the value the effect guesses from the data. A constant is a reference point of the
    model, not an unknown: freeing it makes the curvature singular (measured: ``wob_coupling``
    with ``wob_reference_N`` free gave b0 = -4290 against the true -3478, condition number
    infinite). The user may override a constant's *value*, never free it.

On a bound (:func:`bound_side`)
    A fitted value within ``BOUND_TOLERANCE`` (relative to the bound's magnitude, or to the
    parameter's typical magnitude for a bound at zero) of a bound. Ipopt's interior point stops
    a hair inside or, within its tolerance, a hair outside; :func:`project` puts the answer back
    in the box before anything else sees it.

Limits
    :data:`CORRELATION_LIMIT` for a pair of fitted coordinates that cannot be told apart,
    :data:`CONDITION_LIMIT` for a near-singular curvature, :data:`UNDETERMINED_LOG_STD` for a
    direction of the log-parameters that the data leave undetermined.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw

__all__ = [
    "BOUND_TOLERANCE",
    "CONDITION_LIMIT",
    "CORRELATION_LIMIT",
    "UNDETERMINED_LOG_STD",
    "bound_side",
    "determined_combinations",
    "held_fixed",
    "held_from_values",
    "on_bound_report",
    "project",
]

#: Correlation above which two fitted coordinates are reported as not separable.
CORRELATION_LIMIT = 0.99
#: Condition number of the normalised curvature above which a fit is near-singular.
CONDITION_LIMIT = 1e10
#: Relative distance to a bound below which a value counts as on it.
BOUND_TOLERANCE = 1e-4
#: Standard deviation of a combination of log-parameters above which the data leave it
#: undetermined (0.5: the combination is known to no better than a factor of about 1.6).
UNDETERMINED_LOG_STD = 0.5


def held_fixed(law: BitRockLaw, data_frame: Any | None,
               user: Mapping[str, float] | None = None) -> dict[str, float]:
    """The parameters a fit of ``law`` holds fixed, by the rule of the module docstring.

    Parameters
    ----------
    law
        The law to be fitted.
    data_frame
        What :meth:`Effect.guess` reads to set the constants (the usable samples); None only
        when the law has no effect with constants.
    user
        Values the user fixes. None: ``b1`` at its default. A mapping (``{}`` included) replaces
        that default: ``{}`` fits ``b1``. Effect constants are held in every case.
    """
    names = law.parameters.names
    fixed = ({"b1": float(law.parameters["b1"].default)} if user is None
             else {k: float(v) for k, v in user.items()})
    unknown = sorted(set(fixed) - set(names))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)} to fix; the law "
                          f"{law.label} has {', '.join(names)}")
    for effect in law.effects:
        constants = effect.fixed_prefixed()
        if not constants:
            continue
        missing = [name for name in constants if name not in fixed]
        if not missing:
            continue
        if data_frame is None:
            raise ConfigError(f"effect {effect.name} sets its constants from data; give the data")
        guessed = effect.guess(data_frame)
        prefix = effect.parameter_prefix()
        for name in missing:
            fixed[name] = float(guessed[name[len(prefix):]])
    for name, value in fixed.items():
        law.parameters[name].check(value)
    return fixed


def held_from_values(law: BitRockLaw, values: Mapping[str, float]) -> dict[str, float]:
    """What :func:`held_fixed` holds, taken from a calibrated model's ``values`` (a refit of a
    calibrated structure keeps its ``b1`` and its effects' constants)."""
    held = {"b1": float(values["b1"])}
    for effect in law.effects:
        for name in effect.fixed_prefixed():
            held[name] = float(values[name])
    return held


def bound_side(value: float, lower: float, upper: float, scale: float = 1.0) -> str | None:
    """``"lower"`` or ``"upper"`` when ``value`` is on that bound (module docstring), else None.

    ``scale`` is the parameter's typical magnitude, used for a bound at zero.
    """
    for side, bound in (("lower", lower), ("upper", upper)):
        if not math.isfinite(bound):
            continue
        reference = abs(bound) if bound != 0 else abs(scale)
        if abs(value - bound) <= BOUND_TOLERANCE * max(reference, 1e-12):
            return side
    return None


def project(values: Mapping[str, float], law: BitRockLaw,
            bounds: Mapping[str, tuple[float, float]] | None = None,
            gap: float = 1e-3) -> dict[str, float]:
    """``values`` clipped into their bounds (and ``b4 <= b5 - gap``): Ipopt's answer in the box."""
    limits = {p.name: (p.lower, p.upper) for p in law.parameters}
    limits.update(bounds or {})
    projected = {name: float(np.clip(value, *limits[name])) if name in limits else float(value)
                 for name, value in values.items()}
    if "b4" in projected and "b5" in projected and projected["b5"] - projected["b4"] < gap:
        # The constraint is satisfied to Ipopt's tolerance; restore it exactly, moving b4 down
        # unless that leaves its bound.
        projected["b4"] = max(limits["b4"][0], projected["b5"] - gap)
        projected["b5"] = max(projected["b5"], projected["b4"] + gap)
    return projected


def on_bound_report(values: Mapping[str, float], names: Sequence[str], law: BitRockLaw,
                    bounds: Mapping[str, tuple[float, float]] | None = None,
                    scales: Mapping[str, float] | None = None) -> dict[str, str]:
    """``{name: "lower" | "upper"}`` for every fitted parameter on a bound."""
    limits = {p.name: (p.lower, p.upper) for p in law.parameters}
    limits.update(bounds or {})
    report = {}
    for name in names:
        scale = (scales or {}).get(name, abs(values[name]) or 1.0)
        side = bound_side(values[name], *limits[name], scale=scale)
        if side is not None:
            report[name] = side
    return report


def determined_combinations(covariance: np.ndarray, names: Sequence[str],
                            values: Mapping[str, float],
                            limit: float = UNDETERMINED_LOG_STD) -> list[dict[str, Any]]:
    """Directions of the log-parameters that the data leave undetermined, named in words.

    The covariance of the fitted parameters (paper's coordinates) is carried to their
    logarithms, ``cov(log|p|) = D^-1 cov D^-1`` with ``D = diag(p)``; an eigen-direction whose
    standard deviation exceeds ``limit`` is undetermined. Its two largest components name it:
    opposite signs of similar size mean only the *product* is determined (moving one up and the
    other down changes nothing), equal signs only the *ratio*, a single component that the
    parameter itself is undetermined. Parameters at zero have no logarithm and are left out.

    Returns
    -------
    list of dict
        ``{"parameters": [...], "kind": "product" | "ratio" | "single" | "combination" |
        "neither",
        "log_std": float, "text": str}``, worst first.
    """
    names = list(names)
    usable = [i for i, n in enumerate(names) if values[n] != 0 and math.isfinite(values[n])]
    if not usable:
        return []
    d = np.array([values[names[i]] for i in usable])
    sub = np.asarray(covariance, dtype=float)[np.ix_(usable, usable)]
    if not np.all(np.isfinite(sub)):
        return []
    log_covariance = sub / np.outer(d, d)
    eigenvalues, eigenvectors = np.linalg.eigh(0.5 * (log_covariance + log_covariance.T))
    found = []
    for k in np.argsort(-eigenvalues):
        std = float(math.sqrt(max(eigenvalues[k], 0.0)))
        if std <= limit:
            break
        vector = eigenvectors[:, k]
        order = np.argsort(-np.abs(vector))
        first = order[0]
        a = names[usable[first]]
        if len(order) > 1 and abs(vector[order[1]]) > 0.5 * abs(vector[first]):
            second = order[1]
            b = names[usable[second]]
            same = vector[first] * vector[second] > 0
            kind = "ratio" if same else "product"
            if len(order) > 2 and abs(vector[order[2]]) > 0.5 * abs(vector[first]):
                involved = [names[usable[i]] for i in order[:3]]
                kind = "combination"
                text = (f"the combination of {', '.join(involved)} along "
                        f"{', '.join(f'{vector[i]:+.2f}' for i in order[:3])} (in log) is "
                        f"undetermined (std {std:.2g} in log)")
                found.append({"parameters": involved, "kind": kind, "log_std": std,
                              "text": text})
                continue
            symbol = "/" if same else " "
            text = (f"only {a}{symbol}{b} is determined: {a} and {b} trade off along the data "
                    f"(std {std:.2g} in log); fix one of them or report {a}{symbol}{b}")
            found.append({"parameters": [a, b], "kind": kind, "log_std": std, "text": text})
        else:
            text = f"{a} is undetermined by these data (std {std:.2g} in log); fix it"
            found.append({"parameters": [a], "kind": "single", "log_std": std, "text": text})
    return _merge_pairs(found)


def _merge_pairs(found: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Two undetermined directions in the same pair of parameters leave neither determined
    (not their product *and* their ratio): one entry says so."""
    merged: list[dict[str, Any]] = []
    seen: dict[frozenset[str], int] = {}
    for entry in found:
        key = frozenset(entry["parameters"])
        if len(key) == 2 and key in seen:
            first = merged[seen[key]]
            a, b = first["parameters"]
            std = max(first["log_std"], entry["log_std"])
            merged[seen[key]] = {"parameters": [a, b], "kind": "neither", "log_std": std,
                                 "text": f"neither {a} nor {b} is determined by these data "
                                         f"(std {std:.2g} in log along both of their "
                                         "combinations); fix one of them"}
            continue
        seen[key] = len(merged)
        merged.append(entry)
    return merged
