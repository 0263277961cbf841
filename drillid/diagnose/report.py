"""Markdown reports of ``drillid compare`` and ``drillid diagnose`` (with figures)."""

from __future__ import annotations

import inspect
import logging
import math
import re
import sys
from collections.abc import Sequence
from typing import Any

from drillid.model.effects import get_effect
from drillid.model.law import LAWS

logger = logging.getLogger(__name__)

__all__ = ["add_command", "compare_markdown", "diagnosis_markdown", "figure_markdown",
           "steps_markdown"]


def add_command(data: str, effects: list[str], verdict: str,
                string: str | None = None) -> str:
    """The exact command that recalibrates the model with ``verdict`` added.

    A dynamic-level verdict (``top_drive``) does not change the law: the command recalibrates
    the law as it is and then simulates the string driven by the measured top speed
    (``drillid compare``'s dynamic level, whose default drive is the measured one).
    """
    dynamic = get_effect(verdict).level == "dynamic"
    # Calibration fits the law: dynamic-level effects of the model are not among its effects.
    law = "paper" if set(LAWS["paper"]) <= set(effects) else "base"
    own = [e for e in effects if e not in LAWS[law] and get_effect(e).level == "law"]
    own += [] if dynamic else [verdict]
    command = f"drillid calibrate {data} --law {law}"
    if own:
        command += f" --effects {','.join(own)}"
    # The diagnosis accepts records without complete stick-slip cycles; so must the command.
    command += " --min-cycles 0 --out calibrated.toml"
    if dynamic:
        command += f" && drillid compare {data} --params calibrated.toml"
        if string is not None:
            command += f" --string {string}"
    return command


def physics_section(effect: Any) -> str:
    """The "Physics" section of an effect module's docstring (empty when it has none).

    The whole section is kept, equations included: its first paragraph often ends with a colon
    that introduces the equation.
    """
    module = sys.modules.get(type(effect).__module__)
    text = inspect.cleandoc(module.__doc__ or "") if module is not None else ""
    match = re.search(r"^Physics\n-+\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", text,
                      flags=re.MULTILINE | re.DOTALL)
    return match.group(1).strip() if match else ""


