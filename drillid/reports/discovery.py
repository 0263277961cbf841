"""The discovery's part of a ``drillid diagnose --discover --report DIR`` folder.

:func:`discovery_figures` writes, from a fitted :class:`~drillid.diagnose.discovery.Discovery`:

``discovery_finding_<k>.png``
    The residual against the variable of each finding (the bit angle folded onto one revolution
    of its order, a step's coordinate, WOB times speed...), binned, with the discovered form
    binned alike (:func:`drillid.plots.discovery.finding_figure`).
``discovery_budget.png``
    The residual's spectrum against the noise model's, the bands where it exceeds shaded.
``discovery_search.png``
    The variance every candidate explains out of sample against the null's maximum.

:func:`discovery_markdown` writes the section: the budget, the findings, the form, what was not
tested and why, and the written effect.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from drillid.diagnose.crossval import correlation_time
from drillid.diagnose.discovery import Discovery, Finding
from drillid.plots.discovery import budget_figure, finding_figure, search_figure

logger = logging.getLogger(__name__)

__all__ = ["discovery_figures", "discovery_markdown"]

#: How each variable is named on an axis.
AXIS_LABELS = {
    "bit_speed_rad_s": "bit speed [rad/s]",
    "bit_acceleration_rad_s2": "bit acceleration [rad/s^2]",
    "torque_model_Nm": "model torque [N m]",
    "time_s": "time [s]",
    "depth_m": "depth [m]",
    "wob_N": "weight on bit [N]",
    "top_speed_rad_s": "top speed [rad/s]",
    "cycle_phase": "phase in the stick-slip cycle (peak to peak)",
}


def _axis(finding: Finding, discovery: Discovery) -> tuple[np.ndarray, str, bool]:
    """The x of a finding's figure, its label, and whether it is periodic."""
    values = discovery.variables_.values
    variable, kind = finding.variable, finding.kind
    if variable == "bit_angle_rad":
        order = int(kind.split()[1])
        return (np.mod(order * values["bit_angle_rad"], 2.0 * np.pi),
                f"{order} x bit angle, modulo one revolution [rad]", True)
    if kind == "lag":
        return (discovery.variables_.law_slope * values["bit_acceleration_rad_s2"],
                "dT/dw x bit acceleration [N m/s] (a delay tau leaves tau times this)", False)
    if variable == "wob_N x bit_speed_rad_s":
        wob = values["wob_N"]
        return ((wob - np.median(wob)) / np.median(wob) * values["bit_speed_rad_s"],
                "(W - median W) / median W x bit speed [rad/s]", False)
    if variable == "wob_N x torque_model_Nm":
        wob = values["wob_N"]
        return ((wob - np.median(wob)) / np.median(wob) * values["torque_model_Nm"],
                "(W - median W) / median W x model torque [N m]", False)
    if variable.startswith("branch"):
        return (values["branch"] * values["bit_speed_rad_s"],
                "bit speed, signed by the branch (+ accelerating) [rad/s]", False)
    return values[variable], AXIS_LABELS.get(variable, variable), variable == "cycle_phase"


def _prediction(discovery: Discovery) -> np.ndarray | None:
    form = discovery.form_
    if form.empty:
        return None
    total = np.zeros(discovery.variables_.n)
    for term, value in zip(form.terms, form.coefficients, strict=True):
        total += value * term.column
    return total - np.mean(total)


def discovery_figures(discovery: Discovery, folder: str | Path) -> list[tuple[str, str]]:
    """Write the discovery's figures into ``folder``; ``(file name, caption)`` pairs."""
    folder = Path(folder)
    variables = discovery.variables_
    residual = variables.residual
    dt = float(np.median(np.diff(variables.time))) if variables.n > 1 else 1.0
    tau = correlation_time(residual, dt)
    per_independent = max(1.0, 2.0 * tau / dt)
    prediction = _prediction(discovery)
    figures: list[tuple[str, str]] = []
    for index, finding in enumerate(discovery.findings_, start=1):
        x, label, periodic = _axis(finding, discovery)
        path = finding_figure(
            x, residual, prediction, folder / f"discovery_finding_{index}.png", xlabel=label,
            periodic=periodic, samples_per_independent=per_independent,
            title=f"finding {index}: {finding.variable} ({finding.kind}), "
                  f"{finding.variance_explained:.1%} explained out of sample")
        figures.append((path.name, (
            f"Finding {index}: {finding.words()}. The residual (measured minus model torque at "
            f"the judged samples, grey) against {label}, its binned mean with two standard "
            "errors (counting the samples of one correlation time as one), and the discovered "
            "form binned alike (red)" + (": " + discovery.form_.formula() if prediction is not
                                          None else "") + ".")))
    budget = discovery.budget_
    path = budget_figure(budget.frequencies, budget.observed_psd, budget.expected_psd,
                         [b.to_dict() for b in budget.bands], folder / "discovery_budget.png",
                         band_hz=budget.band_hz,
                         title=f"residual budget: unexplained {budget.unexplained_fraction:.0%}"
                               f" ({budget.interval[0]:.0%} to {budget.interval[1]:.0%})")
    figures.append((path.name, (
        "Residual budget: the PSD of the residual divided by the model torque (black) and what "
        f"the noise model makes on the same samples (blue: the mean of {budget.n_surrogates} "
        f"surrogates; {budget.noise.describe()}); shaded: bands where the residual exceeds it; "
        "dotted: the band of the unexplained fraction. " + budget.sentence() + ".")))
    found = {(f.variable, f.kind) for f in discovery.findings_}
    scores = [{**s, "finding": (s["variable"], s["kind"]) in found}
              for s in discovery.search_.scores_]
    quantile = float(np.quantile(discovery.search_.null_maxima_, 1.0 - discovery.level))
    path = search_figure(scores, quantile, folder / "discovery_search.png",
                         level=discovery.level,
                         title="where the residual lives: every candidate, out of sample")
    figures.append((path.name, (
        "Where the residual lives: the variance of the residual each candidate (variable and "
        "kind of dependence) explains out of sample on contiguous blocks (red: findings); "
        f"dashed: the {1 - discovery.level:.0%} quantile of the largest score over every "
        "candidate on null residuals (the record's residual shifted in time; noise-model "
        "surrogates for time and depth), the family-wise threshold.")))
    logger.info("wrote %d discovery figures to %s", len(figures), folder)
    return figures


