"""Figures of the robust-speed search and of the design-vector study."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def risk_curve(result: dict, path: str | Path) -> Path:
    """P(gamma > threshold) against Omega with one-sided bounds, the risk and Omega*."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    decisions = result["decisions"]
    omega = np.array([d["omega"] for d in decisions])
    p_hat = np.array([d["p_hat"] for d in decisions])
    low = np.array([d["p_low"] for d in decisions])
    high = np.array([d["p_high"] for d in decisions])
    colours = {"safe": "tab:green", "unsafe": "tab:red", "undecided": "tab:orange"}
    figure, axis = plt.subplots(figsize=(7, 4.2))
    for interval in result["safe_intervals"]:
        axis.axvspan(interval["start"], interval["end"], color="tab:green", alpha=0.12, lw=0)
    axis.vlines(omega, low, high, color="0.5", lw=1.2,
                label=f"{result['confidence']:g} one-sided bounds")
    for state, colour in colours.items():
        chosen = [d["state"] == state for d in decisions]
        if any(chosen):
            axis.scatter(omega[chosen], p_hat[chosen], color=colour, zorder=3, s=18,
                         label=f"{state} (n per point varies)")
    axis.axhline(result["risk"], color="k", ls="--", lw=0.8, label=f"risk {result['risk']:g}")
    if result["omega_star"] is not None:
        axis.axvline(result["omega_star"], color="tab:blue", lw=1.2,
                     label=f"Omega* = {result['omega_star']:g} rad/s")
    axis.set(xlabel="top speed Omega [rad/s]",
             ylabel=f"P(gamma > {result['threshold']:g})", ylim=(-0.02, 1.02),
             title="risk of severe stick-slip (common random numbers)")
    axis.legend(fontsize=7, loc="best")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def design_map(study, path: str | Path) -> Path:
    """Surrogate P over the first two design variables (Omega and the next; any others held
    at the optimum, or the box's centre without one), with the design points and the optimum."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    first, second = study.variables_[0], study.variables_[1]
    held = study.x_ if study.x_ is not None else study.centre_
    omegas = np.linspace(first.low, first.high, 80)
    seconds = np.linspace(second.low, second.high, 60)

    def point(w, v):
        return (w, v, *held[2:])

    upper = np.array([[study.probability_bounds(*point(w, v))[2] for w in omegas]
                      for v in seconds])
    figure, axis = plt.subplots(figsize=(6.5, 4.5))
    mesh = axis.pcolormesh(omegas, seconds, upper, shading="auto", cmap="RdYlGn_r", vmin=0,
                           vmax=1)
    figure.colorbar(mesh, ax=axis, label="upper bound of P(gamma > threshold)")
    axis.contour(omegas, seconds, upper, levels=[study.risk], colors="k", linewidths=1.2)
    mean = np.array([[study.mean_gamma(*point(w, v)) for w in omegas] for v in seconds])
    axis.contour(omegas, seconds, mean, levels=[study.gamma_max], colors="tab:blue",
                 linestyles="--", linewidths=1.0)
    axis.scatter([d["point"][0] for d in study.data_], [d["point"][1] for d in study.data_],
                 c="k", s=8, label="design points")
    if study.x_ is not None:
        axis.scatter([study.x_[0]], [study.x_[1]], marker="*", s=160, c="tab:blue",
                     edgecolor="w", label="optimum")
    label = "weight-on-bit scale on b0" if second.name == "wob_scale" else second.name
    axis.set(xlabel="top speed Omega [rad/s]", ylabel=label,
             title=f"risk bound (black: = {study.risk:g}; blue dashed: mean gamma = "
                   f"{study.gamma_max:g})")
    axis.legend(fontsize=7, loc="upper right")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
