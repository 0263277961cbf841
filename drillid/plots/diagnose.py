"""Figures of the diagnosis: residual maps, before/after, error by model version, candidates.

The figures of ``drillid diagnose --report`` (:mod:`drillid.reports.diagnosis`) take plain
arrays and the JSON document of a diagnosis, so this module needs nothing from
:mod:`drillid.diagnose` (which must not import plots):

* :func:`candidates_figure`: cross-validated RMSE of the baseline and of every candidate, each
  fold's RMSE as a dot, the significant and identifiable candidates highlighted, the verdict
  named and the significance rule in the title;
* :func:`torque_speed_figure`: measured torque on bit against bit speed, coloured by the sign of
  the acceleration (the forward and backward branches of the loop), and each model at the same
  samples;
* :func:`residual_time_figure`: residual against time for each model with a binned mean (trends
  show) and the cross-validation blocks shaded.
"""

from __future__ import annotations

import logging
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from drillid.errors import ConfigError, DataError  # noqa: E402
from drillid.plots import save_figure  # noqa: E402

logger = logging.getLogger(__name__)

__all__ = [
    "before_after",
    "candidates_figure",
    "error_by_version",
    "residual_map_figure",
    "residual_time_figure",
    "torque_speed_figure",
]

#: Colours of the loop branches (the same as the residual maps' speed panel).
BRANCH_COLOURS = {"accelerating": "tab:red", "decelerating": "tab:blue"}
#: Lighter versions for the measured points, so the model's points stay visible on top.
MEASURED_COLOURS = {"accelerating": "#f4a6a6", "decelerating": "#a6c8f0"}


