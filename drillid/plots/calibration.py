"""Figures of a law calibration: torque against bit speed, residuals, PSD of eta (Fig. 6).

Every function writes one PNG and returns its path. The Agg backend is used so that the
figures are made without a display (CI, remote machines).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drillid.plots import save_figure  # noqa: E402

if TYPE_CHECKING:
    from drillid.identify.lawfit import LawFit
    from drillid.identify.psdfit import PSDFit

logger = logging.getLogger(__name__)

__all__ = ["plot_psd_fit", "plot_residuals", "plot_torque_speed", "write_calibration_figures"]

#: Most points drawn in a scatter (evenly thinned beyond): keeps files small and readable.
MAX_POINTS = 20000


def _thin(count: int) -> slice:
    return slice(None, None, max(1, count // MAX_POINTS))





def plot_torque_speed(fit: LawFit, path: str | Path, title: str = "") -> Path:
    """Measured torque on bit against bit speed, coloured by the sign of the acceleration,
    with the fitted law on the accelerating and decelerating branches (the hysteresis loop);
    excluded (stick or flagged) samples in grey."""
    data = fit.data_
    used = data.used
    model = fit.predict()
    figure, axis = plt.subplots(figsize=(7.5, 5.0))
    excluded = np.flatnonzero(~used)
    step = _thin(excluded.size)
    axis.scatter(data.speed[excluded][step], data.torque[excluded][step], s=2, c="0.75",
                 label="excluded (stick, near stick, flagged)", rasterized=True)
    for sign, colour, label in ((1, "tab:red", "accelerating"),
                                (-1, "tab:blue", "decelerating")):
        chosen = np.flatnonzero(used & (np.sign(data.acceleration) == sign))
        step = _thin(chosen.size)
        axis.scatter(data.speed[chosen][step], data.torque[chosen][step], s=2, c=colour,
                     alpha=0.4, label=f"data, {label}", rasterized=True)
        order = chosen[np.argsort(data.speed[chosen])]
        axis.plot(data.speed[order], model[order], ".", ms=1.5, c="k" if sign > 0 else "0.3")
    if fit.law_.law_effects:
        axis.plot([], [], ".", c="k", label="fitted law (at the measured acceleration)")
    else:
        axis.plot([], [], ".", c="k", label="fitted law")
    axis.set_xlabel("bit speed [rad/s]")
    axis.set_ylabel("torque on bit [N m]")
    axis.set_title(title or f"law fit ({fit.law_.label}), rmse {fit.fit_rmse_Nm_:.3g} N m")
    axis.legend(markerscale=4, fontsize=8)
    axis.grid(alpha=0.3)
    return save_figure(figure, path)


def plot_residuals(fit: LawFit, path: str | Path) -> Path:
    """Residuals (measured minus law) of the fitted samples against bit speed and time."""
    data = fit.data_
    figure, (left, right) = plt.subplots(1, 2, figsize=(11.0, 4.0))
    if fit.target == "slip":
        speed = data.speed[data.used]
        time = data.time[data.used]
    else:
        cycle = fit.mean_cycle_
        keep = fit.positions_
        speed = cycle["bit_speed_rad_s_mean"].to_numpy()[keep]
        time = cycle["time_s"].to_numpy()[keep]
    residual = fit.residuals_
    step = _thin(residual.size)
    left.scatter(speed[step], residual[step], s=2, alpha=0.4, rasterized=True)
    left.axhline(0.0, c="k", lw=0.8)
    left.set_xlabel("bit speed [rad/s]")
    left.set_ylabel("measured - law [N m]")
    left.grid(alpha=0.3)
    right.plot(time[step], residual[step], ".", ms=1.5, rasterized=True)
    right.axhline(0.0, c="k", lw=0.8)
    right.set_xlabel("time [s]" if fit.target == "slip" else "time in the mean cycle [s]")
    right.set_ylabel("measured - law [N m]")
    right.grid(alpha=0.3)
    figure.suptitle(f"residuals: rmse {fit.fit_rmse_Nm_:.3g} N m over {residual.size} points")
    return save_figure(figure, path)


def plot_psd_fit(psd_fit: PSDFit, path: str | Path) -> Path:
    """Welch PSD of the experimental eta and the fitted Eq. (15), in log-log (like Fig. 6)."""
    figure, axis = plt.subplots(figsize=(7.0, 4.5))
    positive = psd_fit.frequencies_all_ > 0
    axis.loglog(psd_fit.frequencies_all_[positive], psd_fit.psd_all_[positive], c="k", lw=0.8,
                label="data PSD (Welch)")
    axis.loglog(psd_fit.frequencies_, psd_fit.model_psd_, c="tab:red", lw=1.5,
                label="fitted Eq. (15)")
    params = psd_fit.params_
    axis.set_title(f"f0 = {params['f0']:.3g} Hz, A0 = {params['A0']:.3g}, a = {params['a']:.3g}, "
                   f"b = {params['b']:.3g}; R2(log-log) = {psd_fit.r2_loglog_:.3f}", fontsize=9)
    axis.set_xlabel("frequency [Hz]")
    axis.set_ylabel("PSD of eta [1/Hz]")
    axis.legend()
    axis.grid(alpha=0.3, which="both")
    return save_figure(figure, path)


def write_calibration_figures(fit: LawFit, folder: str | Path,
                              psd_fit: PSDFit | None = None, prefix: str = "") -> list[Path]:
    """All calibration figures into ``folder``; returns their paths."""
    folder = Path(folder)
    paths = [plot_torque_speed(fit, folder / f"{prefix}torque_speed.png"),
             plot_residuals(fit, folder / f"{prefix}residuals.png")]
    if psd_fit is not None:
        paths.append(plot_psd_fit(psd_fit, folder / f"{prefix}psd_fit.png"))
    return paths