def _percent(value: float) -> str:
    return f"{value:.1%}" if math.isfinite(value) else "n/a"


def discovery_markdown(payload: dict[str, Any], figures: list[tuple[str, str]] | None = None,
                       level: int = 2) -> str:
    """The discovery section of a diagnosis page (``payload``: ``Discovery.to_dict()``)."""
    from drillid.diagnose.report import figure_markdown

    title = "#" * level
    budget = payload["budget"]
    lines = [f"{title} Open-world discovery", "",
             f"**Residual budget.** {budget['sentence'][0].upper() + budget['sentence'][1:]}.",
             "", f"Noise model: {budget['noise_model']['source']}.", "",
             "| band [Hz] | residual power / noise model's | p | exceeds |", "|---|---|---|---|"]
    for band in budget["bands"]:
        lines.append(f"| {band['low_hz']:.3g}-{band['high_hz']:.3g} | {band['ratio']:.3g} | "
                     f"{band['p_value']:.3g} | {'yes' if band['exceeds'] else 'no'} |")
    lines += ["", "**Where it lives.** Every candidate with its variance explained out of "
              "sample and its family-wise p-value (findings in bold):", "",
              "| variable | kind | explained | p |", "|---|---|---|---|"]
    found = {(f["variable"], f["kind"]) for f in payload["findings"]}
    for score in payload["candidates"]:
        bold = "**" if (score["variable"], score["kind"]) in found else ""
        lines.append(f"| {bold}{score['variable']}{bold} | {score['kind']} | "
                     f"{_percent(score['variance_explained'])} | {score['p_value']:.3g} |")
    lines += [""]
    if payload["findings"]:
        lines += ["Findings, best first:", ""]
        for finding in payload["findings"]:
            detail = finding["detail"]
            extra = ""
            if "position" in detail:
                extra = f"; step at {detail['position']:.6g}, {detail['change_Nm']:+.4g} N m"
            if "delay_s" in detail:
                extra = f"; delay {detail['delay_s']:.3g} s"
            if "relative_amplitude" in detail:
                extra = f"; amplitude {detail['relative_amplitude']:.2%} of the torque"
            test = detail.get("angle_domain_f_test")
            if test:
                extra += (f"; angle-domain harmonic F-test F = {test['f_statistic']:.3g} "
                          f"(p = {test['p_value']:.2g})")
            lines.append(f"- {detail.get('description', finding['kind'])}: "
                         f"{finding['variance_explained']:.1%} explained (p = "
                         f"{finding['p_value']:.2g}){extra}")
        lines += ["", f"**The form.** `{payload['form']['formula']}` (sparse regression, "
                  "scikit-learn's LassoCV on the same blocks; values with 95 % intervals)."]
    else:
        lines += ["No variable explains the residual beyond its nulls."]
    for key, why in payload["form"].get("not_writable", {}).items():
        lines += ["", f"Not expressible as a law effect: {key}: {why}."]
    if payload.get("skipped"):
        lines += ["", "Not tested: " + "; ".join(f"{k} ({v})"
                                                  for k, v in payload["skipped"].items()) + "."]
    written = payload.get("written_effect")
    if written:
        lines += ["", f"**Written effect.** `{written['file']}` registers `{written['name']}`; "
                  "it is scored with the library's candidates above (same folds, same rule)."]
    if figures:
        lines += [""] + figure_markdown(figures)
    return "\n".join(lines).rstrip("\n") + "\n"