def residual_map_figure(maps: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Four panels: residual by speed and branch, by time, by WOB (or phase), residual PSD."""
    figure, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    table = maps["speed_branch"]
    for branch, colour in (("accelerating", "tab:red"), ("decelerating", "tab:blue")):
        part = table[table["branch"] == branch] if len(table) else table
        if len(part):
            centre = 0.5 * (part["speed_low"] + part["speed_high"])
            ax.errorbar(centre, 100 * part["relative"],
                        yerr=100 * part["relative"].abs() / part["z"].abs().clip(lower=1e-9),
                        fmt="o-", color=colour, label=branch, capsize=2)
    ax.axhline(0, color="k", lw=0.8)
    ax.set(xlabel="bit speed [rad/s]", ylabel="mean residual / model [%]",
           title="by speed and loop branch")
    ax.legend()
    ax = axes[0, 1]
    time_map = maps["time"]
    if len(time_map):
        centres = [interval.mid for interval in time_map["time_bin"]]
        ax.plot(centres, 100 * time_map["relative"], "o-")
    ax.axhline(0, color="k", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="mean residual / model [%]", title="by time")
    ax = axes[1, 0]
    wob = maps.get("wob")
    if wob is not None and len(wob):
        centres = [interval.mid / 1e3 for interval in wob["wob_bin"]]
        ax.plot(centres, 100 * wob["relative"], "o-")
        ax.set(xlabel="weight on bit [kN]", ylabel="mean residual / model [%]",
               title="by weight on bit")
    else:
        phase = maps["phase"]
        ax.bar(phase["phase"], phase["rms_residual_Nm"])
        ax.set(ylabel="RMS residual [N m]", title="by phase (stick is not set by the law)")
    ax.axhline(0, color="k", lw=0.8)
    ax = axes[1, 1]
    psd = maps["psd"]
    f = psd["frequency_hz"]
    keep = f > 0
    ax.loglog(f[keep], psd["residual_psd"][keep], label="relative residual")
    if psd.get("model_psd") is not None:
        ax.loglog(f[keep], np.asarray(psd["model_psd"])[keep], "k--", label="model eta PSD")
    ax.set(xlabel="frequency [Hz]", ylabel="PSD [1/Hz]", title="residual spectrum")
    ax.legend()
    if title:
        figure.suptitle(title)
    return save_figure(figure, path, dpi=110)


def before_after(before: pd.DataFrame, after: pd.DataFrame, path: str | Path,
                 labels: tuple[str, str] = ("before", "after"), window_s: float = 40.0) -> Path:
    """Torque versus speed and versus time, measured and two models, on a window of the record."""
    figure, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    used = before["used"].to_numpy(dtype=bool)
    axes[0].plot(before["bit_speed_rad_s"][used], before["torque_on_bit_Nm"][used], ".",
                 ms=1, color="0.6", label="measured")
    axes[0].plot(before["bit_speed_rad_s"][used], before["torque_model_Nm"][used], ".", ms=1,
                 color="tab:blue", label=labels[0])
    axes[0].plot(after["bit_speed_rad_s"][used], after["torque_model_Nm"][used], ".", ms=1,
                 color="tab:red", label=labels[1])
    axes[0].set(xlabel="bit speed [rad/s]", ylabel="torque on bit [N m]")
    axes[0].legend(markerscale=8)
    t = before["time_s"].to_numpy()
    window = t <= t[0] + window_s
    axes[1].plot(t[window], before["torque_on_bit_Nm"][window], color="0.5", label="measured")
    axes[1].plot(t[window], np.where(used, before["torque_model_Nm"], np.nan)[window],
                 color="tab:blue", label=labels[0])
    axes[1].plot(t[window], np.where(used, after["torque_model_Nm"], np.nan)[window],
                 color="tab:red", label=labels[1])
    axes[1].set(xlabel="time [s]", ylabel="torque on bit [N m]")
    axes[1].legend()
    return save_figure(figure, path, dpi=110)


def error_by_version(table: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Cross-validated RMSE per model version, with the spread over folds (min-max bars)."""
    figure, ax = plt.subplots(figsize=(max(5, 1.8 * len(table)), 4))
    x = np.arange(len(table))
    cv = table["cv_rmse_Nm"].to_numpy()
    low = cv - table["fold_min_Nm"].to_numpy()
    high = table["fold_max_Nm"].to_numpy() - cv
    ax.errorbar(x, cv, yerr=[low, high], fmt="o-", capsize=4, label="CV RMSE (fold min-max)")
    ax.plot(x, table["fit_rmse_Nm"], "s--", color="0.5", label="in-sample RMSE")
    ax.set_xticks(x, [m.replace("base+", "") for m in table["model"]], rotation=15)
    ax.set(ylabel="torque RMSE [N m]", title=title or "error by model version")
    ax.legend()
    return save_figure(figure, path, dpi=110)


# ------------------------------------------------------------------ diagnose --report figures
#: Look of each candidate status in :func:`candidates_figure`: (colour, marker, legend text).
STATUS_STYLE = {
    "baseline": ("black", "s", "baseline (starting model)"),
    "verdict": ("tab:green", "*", "verdict"),
    "winner": ("tab:green", "o", "significant and identifiable"),
    "unidentifiable": ("tab:orange", "o", "significant, not identifiable"),
    "rejected": ("0.55", "o", "not significant"),
}


def _status(candidate: Mapping[str, Any], verdict: str | None) -> str:
    if candidate["effect"] == verdict:
        return "verdict"
    if candidate.get("significant") and candidate.get("identifiable"):
        return "winner"
    if candidate.get("significant"):
        return "unidentifiable"
    return "rejected"


def candidates_figure(result: Mapping[str, Any], path: str | Path, title: str = "") -> Path:
    """Cross-validated RMSE of the baseline and of every scored candidate, with each fold's.

    Parameters
    ----------
    result
        The JSON document of a diagnosis (``Diagnosis.to_dict()``): ``baseline``,
        ``candidates`` (with ``fold_rmse_Nm``, ``improvement``, ``folds_improved``,
        ``significant``, ``identifiable``), ``verdict`` and ``cross_validation``.
    path
        PNG file to write.
    title
        First line of the title (default: the starting model and the verdict).

    Notes
    -----
    Large markers are the pooled cross-validated RMSE, small dots the test RMSE of each fold
    (one colour per fold, the same block in every column) joined by a min-max bar. The dashed
    line is the baseline's CV RMSE, the dotted one the pooled threshold of the significance
    rule (``sqrt(1 - threshold)`` times the baseline: removing the threshold's fraction of the
    mean-square error). A candidate whose fit failed is marked "fit failed" and has no points.
    """
    baseline = result["baseline"]
    cv = result["cross_validation"]
    verdict = result.get("verdict")
    threshold = float(cv["threshold"])
    n_folds = int(cv["n_folds"])
    columns: list[tuple[str, str, float, list[float], str]] = [
        ("baseline", "baseline", float(baseline["cv_rmse_Nm"]),
         list(baseline["fold_rmse_Nm"]), "baseline")]
    for candidate in result["candidates"]:
        folds_text = f"{candidate.get('folds_improved', 0)}/{candidate.get('n_folds', n_folds)}"
        rmse = float(candidate.get("cv_rmse_Nm", np.nan))
        if not np.isfinite(rmse) or "fold_rmse_Nm" not in candidate:
            columns.append((candidate["effect"], f"{candidate['effect']}\nfit failed", np.nan,
                            [], "rejected"))
            continue
        if candidate.get("level") == "dynamic":
            # Scored on the simulated slow bit speed, not on torque: the law (and its torque
            # error, drawn here) is the baseline's.
            label = (f"{candidate['effect']} (dynamic)\n{candidate['improvement']:+.1%} of the "
                     f"slow-speed MSE\n{folds_text} blocks improved")
        else:
            label = (f"{candidate['effect']}\n{candidate['improvement']:+.1%} MSE removed\n"
                     f"{folds_text} folds improved")
        columns.append((candidate["effect"], label, rmse, list(candidate["fold_rmse_Nm"]),
                        _status(candidate, verdict)))
    figure, ax = plt.subplots(figsize=(max(7.5, 1.7 * len(columns) + 4.0), 5.0))
    fold_colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, max(n_folds, 1)))
    # Each fold's dot sits at the same small offset in every column, so a block is followed
    # from the baseline to each candidate by its colour and position.
    offsets = np.linspace(-0.18, 0.18, n_folds) if n_folds > 1 else np.zeros(1)
    base_rmse = float(baseline["cv_rmse_Nm"])
    ax.axhline(base_rmse, color="black", ls="--", lw=0.8, label="baseline CV RMSE")
    ax.axhline(base_rmse * np.sqrt(1.0 - threshold), color="black", ls=":", lw=0.9,
               label=f"threshold: {threshold:.0%} of the CV MSE removed")
    seen: set[str] = set()
    for x, (_, _, rmse, folds, status) in enumerate(columns):
        colour, marker, text = STATUS_STYLE[status]
        if not np.isfinite(rmse):
            ax.plot(x, base_rmse, "x", color="0.4", ms=9)
            continue
        if folds:
            ax.vlines(x, min(folds), max(folds), color=colour, lw=1.2, alpha=0.6)
            for k, value in enumerate(folds):
                ax.plot(x + offsets[k % offsets.size], value, "o", ms=4,
                        color=fold_colours[k % len(fold_colours)],
                        label=f"fold {k + 1} test RMSE" if x == 0 else None)
        ax.plot(x, rmse, marker, color=colour, ms=16 if status == "verdict" else 10,
                markeredgecolor="black", zorder=3, label=None if status in seen else text)
        seen.add(status)
        if status == "verdict":
            ax.annotate(f"verdict: {verdict}", (x, rmse), xytext=(12, -4),
                        textcoords="offset points", fontsize=9, color="tab:green",
                        fontweight="bold")
    ax.set_xticks(np.arange(len(columns)), [c[1] for c in columns], fontsize=8)
    ax.set_xlim(-0.6, len(columns) - 0.4)
    ax.set_ylabel("cross-validated torque RMSE [N m]")
    first = title or (f"{result['model']['law']}: verdict {verdict}" if verdict
                      else f"{result['model']['law']}: verdict none")
    rule = (f"significant = removes > {threshold:.0%} of the CV mean-square error and improves "
            f">= {cv['folds_required']} of {n_folds} folds by > {threshold:.0%}; "
            "the verdict must also be identifiable")
    ax.set_title(first + "\n" + "\n".join(textwrap.wrap(rule, 95)), fontsize=9)
    # Outside the axes: inside, the legend hides fold dots wherever it is put.
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(figure, path, dpi=110)


