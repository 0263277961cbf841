"""docs/discovery.md: the open-world loop on a shipped record whose missing effect no library
holds.

The record (``field_data/open_world_record.csv``, shipped as a package resource) was made by the
independent generator of drillid's tests with a torque modulated once per bit revolution; no
effect of the library depends on the bit's angle. The page runs what a user runs, in order:

1. ``drillid compare`` with the paper's printed parameters: where it fails, and the residual
   budget against the parameter file's noise model;
2. ``drillid diagnose --law paper --discover --write-effect``: the library's candidates (none
   explains it), where the unexplained residual lives, the form of the missing term, the
   effect module written and scored beside the library's candidates;
3. ``drillid calibrate --effect-file ... --effects discovered`` and ``drillid compare`` again:
   the error after adding it, and the budget after.

Every number on the page is computed by this module when ``drillid discovery-report`` runs.
"""

from __future__ import annotations

import logging
import time as timer
from pathlib import Path
from typing import Any

from drillid.resources import OPEN_WORLD_RECORD, resource_path
from drillid.serialize import write_text_atomic

logger = logging.getLogger(__name__)

__all__ = ["write_discovery_page"]

EFFECT_NAME = "discovered"


def _effect_table(result: dict[str, Any]) -> list[str]:
    lines = ["| model | CV RMSE [N m] | improvement | folds improved | significant | "
             "identifiable |", "|---|---|---|---|---|---|",
             f"| {result['model']['law']} (baseline) | {result['baseline']['cv_rmse_Nm']:.4g} | "
             "- | - | - | - |"]
    for c in result["candidates"]:
        lines.append(f"| + {c['effect']} | {c['cv_rmse_Nm']:.4g} | {c['improvement']:+.1%} | "
                     f"{c['folds_improved']}/{c['n_folds']} | "
                     f"{'yes' if c['significant'] else 'no'} | "
                     f"{'yes' if c['identifiable'] else 'no'} |")
    return lines


def _hidden_lines(card: Path, form: Any, fitted: dict[str, float]) -> list[str]:
    """'What was hidden': the data card's hidden modulation, and its amplitude against the
    discovered form's and the calibrated effect's."""
    import math
    import tomllib

    how_made = tomllib.loads(Path(card).read_text(encoding="utf-8"))["data"]["how_made"]
    truth = how_made["hidden_modulation"]["relative_amplitude"]
    found = dict(zip([term.key for term in form.terms], form.coefficients, strict=True))

    def amplitude(values: dict[str, float], prefix: str = "") -> float:
        return math.hypot(values.get(prefix + "order1_sin", 0.0),
                          values.get(prefix + "order1_cos", 0.0))

    discovered = amplitude(found)
    calibrated = amplitude(fitted, EFFECT_NAME + "_")
    return [
        f"The data card's `[data.how_made]`: {how_made['hidden_effect']} (the record starts "
        f"{how_made['warmup_s']:g} s into the simulation, so its own angle differs by a "
        "constant: a phase). In the discovered form's terms, a relative modulation "
        "`c_s sin(theta) + c_c cos(theta)` of amplitude `sqrt(c_s^2 + c_c^2)`:", "",
        "| | amplitude | against the truth |", "|---|---|---|",
        f"| hidden | {truth:.4g} | - |",
        f"| the discovery's form (regression of the diagnosis's residual) | {discovered:.4g} | "
        f"{discovered / truth - 1:+.1%} |",
        f"| calibrated with the written effect | {calibrated:.4g} | "
        f"{calibrated / truth - 1:+.1%} |", "",
        "The discovery's form is a regression of the residual of a law fitted without the "
        "term, on samples that include the turning points; the calibration refits the law and "
        "the term together, without them.",
    ]


