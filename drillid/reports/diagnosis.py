"""The ``drillid diagnose --report`` folder: diagnosis.md and its figures.

:func:`write_diagnosis_report` turns a fitted :class:`~drillid.diagnose.candidates.Diagnosis`
into three figures and a Markdown page (:func:`drillid.diagnose.report.diagnosis_markdown`):

``candidates.png``
    Cross-validated RMSE of the baseline and of every scored candidate, each fold's test RMSE,
    the significant and identifiable candidates highlighted, the verdict named and the
    significance rule in the title (:func:`drillid.plots.diagnose.candidates_figure`).
``torque_speed.png``
    Measured torque on bit against bit speed at the fitted samples, coloured by the sign of the
    acceleration (forward and backward branch of the loop), with the baseline and, when there is
    a verdict, the model with the verdict at the same samples.
``residual_time.png``
    Measured minus model against time for the same models, a binned mean so trends show, and
    the cross-validation test blocks shaded with each block's test RMSE.
``dynamic_<effect>.png``
    For each dynamic-level candidate scored (``--string``): the slow bit speed, measured and
    simulated with and without the effect, over the blocks it was scored on.

Every model drawn is the fit on the whole record that the diagnosis scored
(``Diagnosis.scores_[name].full``), evaluated by its own ``WeightedLawProblem`` at the fitted
(usable, thinned) samples, which all models of one diagnosis share.

:func:`write_auto_report` does the same for an :class:`~drillid.diagnose.auto.AutoDiagnosis`:
the table of model versions and ``error_by_version.png``, then the figures of the final step.
"""

from __future__ import annotations

import logging
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from drillid.diagnose.auto import AutoDiagnosis
from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.report import diagnosis_markdown, steps_markdown
from drillid.errors import ConfigError, FitError
from drillid.plots.diagnose import (
    candidates_figure,
    error_by_version,
    residual_time_figure,
    slow_speed_figure,
    torque_speed_figure,
)

logger = logging.getLogger(__name__)

__all__ = ["FIGURE_FILES", "diagnosis_figures", "model_torques", "write_auto_report",
           "write_diagnosis_report"]

#: File names of the figures of one diagnosis, by figure.
FIGURE_FILES = {
    "candidates": "candidates.png",
    "torque_speed": "torque_speed.png",
    "residual_time": "residual_time.png",
}
#: File name of the --auto figure and of the Markdown page.
AUTO_FIGURE = "error_by_version.png"
PAGE = "diagnosis.md"


def _report_folder(report_dir: str | PathLike[str]) -> Path:
    try:
        folder = Path(report_dir)
    except TypeError as error:
        raise ConfigError(f"report_dir must be a folder path, got {report_dir!r}") from error
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"the report folder {folder} exists and is a file, not a folder; give "
                          "--report a folder path (it is created when missing)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"cannot create the report folder {folder} ({error}); give --report a "
                          "writable folder") from error
    return folder


def _check_diagnosis(diagnosis: object) -> Diagnosis:
    if not isinstance(diagnosis, Diagnosis):
        raise ConfigError(f"expected a fitted drillid.diagnose.candidates.Diagnosis, got "
                          f"{type(diagnosis).__name__}")
    if not hasattr(diagnosis, "candidates_"):
        raise ConfigError("this Diagnosis is not fitted yet; call fit(data) before writing its "
                          "report")
    return diagnosis