def _branches(acceleration: np.ndarray) -> dict[str, np.ndarray]:
    # The same split as the residual maps: a >= 0 is the forward (accelerating) branch.
    forward = acceleration >= 0.0
    return {"accelerating": forward, "decelerating": ~forward}


def _check_lengths(reference: np.ndarray, arrays: Mapping[str, np.ndarray]) -> None:
    for name, values in arrays.items():
        if np.shape(values) != reference.shape:
            raise DataError(f"{name} has shape {np.shape(values)} but the samples have shape "
                            f"{reference.shape}; evaluate every model at the same samples")


def torque_speed_figure(speed: np.ndarray, acceleration: np.ndarray, measured: np.ndarray,
                        models: Mapping[str, np.ndarray], path: str | Path, title: str = "",
                        max_points: int = 20_000) -> Path:
    """Torque on bit against bit speed: measured and each model at the same samples.

    One panel per model (same axes). Points are coloured by the sign of the acceleration:
    red the forward (accelerating) branch of the torque-speed loop, blue the backward one;
    measured points are light, the model's dark.

    Parameters
    ----------
    speed, acceleration, measured
        Bit speed [rad/s], bit acceleration [rad/s^2] and measured torque on bit [N m] at the
        fitted samples.
    models
        Model torque [N m] at the same samples, by label (e.g. baseline and verdict).
    path
        PNG file to write.
    title
        Figure title.
    max_points
        Every k-th sample is drawn so at most this many per series are (long records).
    """
    speed = np.asarray(speed, dtype=float)
    _check_lengths(speed, {"acceleration": np.asarray(acceleration),
                           "measured": np.asarray(measured),
                           **{f"model {k!r}": np.asarray(v) for k, v in models.items()}})
    if not models:
        raise ConfigError("torque_speed_figure needs at least one model to draw")
    measured = np.asarray(measured, dtype=float)
    # The RMSE in each title is over every sample; only the drawing is thinned.
    rmse = {label: float(np.sqrt(np.mean((measured - np.asarray(model, dtype=float)) ** 2)))
            for label, model in models.items()}
    step = max(1, int(np.ceil(speed.size / max_points)))
    keep = slice(None, None, step)
    speed, measured = speed[keep], measured[keep]
    branches = _branches(np.asarray(acceleration, dtype=float)[keep])
    figure, axes = plt.subplots(1, len(models), figsize=(5.5 * len(models), 4.5),
                                sharex=True, sharey=True, squeeze=False)
    for ax, (label, model) in zip(axes[0], models.items(), strict=True):
        model = np.asarray(model, dtype=float)
        for branch, mask in branches.items():
            ax.plot(speed[mask], measured[mask], ".", ms=1.5, color=MEASURED_COLOURS[branch],
                    rasterized=True, label=f"measured, {branch}")
        for branch, mask in branches.items():
            ax.plot(speed[mask], model[keep][mask], ".", ms=1.0, color=BRANCH_COLOURS[branch],
                    rasterized=True, label=f"model, {branch}")
        ax.set(xlabel="bit speed [rad/s]", title=f"{label} (in-sample RMSE {rmse[label]:.4g} N m)")
        ax.legend(markerscale=8, fontsize=7)
    axes[0, 0].set_ylabel("torque on bit [N m]")
    if title:
        figure.suptitle(title)
    return save_figure(figure, path, dpi=110)