def write_discovery_page(docs_dir: str | Path, quick: bool = False) -> Path:
    """Run the open-world loop on the shipped record and write ``discovery.md`` and its
    figures (into ``docs_dir/figures/discovery``); returns the page.

    ``quick``: the record's first 300 s and three folds (for tests; numbers indicative).
    """
    from drillid.data import load_measurements
    from drillid.diagnose.candidates import Diagnosis
    from drillid.diagnose.compare import compare_law
    from drillid.diagnose.discovery import NoiseModel, budget_of, discover_diagnosis, write_effect
    from drillid.identify.calibration import calibrate_file
    from drillid.model.effects import load_effect_file
    from drillid.model.law import BitRockLaw
    from drillid.model.params_io import ModelParameters
    from drillid.reports.discovery import discovery_figures, discovery_markdown

    started = timer.perf_counter()
    docs = Path(docs_dir)
    figures = docs / "figures" / "discovery"
    figures.mkdir(parents=True, exist_ok=True)
    card = resource_path(OPEN_WORLD_RECORD)
    window = (0.0, 300.0) if quick else None
    folds = 3 if quick else 5
    record = load_measurements(card, nan_policy="mask", min_cycles=0, time_window=window)
    paper = ModelParameters.paper()

    # 1. The printed model against the record.
    comparison = compare_law(record, paper.law, paper.values, n_folds=folds)
    model = comparison.predictions["torque_model_Nm"].to_numpy()
    prepared = comparison.prepared
    noise = NoiseModel.from_parameters(paper.psd, paper.metadata,
                                       prepared.torque - model, model, prepared.used,
                                       prepared.sample_rate_hz)
    before_budget = budget_of(prepared, comparison.predictions, paper.law, paper.values, noise)

    # 2. The diagnosis with the library, then the discovery.
    diagnosis = Diagnosis("paper", n_folds=folds).fit(record)
    library_verdict = diagnosis.verdict_
    found = discover_diagnosis(diagnosis, record)
    effect_file = docs / "examples" / "discovered_revolution.py"
    effect_file.parent.mkdir(parents=True, exist_ok=True)
    command = ("drillid diagnose field_data/open_world_record.toml --law paper --discover "
               f"--write-effect {effect_file.name} --json diagnosis.json")
    write_effect(found.form_, found.findings_, effect_file, name=EFFECT_NAME, command=command,
                 record="field_data/open_world_record.toml", force=True)
    found.written_effect_ = {"file": f"examples/{effect_file.name}", "name": EFFECT_NAME}
    load_effect_file(effect_file)
    candidate = diagnosis.add_candidate(EFFECT_NAME, record)
    result = diagnosis.to_dict()
    payload = found.to_dict()
    payload["written_effect"] = found.written_effect_
    section = discovery_markdown(payload, [(f"figures/discovery/{name}", caption) for name,
                                           caption in discovery_figures(found, figures)])

    # 3. Add it: calibrate with the effect, compare again.
    calibrated = calibrate_file(card, law="paper", effects=(EFFECT_NAME,), window=window,
                                min_cycles=0)
    law = BitRockLaw.named("paper", [EFFECT_NAME])
    after = compare_law(record, law, calibrated["parameters"].values, n_folds=folds)
    after_model = after.predictions["torque_model_Nm"].to_numpy()
    after_noise = NoiseModel.from_parameters(
        calibrated["parameters"].psd, calibrated["parameters"].metadata,
        after.prepared.torque - after_model, after_model, after.prepared.used,
        after.prepared.sample_rate_hz)
    after_budget = budget_of(after.prepared, after.predictions, law,
                             calibrated["parameters"].values, after_noise)
    seconds = timer.perf_counter() - started
    values = calibrated["parameters"].values
    fitted = {k: v for k, v in values.items() if k.startswith(EFFECT_NAME + "_")}
    before_metrics, after_metrics = comparison.metrics, after.metrics
    lines = [
        "# Open-world discovery: when the missing effect is not in the library", "",
        "Generated by `drillid discovery-report" + (" --quick" if quick else "") + f"` "
        f"({seconds:.0f} s). Record: `field_data/open_world_record.toml` "
        f"({len(record.frame)} samples at {record.sample_rate_hz:g} Hz"
        + (", its first 300 s" if quick else "") + "), made by the independent twin generator "
        "of drillid's tests (`tests/twins`, which shares no code with drillid) with an effect "
        "that no effect of drillid's library holds; the data card's `[data.how_made]` names "
        "it, and it is named again at the end of this page.", "",
        "The loop: compare the model with the record and see that it fails; ask the library; "
        "when the library has nothing, ask what the residual depends on, read the form of the "
        "missing term, add it as an effect and watch the error fall.", "",
        "## 1. The printed model against the record", "",
        "`drillid compare field_data/open_world_record.toml` (the paper's printed law and PSD):",
        "",
        f"- RMSE {before_metrics['rmse_Nm']:.4g} N m on {before_metrics['n_used']} judged "
        f"samples; refitted to the record, cross-validated RMSE "
        f"{before_metrics['cv_rmse_Nm']:.4g} N m ({folds} blocks).",
        f"- Residual budget: {before_budget.sentence()}.", "",
        "## 2. The library, then the discovery", "",
        "`" + command + "`:", "",
        f"The library's verdict: **{library_verdict or 'none'}** (every candidate below its "
        "significance rule, see the table).", "",
        section, "",
        "The written effect scored beside the library's candidates (same samples, same blocks, "
        "same rule):", "",
        *_effect_table(result), "",
        f"With the discovered effect the cross-validated RMSE falls from "
        f"{result['baseline']['cv_rmse_Nm']:.4g} to {candidate['cv_rmse_Nm']:.4g} N m "
        f"({candidate['improvement']:.1%} of the mean-square error removed); verdict: "
        f"**{result['verdict']}**. The module is "
        f"[examples/{effect_file.name}](examples/{effect_file.name}): read it, edit it, load it "
        "with `--effect-file`.", "",
        f"The diagnosis's baseline ({result['baseline']['cv_rmse_Nm']:.4g} N m) is above "
        f"the refitted comparison's ({before_metrics['cv_rmse_Nm']:.4g} N m) because it "
        "also judges the samples where the speed turns, which the calibration and `compare` "
        "leave out (their acceleration cannot be told from zero; docs/identification.md): "
        "effects live there too (stiction, a sensor lag), but so does switch error no term "
        "removes, which is why the improvement above is smaller than after calibrating.", "",
        "## 3. Add it", "",
        f"`drillid calibrate field_data/open_world_record.toml --effect-file "
        f"{effect_file.name} --effects {EFFECT_NAME} --out calibrated.toml`, then `drillid "
        f"compare field_data/open_world_record.toml --params calibrated.toml --effect-file "
        f"{effect_file.name}`:", "",
        "| model | RMSE [N m] | cross-validated RMSE [N m] | residual budget: unexplained |",
        "|---|---|---|---|",
        f"| {paper.law.label} (printed values) | {before_metrics['rmse_Nm']:.4g} | "
        f"{before_metrics['cv_rmse_Nm']:.4g} | {before_budget.unexplained_fraction:.0%} "
        f"({before_budget.interval[0]:.0%} to {before_budget.interval[1]:.0%}) |",
        f"| {law.label} (calibrated) | {after_metrics['rmse_Nm']:.4g} | "
        f"{after_metrics['cv_rmse_Nm']:.4g} | {after_budget.unexplained_fraction:.0%} "
        f"({after_budget.interval[0]:.0%} to {after_budget.interval[1]:.0%}) |", "",
        "Fitted: " + ", ".join(f"{k} = {v:.4g}" for k, v in fitted.items()) + ".", "",
        f"After adding it: {after_budget.sentence()}.", "",
        "## What was hidden", "",
        *_hidden_lines(card, found.form_, fitted), "",
    ]
    page = write_text_atomic(docs / "discovery.md", "\n".join(lines))
    logger.info("wrote %s", page)
    return page
