"""``drillid demo``: the main job of the quick start, on files shipped in the repository.

Two parts:

1. the deterministic response of the paper's field string with the paper's law (figures and a
   summary in ``REPORT/response``);
2. the model-discrepancy story on the shipped record ``field_data/synthetic_field_record.toml``:
   compare the record with the paper's law, say where the law fails, diagnose which effect is
   missing, add it and show the cross-validated error fall (figures and a JSON summary in
   ``REPORT/story``). Every number comes from :mod:`drillid.diagnose`; this module only orders the
   calls and prints.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from drillid.cli.common import (
    DEFAULT_PARAMS,
    DEFAULT_STRING,
    quick_option,
    report_option,
    reports_errors,
    speed_option,
    write_json,
)
from drillid.cli.compare import echo_law_errors, where_it_fails
from drillid.cli.simulate import format_summary, run_model, run_summary
from drillid.resources import FIELD_RECORD, resource_path

#: The shipped record the story is told on.
DEFAULT_RECORD = resource_path(FIELD_RECORD)
#: ``--quick``: the first 200 s of the record and 3 folds (enough stick-slip cycles for the
#: verdict, a fraction of the cost).
QUICK_WINDOW_S = (0.0, 200.0)
QUICK_FOLDS = 3
FULL_FOLDS = 5


#: The severity above which the paper calls stick-slip severe.
SEVERE_GAMMA = 0.5


def explain_response(summary: dict[str, Any]) -> list[str]:
    """What the printed gamma and regime mean, with the run's own numbers.

    Parameters
    ----------
    summary
        The run's :func:`~drillid.cli.simulate.run_summary`.

    Returns
    -------
    list of str
        One line defining gamma (its formula filled in) and one saying what the regime is.
    """
    low, high = summary["speed_min_rad_s"], summary["speed_max_rad_s"]
    omega, gamma = summary["omega_rad_s"], summary["gamma_ss"]
    start, end = summary["steady_window_s"]
    regime = summary["regime"]
    if regime == 0:
        meaning = "no oscillation (gamma below 1 %): the bit turns steadily"
    elif regime is None:
        meaning = ("aperiodic: no k of 1 to 6 makes every stick-slip cycle match the one k "
                   "cycles later")
    elif regime == 1:
        meaning = (f"periodic: every cycle of the oscillation (period {summary['period_s']:.2f} s)"
                   " is the same")
    else:
        meaning = (f"periodic over {regime} cycles: the oscillation repeats every {regime} "
                   "cycles, not every one")
    return [
        f"gamma, the stick-slip severity: (w_max - w_min) / (2 Omega) of the bit speed w in "
        f"the steady-state window ({start:g}-{end:g} s) = ({high:.2f} - {low:.2f}) / "
        f"(2 x {omega:g}) = {gamma:.3f}; 0 is a steady rotation, above {SEVERE_GAMMA:g} the "
        "paper calls it severe",
        f"regime {regime}: {meaning}",
    ]


def confirm_hidden(card: dict[str, Any] | None, verdict: str | None) -> tuple[str, Any]:
    """After the blind diagnosis: what the record's data card says was hidden, against it.

    Parameters
    ----------
    card
        ``metadata["card"]`` of the loaded record (:meth:`~drillid.data.columns.DataCard.
        metadata`), or None for a record without a data card.
    verdict
        The diagnosis' verdict (an effect name or None).

    Returns
    -------
    tuple
        (the sentence to print, the hidden effect the card names or None).
    """
    hidden = None if card is None else card.get("hidden_effect")
    if hidden is None:
        return ("what was hidden: the record's data card does not say (a measured record, or "
                "no card), so there is nothing to check the verdict against", None)
    where = f"{Path(card['card']).name} [data.how_made] hidden_effect = {hidden!r}"
    if hidden == "none":
        outcome = ("nothing was hidden, and the diagnosis found nothing" if verdict is None
                   else f"nothing was hidden, but the diagnosis named {verdict}")
    elif verdict == hidden:
        outcome = f"the diagnosis found the hidden effect, {hidden}"
    else:
        outcome = (f"the diagnosis did not find it (verdict: "
                   f"{verdict if verdict is not None else 'none'})")
    return f"what was hidden (read after the diagnosis): {where}: {outcome}", hidden


def _version_row(label: str, metrics: dict[str, Any]) -> dict[str, Any]:
    """One row of the error-by-version figure from a :func:`compare_law` metrics dict."""
    folds = metrics["cv_fold_rmse_Nm"]
    return {"model": label, "cv_rmse_Nm": metrics["cv_rmse_Nm"],
            "fold_min_Nm": min(folds), "fold_max_Nm": max(folds),
            "fit_rmse_Nm": metrics["refit_rmse_Nm"]}


def _compare_and_map(record: Any, law: Any, values: dict[str, float], psd: Any, n_folds: int,
                     figure: Path, echo_errors: Callable[[dict[str, Any]], None]
                     ) -> tuple[Any, list[str], Path]:
    """Compare a model with the record, print its errors and where it fails, draw its map.

    ``echo_errors`` prints the comparison's metrics (before the "where it fails" lines).

    Returns
    -------
    tuple
        (the :class:`~drillid.diagnose.compare.LawComparison`, the "where it fails" sentences,
        the residual-map figure).
    """
    from drillid.diagnose.compare import compare_law
    from drillid.plots.diagnose import residual_map_figure

    comparison = compare_law(record, law, values, n_folds=n_folds)
    echo_errors(comparison.metrics)
    maps, sentences = where_it_fails(comparison, psd, law.label)
    path = residual_map_figure(maps, figure, title=f"{law.label}: residual (measured - model)")
    return comparison, sentences, path


def _string_level(record: Any, paper: Any, law: Any, fitted: dict[str, float]
                  ) -> dict[str, Any] | None:
    """The string driven by the record's top speed with the paper's law (printed values) and
    with the refitted law that has the verdict: cycle statistics measured vs each model
    (printed; one simulation of the record's length per model). None, said so, when the record
    has no top speed."""
    from drillid.cli.compare import dynamic_payload, echo_dynamic_level
    from drillid.diagnose.compare import dynamic_comparison
    from drillid.model.string import StringDescription

    click.echo("\nstring level: cycle statistics before and after, measured vs model")
    if "top_speed_rad_s" not in record.frame.columns:
        click.echo("  the record has no top speed (top_speed_rad_s): no string-level comparison")
        return None
    string = StringDescription.from_toml(DEFAULT_STRING)
    before = dynamic_comparison(record, paper.law, paper.values, string)
    after = dynamic_comparison(record, law, fitted, string)
    echo_dynamic_level([("before", f"{paper.law.label} (printed values)", before),
                        ("after", f"{law.label} (refitted)", after)])
    return {"measured": before["measured"],
            "before": dynamic_payload(paper.law.label, before),
            "after": dynamic_payload(law.label, after)}


def discrepancy_story(record_path: Path, out_dir: Path, n_folds: int,
                      window: tuple[float, float] | None) -> dict[str, Any]:
    """Compare, locate, diagnose, add: the story of ``docs/notebooks/discrepancy_story.py``.

    Parameters
    ----------
    record_path
        A data card or record readable by :func:`drillid.data.load_measurements`.
    out_dir
        Folder for the story's figures.
    n_folds
        Contiguous blocks of every cross-validation.
    window
        Time window of the record [s]; None for all of it.

    Returns
    -------
    dict
        The JSON summary (also the source of everything printed).
    """
    import pandas as pd

    from drillid.data import load_measurements
    from drillid.diagnose.candidates import Diagnosis
    from drillid.diagnose.compare import compare_law
    from drillid.model.params_io import ModelParameters
    from drillid.plots.diagnose import before_after, error_by_version

    started = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    record = load_measurements(record_path, min_cycles=0, time_window=window)
    paper = ModelParameters.paper()
    frame = record.frame
    span = (float(frame["time_s"].iloc[0]), float(frame["time_s"].iloc[-1]))
    click.echo(f"\n== the discrepancy story on {record_path.name} ==")
    click.echo(f"{len(frame)} samples at {record.sample_rate_hz:g} Hz, "
               f"{span[0]:g}-{span[1]:g} s; {n_folds} cross-validation blocks")

    click.echo("\n-- 1. compare: the paper's law (printed values) against the record --")
    before, where, figure = _compare_and_map(
        record, paper.law, paper.values, paper.psd, n_folds, out_dir / "residual_maps_paper.png",
        lambda metrics: echo_law_errors(paper.law.label, metrics))
    m = before.metrics
    figures = [figure]

    click.echo("\n-- 2. diagnose: which effect is missing? --")
    diagnosis = Diagnosis(paper.law, values=paper.values, n_folds=n_folds,
                          progress=True).fit(record)
    diagnosis_report = diagnosis.to_dict()
    for c in diagnosis.candidates_:
        click.echo(f"  model {paper.law.label} + {c['effect']:18s} improvement of the "
                   f"cross-validated error {c['improvement']:+7.1%}  "
                   f"{c['folds_improved']}/{c['n_folds']} folds  significant="
                   f"{c['significant']!s:5s}  identifiable={c['identifiable']}")
    verdict = diagnosis.verdict_
    # Read only now, after the diagnosis, which never sees it.
    reveal, hidden = confirm_hidden(record.metadata.get("card"), verdict)
    summary: dict[str, Any] = {
        "record": str(record_path), "window_s": list(span), "n_folds": n_folds,
        "compare": {"law": paper.law.label, "metrics": before.metrics,
                    "where_it_fails": where},
        "diagnosis": diagnosis_report, "verdict": verdict,
        "hidden_effect": {"card_says": hidden,
                          "found": None if hidden is None else verdict == hidden
                          or (hidden == "none" and verdict is None)},
    }
    if verdict is None:
        click.echo("verdict: none (no effect is both significant and identifiable)")
        click.echo(reveal)
        summary["figures"] = [str(p) for p in figures]
        summary["wall_s"] = time.perf_counter() - started
        return summary
    winner = next(c for c in diagnosis.candidates_ if c["effect"] == verdict)
    click.echo(f"verdict: {verdict}: removes {winner['improvement']:.1%} of the cross-validated"
               f" mean-square error, improves {winner['folds_improved']} of "
               f"{winner['n_folds']} folds")
    click.echo(f"  {winner['explanation']}")
    click.echo(reveal)

    click.echo(f"\n-- 3. add {verdict} and watch the error fall --")
    law = paper.law.with_effects(verdict)
    fitted = diagnosis.scores_[verdict].full.values

    def echo_fall(a: dict[str, Any]) -> None:
        click.echo(f"cross-validated RMSE: model {paper.law.label} refitted "
                   f"{m['cv_rmse_Nm']:.0f} N m -> model {law.label} {a['cv_rmse_Nm']:.0f} N m "
                   f"({1 - a['cv_rmse_Nm'] / m['cv_rmse_Nm']:.1%} lower)")
        click.echo(f"in-sample RMSE: model {paper.law.label} refitted {m['refit_rmse_Nm']:.0f} "
                   f"N m -> model {law.label} {a['rmse_Nm']:.0f} N m")

    after, remaining, figure = _compare_and_map(record, law, fitted, paper.psd, n_folds,
                                                out_dir / f"residual_maps_{verdict}.png",
                                                echo_fall)
    # The "before" curve of the figure is the paper's structure refitted to the record, so the
    # picture shows what the effect adds, not what recalibration alone would give.
    refitted = compare_law(record, paper.law, before.metrics["refit_values"],
                           cross_validation=False)
    a = after.metrics
    table = pd.DataFrame([_version_row(paper.law.label, m), _version_row(law.label, a)])
    figures += [
        before_after(refitted.predictions, after.predictions, out_dir / "before_after.png",
                     (f"{paper.law.label} (refitted)", law.label)),
        error_by_version(table, out_dir / "error_by_version.png",
                         title=f"adding {verdict}: cross-validated error ({n_folds} blocks)"),
        figure,
    ]
    summary["after"] = {"law": law.label, "metrics": a, "where_it_fails": remaining}
    summary["string_level"] = _string_level(record, paper, law, fitted)
    summary["error"] = {
        "cv_rmse_before_Nm": m["cv_rmse_Nm"], "cv_rmse_after_Nm": a["cv_rmse_Nm"],
        "fit_rmse_before_Nm": m["refit_rmse_Nm"], "fit_rmse_after_Nm": a["rmse_Nm"],
        "printed_values_rmse_Nm": m["rmse_Nm"],
    }
    summary["figures"] = [str(p) for p in figures]
    summary["wall_s"] = time.perf_counter() - started
    return summary


@click.command()
@report_option("Folder for the figures and summaries.", default=Path("demo_output"),
               aliases=("--out-dir",))
@speed_option(help="Top-drive speed [rad/s] (the field record's 12.6 rad/s).")
@click.option("--duration", type=float, default=2000.0, show_default=True,
              help="Simulated time [s].")
@click.option("--record", "record_path", type=click.Path(dir_okay=False, path_type=Path),
              default=DEFAULT_RECORD,
              show_default="shipped field_data/synthetic_field_record.toml",
              help="Record the discrepancy story is told on.")
@quick_option(f"Story on the first {QUICK_WINDOW_S[1]:g} s of the record with "
             f"{QUICK_FOLDS} folds instead of all of it with {FULL_FOLDS}.")
@reports_errors
def demo(report_dir: Path, omega: float, duration: float, record_path: Path,
         quick: bool) -> None:
    """Simulate the paper's string, then compare, diagnose and fix the law on a shipped record."""
    from drillid.plots.response import response_figures

    report_dir.mkdir(parents=True, exist_ok=True)
    click.echo(f"== deterministic response of the paper's field string at {omega:g} rad/s ==")
    string, result, metrics = run_model(DEFAULT_STRING, DEFAULT_PARAMS, omega, duration,
                                        "exponential", None)
    summary = run_summary(string, result, metrics, DEFAULT_PARAMS)
    written = response_figures(result, metrics, report_dir / "response",
                               title=f"paper's law, field string, top speed {omega:g} rad/s")
    write_json(report_dir / "response_summary.json", summary)
    click.echo(format_summary(summary))
    for line in explain_response(summary):
        click.echo(line)
    click.echo(f"figures: {', '.join(str(p) for p in written)}")
    click.echo(f"summary: {report_dir / 'response_summary.json'}")

    story = discrepancy_story(record_path, report_dir / "story",
                              QUICK_FOLDS if quick else FULL_FOLDS,
                              QUICK_WINDOW_S if quick else None)
    write_json(report_dir / "story_summary.json", story)
    click.echo(f"figures: {', '.join(story['figures'])}")
    click.echo(f"summary: {report_dir / 'story_summary.json'}")
