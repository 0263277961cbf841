"""Figures of one simulated response (bit speed, torque, phase portrait)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drillid.simulate.metrics import ResponseMetrics  # noqa: E402
from drillid.simulate.result import SimulationResult  # noqa: E402

#: Stick-slip cycles shown by the close-up of ``bit_speed.png``.
CLOSE_UP_CYCLES = 5
#: Time bins of the full-run envelope of ``bit_speed.png`` (a min-max band per bin: a line of
#: 2000 s of stick-slip drawn sample by sample is a solid band).
ENVELOPE_BINS = 400


def close_up_window(metrics: ResponseMetrics, fallback_s: float = 100.0) -> tuple[float, float]:
    """The end of the steady-state window that shows :data:`CLOSE_UP_CYCLES` cycles [s].

    ``fallback_s`` seconds when the response has no cycle period (no oscillation, or no
    complete cycle).
    """
    span = CLOSE_UP_CYCLES * metrics.period_s if metrics.period_s else fallback_s
    return max(metrics.window_start_s, metrics.window_end_s - span), metrics.window_end_s


def speed_envelope(time: np.ndarray, speed: np.ndarray, bins: int = ENVELOPE_BINS
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, minimum, maximum) of ``speed`` in ``bins`` equal stretches of ``time``
    (at least 1, at most half the samples)."""
    count = max(1, min(int(bins), time.size // 2))
    edges = np.linspace(time[0], time[-1], count + 1)
    index = np.clip(np.searchsorted(edges, time, side="right") - 1, 0, count - 1)
    low = np.full(count, np.inf)
    high = np.full(count, -np.inf)
    np.minimum.at(low, index, speed)
    np.maximum.at(high, index, speed)
    return 0.5 * (edges[:-1] + edges[1:]), low, high


def _bit_speed_figure(result: SimulationResult, metrics: ResponseMetrics, path: Path,
                      title: str, fallback_s: float) -> Path:
    """``bit_speed.png``: the whole run as a min-max envelope, and the last few cycles."""
    time, speed = result.time, result.bit_speed
    figure, (whole, close) = plt.subplots(2, 1, figsize=(10, 6))
    bins = ENVELOPE_BINS
    if metrics.period_s:  # each bin spans two cycles or more: a band, not an alias pattern
        bins = min(bins, int((time[-1] - time[0]) / (2.0 * metrics.period_s)))
    centres, low, high = speed_envelope(time, speed, bins)
    whole.fill_between(centres, low, high, color="tab:blue", alpha=0.6, lw=0,
                       label="bit speed (min-max envelope)")
    whole.axvspan(metrics.window_start_s, metrics.window_end_s, color="0.9", zorder=0,
                  label="steady-state window")
    whole.axhline(result.omega, color="k", ls="--", lw=0.8,
                  label=f"top speed {result.omega:g} rad/s")
    whole.set(xlabel="time [s]", ylabel="bit speed [rad/s]",
              title=title or f"bit speed, gamma = {metrics.gamma:.3f}")
    bottom, top = whole.get_ylim()
    whole.set_ylim(bottom, top + 0.45 * (top - bottom))  # room for the legend above the band
    whole.legend(loc="upper right", fontsize=8, ncol=3)
    start, end = close_up_window(metrics, fallback_s)
    inside = (time >= start) & (time <= end)
    close.plot(time[inside], speed[inside], lw=0.8, color="tab:blue", label="bit speed")
    close.axhline(result.omega, color="k", ls="--", lw=0.8)
    close.set_xlim(start, end)
    shown = (f"the last {CLOSE_UP_CYCLES} cycles (period {metrics.period_s:.2f} s)"
             if metrics.period_s else f"the last {end - start:g} s")
    close.set(xlabel="time [s]", ylabel="bit speed [rad/s]",
              title=f"{shown}: gamma = {metrics.gamma:.3f}")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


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

    written.append(_bit_speed_figure(result, metrics, folder / "bit_speed.png", title,
                                     window_s))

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
