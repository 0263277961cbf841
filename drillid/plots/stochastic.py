"""Figures of the stochastic response and of the sweep (look-alikes of the paper's Figs 7-13).

Every function saves a PNG and returns its path. Inputs are plain arrays or the objects of
:mod:`drillid.simulate.stochastic` and :mod:`drillid.sweep.run`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats as scipy_stats  # noqa: E402

from drillid.plots import save_figure  # noqa: E402
from drillid.simulate.result import SimulationResult  # noqa: E402
from drillid.simulate.stochastic import StickSlipStatistics  # noqa: E402

logger = logging.getLogger(__name__)

__all__ = [
    "plot_convergence",
    "plot_envelope",
    "plot_eta_realizations",
    "plot_steady_state",
    "plot_stick_slip_densities",
    "plot_torque_speed",
]





def plot_eta_realizations(times: np.ndarray, etas: np.ndarray, path: str | Path,
                          labels: Sequence[str] | None = None) -> Path:
    """Fig. 7: independent realizations of eta(t), one panel each."""
    etas = np.atleast_2d(etas)
    figure, axes = plt.subplots(len(etas), 1, figsize=(8, 2.2 * len(etas)), sharex=True,
                                squeeze=False)
    for k, (axis, eta) in enumerate(zip(axes[:, 0], etas, strict=True)):
        axis.plot(times, eta, lw=0.6, color="k")
        label = labels[k] if labels else f"realization {k + 1}"
        axis.set_ylabel("eta [-]")
        axis.set_title(f"{label}: std {np.std(eta):.4f}", fontsize=9)
        axis.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    return save_figure(figure, path)


def plot_torque_speed(result: SimulationResult, path: str | Path,
                      steady_from: float | None = None) -> Path:
    """Fig. 8: torque on bit against bit speed for one realization (steady state)."""
    time = result.time
    start = 0.5 * time[-1] if steady_from is None else steady_from
    inside = time >= start
    figure, axes = plt.subplots(2, 1, figsize=(7, 6))
    axes[0].plot(result.bit_speed[inside], result.torque_on_bit[inside] / 1e3, lw=0.4,
                 color="k")
    axes[0].set_xlabel("bit speed [rad/s]")
    axes[0].set_ylabel("torque on bit [kN m]")
    axes[0].set_title(f"one realization, Omega = {result.omega:g} rad/s, t >= {start:g} s",
                      fontsize=9)
    axes[0].grid(alpha=0.3)
    shown = inside & (time <= start + 100.0)
    axes[1].plot(time[shown], result.bit_speed[shown], lw=0.7, color="k")
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylabel("bit speed [rad/s]")
    axes[1].grid(alpha=0.3)
    return save_figure(figure, path)


def plot_steady_state(deterministic: SimulationResult, stochastic: SimulationResult,
                      path: str | Path, window: tuple[float, float] = (1200.0, 1300.0)) -> Path:
    """Fig. 9: bit speed over ``window``, deterministic (top) against stochastic (bottom)."""
    figure, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True, sharey=True)
    for axis, result, label in ((axes[0], deterministic, "deterministic"),
                                (axes[1], stochastic, "stochastic")):
        shown = (result.time >= window[0]) & (result.time <= window[1])
        axis.plot(result.time[shown], result.bit_speed[shown], lw=0.8, color="k")
        axis.axhline(result.omega, color="0.5", ls=":", lw=0.8)
        axis.set_ylabel("bit speed [rad/s]")
        axis.set_title(f"{label} law, Omega = {result.omega:g} rad/s", fontsize=9)
        axis.grid(alpha=0.3)
    axes[1].set_xlabel("time [s]")
    return save_figure(figure, path)


def _density(axis: plt.Axes, values: np.ndarray, marks: Sequence[float], name: str) -> None:
    if values.size == 0:
        axis.text(0.5, 0.5, f"no {name} phase observed", ha="center", va="center",
                  transform=axis.transAxes)
        axis.set_xlabel(f"{name} duration [s]")
        return
    low, high = float(values.min()), float(values.max())
    span = max(high - low, 1e-3)
    # Durations are positive: the density's grid starts at zero at the lowest.
    grid = np.linspace(max(low - 0.2 * span, 0.0), high + 0.2 * span, 400)
    axis.hist(values, bins=min(40, max(5, values.size // 15)), density=True, color="0.85",
              edgecolor="0.6")
    if values.size > 2 and np.ptp(values) > 0:
        axis.plot(grid, scipy_stats.gaussian_kde(values)(grid), color="k", lw=1.2,
                  label="density")
    for k, mark in enumerate(marks):
        axis.axvline(mark, color="r", lw=1.2, label="deterministic" if k == 0 else None)
    axis.set_xlabel(f"{name} duration [s]")
    axis.set_ylabel("probability density [1/s]")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)


def plot_stick_slip_densities(statistics: StickSlipStatistics, path: str | Path) -> Path:
    """Fig. 10: densities of the stick and slip durations, deterministic values in red."""
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    _density(axes[0], statistics.stick_durations_s, statistics.deterministic_stick_s, "stick")
    _density(axes[1], statistics.slip_durations_s, statistics.deterministic_slip_s, "slip")
    figure.suptitle(
        f"Omega = {statistics.omega:g} rad/s: {statistics.n_cycles} cycles from "
        f"{statistics.n_realizations} realizations", fontsize=9)
    return save_figure(figure, path)


def plot_convergence(convergence: np.ndarray, path: str | Path) -> Path:
    """Fig. 12: the convergence function ns -> CV(ns) of Eq. (17)."""
    convergence = np.asarray(convergence, dtype=float)
    figure, axis = plt.subplots(figsize=(6, 3.6))
    if convergence.size:
        axis.plot(np.arange(1, convergence.size + 1), convergence, color="k", lw=1.0)
    else:
        axis.text(0.5, 0.5, "no complete sample across the grid", ha="center",
                  transform=axis.transAxes)
    axis.set_xlabel("number of samples ns")
    axis.set_ylabel("CV(ns) [rad/s]")
    axis.grid(alpha=0.3)
    return save_figure(figure, path)


def plot_envelope(summary: pd.DataFrame, path: str | Path, threshold: float = 0.5,
                  title: str | None = None) -> Path:
    """Fig. 13: mean severity with its 5-95 % band, deterministic case, threshold; below it
    P(gamma > threshold) with its Wilson interval."""
    omega = summary["omega"].to_numpy(dtype=float)
    figure, axes = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True,
                                gridspec_kw={"height_ratios": [3, 2]})
    axis = axes[0]
    axis.fill_between(omega, summary["gamma_q05"], summary["gamma_q95"], color="0.8",
                      label="5-95 % band")
    axis.plot(omega, summary["gamma_mean"], color="k", lw=1.5, label="mean")
    axis.plot(omega, summary["gamma_q05"], color="k", lw=0.8)
    axis.plot(omega, summary["gamma_q95"], color="k", lw=0.8)
    if "gamma_deterministic" in summary and np.isfinite(summary["gamma_deterministic"]).any():
        axis.plot(omega, summary["gamma_deterministic"], "k--", lw=1.2, label="deterministic")
    axis.axhline(threshold, color="r", ls="--", lw=1.0, label=f"threshold {threshold:g}")
    axis.set_ylabel("stick-slip severity gamma [-]")
    n = int(summary["n"].min()) if len(summary) else 0
    axis.set_title(title or f"stochastic severity, n >= {n} samples per speed", fontsize=9)
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    axis = axes[1]
    p = summary["p_exceed"].to_numpy(dtype=float)
    axis.fill_between(omega, summary["p_exceed_low"], summary["p_exceed_high"], color="0.85",
                      label="95 % Wilson interval")
    axis.plot(omega, p, "ko-", ms=3, lw=1.0, label=f"P(gamma > {threshold:g})")
    axis.axhline(0.05, color="r", ls=":", lw=1.0, label="5 %")
    axis.set_ylim(-0.02, 1.02)
    axis.set_xlabel("top-drive speed Omega [rad/s]")
    axis.set_ylabel("probability")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    return save_figure(figure, path)
