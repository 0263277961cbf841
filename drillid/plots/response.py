"""Figures of one simulated response (bit speed, torque, phase portrait)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drillid.simulate.metrics import ResponseMetrics  # noqa: E402
from drillid.simulate.result import SimulationResult  # noqa: E402


def response_figures(
    result: SimulationResult,
    metrics: ResponseMetrics,
    folder: str | Path,
    title: str = "",
    window_s: float = 100.0,
) -> list[Path]:
    """Write ``bit_speed.png``, ``steady_state.png`` and ``torque_speed.png`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    time, speed, torque = result.time, result.bit_speed, result.torque_on_bit
    written = []

    figure, axis = plt.subplots(figsize=(10, 3.5))
    axis.plot(time, speed, lw=0.6, color="tab:blue", label="bit speed")
    axis.axhline(result.omega, color="k", ls="--", lw=0.8,
                 label=f"top speed {result.omega:g} rad/s")
    axis.axvspan(metrics.window_start_s, metrics.window_end_s, color="0.9", zorder=0,
                 label="steady-state window")
    axis.set(xlabel="time [s]", ylabel="bit speed [rad/s]",
             title=title or f"bit speed, gamma = {metrics.gamma:.3f}")
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    written.append(folder / "bit_speed.png")
    figure.savefig(written[-1], dpi=120)
    plt.close(figure)

    start = max(metrics.window_start_s, metrics.window_end_s - window_s)
    inside = time >= start
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    top.plot(time[inside], speed[inside], lw=0.8)
    top.axhline(metrics.stick_threshold_rad_s, color="tab:red", lw=0.6, ls=":",
                label=f"stick threshold {metrics.stick_threshold_rad_s:g} rad/s")
    top.set(ylabel="bit speed [rad/s]", title=f"steady state, regime: {_regime(metrics)}")
    top.legend(loc="upper right", fontsize=8)
    bottom.plot(time[inside], torque[inside] / 1e3, lw=0.8, color="tab:orange")
    bottom.set(xlabel="time [s]", ylabel="torque on bit [kN m]")
    figure.tight_layout()
    written.append(folder / "steady_state.png")
    figure.savefig(written[-1], dpi=120)
    plt.close(figure)

    figure, axis = plt.subplots(figsize=(6, 4.5))
    steady = time >= metrics.window_start_s
    acceleration = result.bit_acceleration[steady]
    colours = np.where(acceleration >= 0, "tab:red", "tab:blue")
    axis.scatter(speed[steady], torque[steady] / 1e3, c=colours, s=1.5, lw=0)
    axis.scatter([], [], c="tab:red", s=8, label="accelerating")
    axis.scatter([], [], c="tab:blue", s=8, label="decelerating")
    axis.set(xlabel="bit speed [rad/s]", ylabel="torque on bit [kN m]",
             title="torque against bit speed (steady state)")
    axis.legend(fontsize=8)
    figure.tight_layout()
    written.append(folder / "torque_speed.png")
    figure.savefig(written[-1], dpi=120)
    plt.close(figure)
    return written


def _regime(metrics: ResponseMetrics) -> str:
    if metrics.regime == 0:
        return "no oscillation"
    if metrics.regime is None:
        return "aperiodic"
    return f"{metrics.regime}-cycle periodic"