def model_torques(diagnosis: Diagnosis) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Full-record model torque at the fitted samples and fold test RMSE, by model label."""
    baseline = diagnosis.problems_["baseline"]
    # A dynamic-level verdict leaves the law unchanged: only law-level models are drawn here.
    names = ["baseline"] + ([diagnosis.verdict_] if diagnosis.verdict_ in diagnosis.problems_
                            else [])
    torques: dict[str, np.ndarray] = {}
    folds: dict[str, np.ndarray] = {}
    for name in names:
        problem = diagnosis.problems_[name]
        if not np.array_equal(problem.positions, baseline.positions):
            # Every model of a diagnosis is fitted on the same prepared samples; a mismatch
            # would draw two models at different points.
            raise FitError(f"the fit with {name} used other samples than the baseline's; the "
                           "diagnosis is inconsistent, refit it")
        label = (f"baseline {diagnosis.law_.label}" if name == "baseline"
                 else diagnosis.law_.with_effects(name).label)
        score = diagnosis.scores_[name]
        torques[label] = problem.predict(score.full.z)
        folds[label] = np.asarray(score.fold_rmse_Nm)
    return torques, folds


def diagnosis_figures(diagnosis: Diagnosis, report_dir: str | PathLike[str],
                      payload: dict | None = None, prefix: str = "") -> list[tuple[str, str]]:
    """Write the figures of one fitted diagnosis; returns ``(file name, caption)`` pairs.

    Parameters
    ----------
    diagnosis
        A fitted :class:`Diagnosis`.
    report_dir
        Folder of the figures (created when missing).
    payload
        ``diagnosis.to_dict()`` when the caller already has it.
    prefix
        Put before every file name (the steps of an --auto report share one folder).
    """
    diagnosis = _check_diagnosis(diagnosis)
    folder = _report_folder(report_dir)
    payload = payload if payload is not None else diagnosis.to_dict()
    cv = payload["cross_validation"]
    verdict = diagnosis.verdict_
    baseline = diagnosis.problems_["baseline"]
    prepared = baseline.prepared
    positions = baseline.positions
    time = prepared.time[positions]
    measured = baseline.measured
    torques, fold_rmse = model_torques(diagnosis)
    labels = " and ".join(torques)
    rule = (f"significant = removes more than {cv['threshold']:.0%} of the cross-validated "
            f"mean-square error and improves at least {cv['folds_required']} of {cv['n_folds']} "
            f"folds by more than {cv['threshold']:.0%}; the verdict must also be identifiable")
    figures: list[tuple[str, str]] = []

    path = candidates_figure(payload, folder / (prefix + FIGURE_FILES["candidates"]))
    figures.append((path.name, (
        "Candidates: cross-validated RMSE of the baseline and of every scored candidate (large "
        "marker) with each fold's test RMSE (dots, min-max bar); dashed: the baseline, dotted: "
        f"the pooled threshold; {rule}. Verdict: {verdict or 'none'}.")))

    path = torque_speed_figure(prepared.speed[positions], prepared.acceleration[positions],
                               measured, torques,
                               folder / (prefix + FIGURE_FILES["torque_speed"]),
                               title=f"torque-speed plane, {positions.size} fitted samples")
    figures.append((path.name, (
        f"Torque-speed plane: measured torque on bit against bit speed at the {positions.size} "
        "fitted samples (light; red: accelerating, the forward branch of the loop; blue: "
        f"decelerating, the backward branch) and {labels} at the same samples (dark), each "
        "fitted to the whole record.")))

    residuals = {label: measured - torque for label, torque in torques.items()}
    path = residual_time_figure(time, residuals,
                                folder / (prefix + FIGURE_FILES["residual_time"]),
                                blocks=[(f.start_s, f.end_s) for f in diagnosis.folds_],
                                fold_rmse={k: v.tolist() for k, v in fold_rmse.items()})
    figures.append((path.name, (
        f"Residual against time: measured minus model for {labels} (fits on the whole record) "
        "at the fitted samples, with its mean over equal time bins (a trend the model lacks "
        f"shows as a drift of the mean); shaded: the {len(diagnosis.folds_)} cross-validation "
        "test blocks, each with its test RMSE. The axes end at 1.3 times the 99.5th percentile "
        "of |residual|, so a few points may be off them.")))
    for name, series in diagnosis.dynamic_series_.items():
        path = slow_speed_figure(series, folder / f"{prefix}dynamic_{name}.png",
                                 blocks=[(f.start_s, f.end_s) for f in diagnosis.folds_],
                                 effect=name, title=f"{name}: slow bit speed, measured and "
                                 "simulated with the calibrated law")
        figures.append((path.name, (
            f"Dynamic level, {name}: the bit speed averaged over three stick-slip periods, "
            "measured and simulated over the record with the calibrated law, with the model's "
            f"drive and with {name}; shaded: the blocks the score compares (the law-level "
            "cross-validation blocks).")))
    logger.info("wrote %d diagnosis figures to %s", len(figures), folder)
    return figures


def _discovery_section(discovery: Any, folder: Path) -> str:
    """The open-world discovery's section and figures, or "" without one."""
    if discovery is None:
        return ""
    from drillid.reports.discovery import discovery_figures, discovery_markdown

    payload = discovery.to_dict()
    written = getattr(discovery, "written_effect_", None)
    if written:
        payload["written_effect"] = written
    return discovery_markdown(payload, discovery_figures(discovery, folder))