def residual_time_figure(time: np.ndarray, residuals: Mapping[str, np.ndarray],
                         path: str | Path, blocks: Sequence[tuple[float, float]] = (),
                         fold_rmse: Mapping[str, Sequence[float]] | None = None,
                         title: str = "", n_bins: int = 40) -> Path:
    """Residual (measured minus model) against time, one panel per model, blocks shaded.

    Parameters
    ----------
    time
        Time of each sample [s].
    residuals
        Residual [N m] at those samples, by model label.
    path
        PNG file to write.
    blocks
        ``(start_s, end_s)`` of each cross-validation test block, shaded alternately.
    fold_rmse
        Test RMSE of each block by model label, written in the block.
    title
        Figure title.
    n_bins
        The thick line is the mean residual in this many equal time bins: the correlated
        fluctuation eta averages out over a bin, a trend (rock drift, bit wear) does not.
    """
    time = np.asarray(time, dtype=float)
    _check_lengths(time, {f"residual {k!r}": np.asarray(v) for k, v in residuals.items()})
    if not residuals:
        raise ConfigError("residual_time_figure needs at least one residual series")
    edges = np.linspace(time.min(), time.max(), max(1, int(n_bins)) + 1)
    index = np.clip(np.searchsorted(edges, time, side="right") - 1, 0, edges.size - 2)
    counts = np.bincount(index, minlength=edges.size - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    figure, axes = plt.subplots(len(residuals), 1, figsize=(11, 2.6 * len(residuals) + 0.6),
                                sharex=True, sharey=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, (label, residual) in enumerate(residuals.items()):
        ax = axes[row, 0]
        residual = np.asarray(residual, dtype=float)
        for k, (start, end) in enumerate(blocks):
            ax.axvspan(start, end, color="0.88" if k % 2 == 0 else "0.96", zorder=0)
            text = f"fold {k + 1}"
            if fold_rmse is not None and label in fold_rmse:
                text += f": {fold_rmse[label][k]:.4g} N m"
            ax.text(0.5 * (start + end), 1.0, text, transform=ax.get_xaxis_transform(),
                    ha="center", va="top", fontsize=7)
        ax.plot(time, residual, ".", ms=1, color="0.45", alpha=0.5, rasterized=True)
        # A proxy handle: the 1-pt points would be invisible in the legend.
        ax.plot([], [], ".", ms=6, color="0.45", label="residual at a fitted sample")
        sums = np.bincount(index, weights=residual, minlength=edges.size - 1)
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        ax.plot(centres, means, "o-", ms=3, lw=1.8, color=colours[row % len(colours)],
                label=f"mean over {edges[1] - edges[0]:.3g}-s bins")
        ax.axhline(0.0, color="black", lw=0.8)
        rmse = float(np.sqrt(np.mean(residual**2)))
        ax.set(ylabel="measured - model [N m]")
        ax.set_title(f"{label} (in-sample RMSE {rmse:.4g} N m)", fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="lower right")
    # A few large residuals (slip onsets) would squash the binned means onto the zero line;
    # the axes stop a little beyond the 99.5th percentile of |residual| of every model.
    every = np.concatenate([np.abs(np.asarray(r, dtype=float)) for r in residuals.values()])
    limit = 1.3 * float(np.nanpercentile(every, 99.5)) if every.size else 1.0
    if np.isfinite(limit) and limit > 0:
        axes[0, 0].set_ylim(-limit, limit)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        figure.suptitle(title)
    return save_figure(figure, path, dpi=110)


def slow_speed_figure(series: Mapping[str, np.ndarray], path: str | Path,
                      blocks: Sequence[tuple[float, float]] = (), effect: str = "",
                      title: str = "") -> Path:
    """Measured and simulated slow bit speed of a dynamic-level candidate, blocks shaded.

    Parameters
    ----------
    series
        ``time`` and the slow speeds ``measured``, ``without`` and ``with`` [rad/s] (the
        ``series`` of :func:`drillid.diagnose.dynamic.score_dynamic_effect`).
    path
        PNG file to write.
    blocks
        ``(start_s, end_s)`` of each block the score compares, shaded alternately.
    effect
        The candidate's name (legend).
    title
        Figure title.
    """
    missing = [k for k in ("time", "measured", "without", "with") if k not in series]
    if missing:
        raise ConfigError(f"slow_speed_figure needs series {', '.join(missing)}")
    time = np.asarray(series["time"], dtype=float)
    _check_lengths(time, {k: np.asarray(series[k]) for k in ("measured", "without", "with")})
    figure, ax = plt.subplots(figsize=(11, 3.6))
    for k, (start, end) in enumerate(blocks):
        ax.axvspan(start, end, color="0.88" if k % 2 == 0 else "0.96", zorder=0)
    ax.plot(time, series["measured"], color="black", lw=1.6, label="measured")
    ax.plot(time, series["without"], color="tab:blue", lw=1.2, ls="--",
            label="simulated, the model's drive")
    ax.plot(time, series["with"], color="tab:green", lw=1.2,
            label=f"simulated, with {effect}" if effect else "simulated, with the effect")
    ax.set(xlabel="time [s]", ylabel="slow bit speed [rad/s]")
    ax.set_title(title or "slow bit speed (moving average over three stick-slip periods)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="best")
    figure.tight_layout()
    return save_figure(figure, path, dpi=110)
