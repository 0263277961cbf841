"""Figures of the top-drive page: reflection at the top, severity and risk for each drive."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from drillid.plots import plt, save_figure

COLOURS = {"constant": "k", "pi": "tab:blue", "softtorque": "tab:orange", "ztorque": "tab:green"}


def control_figures(reflection: dict[str, Any], gammas: dict[str, Any],
                    risks: dict[str, Any], path: str | Path) -> Path:
    """Three panels per law row: |R| against frequency, gamma and P(gamma > 0.5) against Omega.

    ``reflection``: {"frequency_rad_s": array, "first_mode_rad_s": float, drive: |R| array};
    ``gammas``: {law: {"omegas": list, drive: list}}; ``risks``: {law: {drive: DataFrame}}.
    """
    laws = list(gammas)
    figure, axes = plt.subplots(len(laws), 3, figsize=(15, 4.0 * len(laws)), squeeze=False)
    frequency = reflection["frequency_rad_s"]
    for row, law in enumerate(laws):
        axis = axes[row, 0]
        for drive, magnitude in reflection["drives"].items():
            axis.semilogx(frequency, magnitude, color=COLOURS.get(drive), label=drive)
        axis.axvline(reflection["first_mode_rad_s"], color="0.5", ls=":", lw=1,
                     label="first mode (clamped top)")
        axis.set(xlabel="frequency [rad/s]", ylabel="|R| at the top", ylim=(-0.02, 1.05),
                 title="reflection of a torsional wave at the top")
        axis.legend(fontsize=8)
        axis = axes[row, 1]
        omegas = gammas[law]["omegas"]
        for drive, values in gammas[law]["drives"].items():
            axis.plot(omegas, values, "o-", ms=3, color=COLOURS.get(drive), label=drive)
        axis.axhline(0.5, color="tab:red", ls="--", lw=0.8)
        axis.set(xlabel="top speed [rad/s]", ylabel="deterministic gamma",
                 title=f"severity, {law} law")
        axis.legend(fontsize=8)
        axis = axes[row, 2]
        for drive, summary in risks[law].items():
            grid = summary["omega"].to_numpy(float)
            axis.plot(grid, 100 * summary["p_exceed"].to_numpy(), "o-", ms=3,
                      color=COLOURS.get(drive), label=drive)
            axis.fill_between(grid, 100 * summary["p_exceed_low"].to_numpy(),
                              100 * summary["p_exceed_high"].to_numpy(),
                              color=COLOURS.get(drive), alpha=0.12, lw=0)
        axis.axhline(5.0, color="tab:red", ls="--", lw=0.8, label="5 %")
        axis.set(xlabel="top speed [rad/s]", ylabel="P(gamma > 0.5) [%]", ylim=(-2, 102),
                 title=f"stochastic stability, {law} law")
        axis.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path)