def write_diagnosis_report(diagnosis: Diagnosis, data_label: str,
                           report_dir: str | PathLike[str], discovery: Any | None = None
                           ) -> Path:
    """Write the figures and ``diagnosis.md`` of a fitted diagnosis; returns the page's path.

    Parameters
    ----------
    diagnosis
        A fitted :class:`Diagnosis`.
    data_label
        How the record is named on the page (and in the command that adds the verdict).
    report_dir
        Folder of the report (created when missing; an existing file there is an error).
    discovery
        A fitted :class:`~drillid.diagnose.discovery.Discovery` of the same record: its
        section and figures are added (:mod:`drillid.reports.discovery`).
    """
    diagnosis = _check_diagnosis(diagnosis)
    folder = _report_folder(report_dir)
    payload = diagnosis.to_dict()
    figures = diagnosis_figures(diagnosis, folder, payload)
    page = folder / PAGE
    text = diagnosis_markdown(payload, str(data_label), figures)
    section = _discovery_section(discovery, folder)
    page.write_text(text + ("\n" + section if section else ""))
    logger.info("wrote %s", page)
    return page


def write_auto_report(auto: AutoDiagnosis, data_label: str,
                      report_dir: str | PathLike[str], discovery: Any | None = None) -> Path:
    """Write ``diagnosis.md`` of an --auto run: steps, error by version, then every step's
    diagnosis with its figures (each step's files prefixed ``step<k>_``).

    Parameters
    ----------
    auto
        A fitted :class:`AutoDiagnosis`.
    data_label
        How the record is named on the page.
    report_dir
        Folder of the report (created when missing; an existing file there is an error).
    discovery
        A fitted :class:`~drillid.diagnose.discovery.Discovery` of the final model: its section
        is added at the end.

    Returns
    -------
    Path
        The page.
    """
    if not isinstance(auto, AutoDiagnosis):
        raise ConfigError(f"expected a fitted drillid.diagnose.auto.AutoDiagnosis, got "
                          f"{type(auto).__name__}")
    if not hasattr(auto, "steps_"):
        raise ConfigError("this AutoDiagnosis is not fitted yet; call fit(data) before writing "
                          "its report")
    folder = _report_folder(report_dir)
    payload = auto.to_dict()
    figure = error_by_version(auto.table(), folder / AUTO_FIGURE,
                              title="cross-validated error by model version")
    start = payload["steps"][0]["model"]
    lines = [f"# Automatic diagnosis of {start} on {data_label}", "",
             "Each step scores every applicable effect by blocked cross-validation and adds the "
             "best one that is significant and identifiable, until none is left "
             f"(added: {', '.join(payload['added']) or 'nothing'}; final model "
             f"{payload['final_model']}).", "",
             steps_markdown(payload, figure.name),
             "*Error by model version: cross-validated RMSE of each version with the spread "
             "over folds (min-max bars) and the in-sample RMSE; every version uses the same "
             "blocks and gap, so the errors are comparable.*", ""]
    for index, step in enumerate(auto.diagnoses_):
        step_payload = step.to_dict()
        figures = diagnosis_figures(step, folder, step_payload, prefix=f"step{index}_")
        # Each step's page is a section of this one (its title is level 2).
        lines += [f"## Step {index}", "",
                  diagnosis_markdown(step_payload, str(data_label), figures, level=2)]
    section = _discovery_section(discovery, folder)
    if section:
        lines += [section]
    page = folder / PAGE
    page.write_text("\n".join(lines).rstrip("\n") + "\n")
    logger.info("wrote %s", page)
    return page