def _number(value: Any, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def _percent(value: Any) -> str:
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{100 * value:+.1f} %"


def compare_markdown(metrics: dict[str, Any], sentences: list[str], label: str,
                     figures: list[str], dynamic: dict[str, Any] | None = None, *,
                     dynamic_after: dict[str, Any] | None = None,
                     after_label: str | None = None) -> str:
    """Report of ``drillid compare``: the law-level errors, where the model fails and, with
    ``dynamic`` (a :func:`~drillid.diagnose.compare.dynamic_comparison` result), the cycle
    statistics measured vs simulated with their relative errors, also for the ``after`` model
    when ``dynamic_after`` is given."""
    # The first two rows are the parameter file's values as given; the cross-validated row is
    # the same structure refitted on the other blocks: two different models, said so per row.
    lines = [f"# Model vs measurements: {label}", "",
             "| model | metric | value |", "|---|---|---|",
             f"| {label}, values as given | RMSE (slip samples) | "
             f"{_number(metrics['rmse_Nm'])} N m |",
             f"| {label}, values as given | normalised RMSE | {_number(metrics['nrmse'])} |",
             f"| {label} refitted to the other blocks | cross-validated RMSE "
             f"({metrics.get('cv_n_folds', '-')} blocks) | {_number(metrics['cv_rmse_Nm'])} N m |",
             f"| | samples judged | {metrics['n_used']} of {metrics['n_samples']} |", "",
             "## Where it fails", ""]
    lines += [f"- {s}" for s in sentences]
    if dynamic is not None:
        models = [(label, dynamic)]
        if dynamic_after is not None:
            models = [(f"before: {label}", dynamic),
                      (f"after: {after_label or 'after'}", dynamic_after)]
        lines += ["", f"## Dynamic level (string driven by the {dynamic['drive']} top speed)", "",
                  "Cycle statistics measured vs simulated; error (simulated - measured) / "
                  "|measured|.", "",
                  "| statistic | measured | " + " | ".join(f"{name} | error"
                                                          for name, _ in models) + " |",
                  "|---|---|" + "---|---|" * len(models)]
        for key, value in dynamic["measured"].items():
            cells = [f"{_number(result['simulated'][key])} | "
                     f"{_percent(result['relative_errors'][key])}" for _, result in models]
            lines.append(f"| {key} | {_number(value)} | " + " | ".join(cells) + " |")
        lines.append("| mean abs. error (min_speed_rad_s not scored) | | " + " | ".join(
            f"| {_percent(result['mean_abs_relative_error']).lstrip('+')} over "
            f"{result.get('n_scored_statistics', '-')}" for _, result in models) + " |")
    lines += ["", "## Figures", ""] + [f"![]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def figure_markdown(figures: Sequence[str | tuple[str, str]]) -> list[str]:
    """Markdown lines of figures: a bare path, or ``(path, caption)`` (alt text and caption)."""
    lines: list[str] = []
    for figure in figures:
        if isinstance(figure, str):
            lines += [f"![]({figure})", ""]
        else:
            path, caption = figure
            # Brackets would end the alt text early; the caption below keeps them.
            alt = caption.split(":")[0].replace("[", "(").replace("]", ")")
            lines += [f"![{alt}]({path})", "", f"*{caption}*", ""]
    return lines


def diagnosis_markdown(result: dict[str, Any], data: str,
                       figures: Sequence[str | tuple[str, str]], level: int = 1) -> str:
    """Report of one diagnosis: table of candidates, the verdict's physics and its command.

    Parameters
    ----------
    result
        ``Diagnosis.to_dict()``.
    data
        How the record is named (in the title and the command that adds the verdict).
    figures
        Paths relative to the report, or ``(path, caption)`` pairs.
    level
        Heading level of the title (2 when the page is a section of a larger report).
    """
    model = result["model"]
    base = result["baseline"]
    cv = result["cross_validation"]
    title = "#" * level
    section = "#" * (level + 1)
    lines = [f"{title} Diagnosis of {model['law']} on {data}", "",
             f"Baseline: cross-validated RMSE {_number(base['cv_rmse_Nm'])} N m (in-sample "
             f"{_number(base['fit_rmse_Nm'])} N m), {cv['n_folds']} contiguous blocks with a "
             f"{cv['gap_s']:.3g}-s gap, {cv['n_samples_used']} samples fitted.", "",
             *([f"Preprocessing: {result['preprocessing']['description']}.", ""]
               if "preprocessing" in result else []),
             f"Significance rule: the effect removes more than {cv['threshold']:.0%} of the "
             f"cross-validated mean-square error and improves at least {cv['folds_required']} of "
             f"{cv['n_folds']} folds; it must also be identifiable.", "",
             "| effect | CV RMSE [N m] | improvement | folds improved | significant | "
             "identifiable |", "|---|---|---|---|---|---|"]
    for c in result["candidates"]:
        lines.append(f"| {c['effect']} | {_number(c['cv_rmse_Nm'])} | "
                     f"{c['improvement']:+.1%} | {c['folds_improved']}/{c['n_folds']} | "
                     f"{'yes' if c['significant'] else 'no'} | "
                     f"{'yes' if c['identifiable'] else 'no'} |")
    lines += [""]
    verdict = result["verdict"]
    if verdict is None:
        budget = result.get("budget")
        if budget is None:
            tail = ("the model's remaining error is what eta and the noise explain, or an "
                    "effect the library lacks.")
        elif budget["excess"]:
            tail = (f"but {budget['sentence']}" + ("" if "discovery" in result else
                    " (run the same command with --discover)") + ".")
        else:
            tail = f"and {budget['sentence']}."
        lines += ["**Verdict: none.** No effect of the library is both significant and "
                  f"identifiable on these data; {tail}", ""]
    else:
        effect = get_effect(verdict)
        winner = next(c for c in result["candidates"] if c["effect"] == verdict)
        physics = physics_section(effect)
        lines += [f"**Verdict: {verdict}** - {effect.summary}.", "",
                  physics.strip(), "",
                  "Fitted: " + ", ".join(f"{k} = {_number(v)}"
                                        for k, v in winner["parameters"].items()) + ".", "",
                  "Add it:", "", "```bash", add_command(data, model["effects"], verdict), "```",
                  ""]
    lines += [f"{section} Every candidate", ""]
    lines += [f"- **{c['effect']}**: {c['explanation']}" for c in result["candidates"]]
    if result.get("not_scored"):
        lines += ["", "Not scored:", ""]
        lines += [f"- {k}: {v}" for k, v in result["not_scored"].items()]
    if figures:
        lines += ["", f"{section} Figures", ""] + figure_markdown(figures)
    return "\n".join(lines).rstrip("\n") + "\n"


def steps_markdown(auto: dict[str, Any], figure: str | None = None) -> str:
    """Table of an --auto run: each model version with its CV error and fold spread."""
    lines = ["| step | model | CV RMSE [N m] | fold min-max [N m] | in-sample [N m] | adds |",
             "|---|---|---|---|---|---|"]
    for index, step in enumerate(auto["steps"]):
        folds = step["fold_rmse_Nm"]
        lines.append(f"| {index} | {step['model']} | {_number(step['cv_rmse_Nm'])} | "
                     f"{_number(min(folds))}-{_number(max(folds))} | "
                     f"{_number(step['fit_rmse_Nm'])} | {step['adds'] or '-'} |")
    if figure:
        lines += ["", f"![error by model version]({figure})"]
    return "\n".join(lines) + "\n"
