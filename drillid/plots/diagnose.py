"""Figures of the diagnosis: residual maps, before/after, error by model version."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

logger = logging.getLogger(__name__)

__all__ = ["error_by_version", "before_after", "residual_map_figure"]


def residual_map_figure(maps: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Four panels: residual by speed and branch, by time, by WOB (or phase), residual PSD."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def before_after(before: pd.DataFrame, after: pd.DataFrame, path: str | Path,
                 labels: tuple[str, str] = ("before", "after"), window_s: float = 40.0) -> Path:
    """Torque versus speed and versus time, measured and two models, on a window of the record."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def error_by_version(table: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Cross-validated RMSE per model version, with the spread over folds (min-max bars)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
