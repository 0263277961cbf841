"""Response metrics of a simulated (or measured) bit speed record.

* **Steady-state window**: by default the second half of the record (the paper computes its
  statistics "in the steady-state regime" and shows 1200-1300 s of a 2000-s run); set
  ``steady_from`` to choose.
* **Severity** gamma = (w_max - w_min) / (2 Omega) over the window, Eq. (16).
* **Stick**: the bit is stuck while its speed is below ``stick_threshold`` (default
  :data:`STICK_THRESHOLD_RAD_S` = 0.05 rad/s, the same order as the noise floor of downhole
  gyros). The law's Coulomb term tanh(b1 w) is a regularisation: a "stuck" bit creeps at
  atanh(T_string / |b0|) / b1, which stays below 1e-3 rad/s for b1 = 938 s/rad until the string
  torque nears break-away, and then rises smoothly. Phase boundaries therefore move with the
  threshold by a fraction of a second; pass the threshold used when comparing durations with
  measurements. Boundaries are placed at the interpolated threshold crossings.
* **Cycles**: a cycle runs from one stick onset to the next; its stick and slip durations and
  peak speed are recorded. Records without stick are cut at the up-crossings of the mean speed.
* **Periodic regime**: the smallest k in 1..6 such that every cycle matches the cycle k places
  later (stick, slip durations and peak speed within ``regime_tolerance``, relative) is the
  k-cycle regime; ``None`` when no k fits (aperiodic, as the stochastic response), 0 when the
  bit does not oscillate (gamma below 1 %).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from drillid.errors import ConfigError

STICK_THRESHOLD_RAD_S = 0.05
MAX_REGIME = 6


@dataclass
class ResponseMetrics:
    """Steady-state metrics of one bit-speed record (all times in seconds)."""

    gamma: float
    omega: float
    speed_min: float
    speed_max: float
    window_start_s: float
    window_end_s: float
    stick_threshold_rad_s: float
    period_s: float | None
    stick_durations_s: list[float] = field(default_factory=list)
    slip_durations_s: list[float] = field(default_factory=list)
    peak_speeds_rad_s: list[float] = field(default_factory=list)
    cycle_periods_s: list[float] = field(default_factory=list)
    regime: int | None = None
    regime_stick_durations_s: list[float] = field(default_factory=list)
    regime_slip_durations_s: list[float] = field(default_factory=list)

    @property
    def n_cycles(self) -> int:
        return len(self.cycle_periods_s)

    @property
    def sticks(self) -> bool:
        return bool(self.stick_durations_s)

    def to_dict(self) -> dict:
        result = asdict(self)
        result["n_cycles"] = self.n_cycles
        return result


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [start, end) where ``mask`` is True."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return []
    padded = np.concatenate([[False], mask, [False]])
    changes = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(changes[::2].tolist(), changes[1::2].tolist(), strict=True))


def severity(speed: np.ndarray, omega: float) -> float:
    """Stick-slip severity gamma = (max - min) / (2 Omega), Eq. (16)."""
    if omega <= 0:
        raise ConfigError(f"omega must be positive to compute the severity, got {omega}")
    return float((np.max(speed) - np.min(speed)) / (2.0 * omega))


def analyse(
    time: np.ndarray,
    speed: np.ndarray,
    omega: float,
    *,
    steady_from: float | None = None,
    stick_threshold: float = STICK_THRESHOLD_RAD_S,
    regime_tolerance: float = 0.02,
) -> ResponseMetrics:
    """Metrics of the bit speed ``speed`` sampled at ``time`` for top speed ``omega``."""
    time = np.asarray(time, dtype=float)
    speed = np.asarray(speed, dtype=float)
    if time.shape != speed.shape or time.ndim != 1 or time.size < 3:
        raise ConfigError("time and speed must be 1-D arrays of the same length (>= 3 samples)")
    start = 0.5 * (time[0] + time[-1]) if steady_from is None else float(steady_from)
    if not (time[0] <= start < time[-1]):
        raise ConfigError(
            f"steady_from = {start} s lies outside the record [{time[0]}, {time[-1]}] s"
        )
    inside = time >= start
    t, w = time[inside], speed[inside]
    gamma = severity(w, omega)
    dt = float(np.median(np.diff(t)))
    stick = w < stick_threshold
    # Phase boundaries at the interpolated threshold crossings, so durations are not quantised
    # by the output grid.
    crossings = _crossing_times(t, w, stick_threshold)
    stick_runs = runs(stick)
    full_sticks = [(a, b) for a, b in stick_runs if a > 0 and b < len(w)]
    stick_intervals = [(crossings[a], crossings[b]) for a, b in full_sticks]
    slip_intervals = [
        (stick_intervals[k][1], stick_intervals[k + 1][0])
        for k in range(len(stick_intervals) - 1)
    ]
    stick_durations = [float(end - begin) for begin, end in stick_intervals]
    slip_durations = [float(end - begin) for begin, end in slip_intervals]

    cycle_periods: list[float] = []
    peak_speeds: list[float] = []
    features: list[tuple[float, ...]] = []
    if len(stick_intervals) >= 2:
        for k in range(len(stick_intervals) - 1):
            a, b = full_sticks[k][0], full_sticks[k + 1][0]
            cycle_periods.append(float(stick_intervals[k + 1][0] - stick_intervals[k][0]))
            peak = float(np.max(w[a:b]))
            peak_speeds.append(peak)
            features.append((stick_durations[k], slip_durations[k], peak))
    elif gamma > 0.01:
        mean = float(np.mean(w))
        upward = np.flatnonzero((w[:-1] < mean) & (w[1:] >= mean))
        times = t[upward] + (mean - w[upward]) / (w[upward + 1] - w[upward]) * (
            t[upward + 1] - t[upward]
        )
        for k in range(len(upward) - 1):
            cycle_periods.append(float(times[k + 1] - times[k]))
            peak = float(np.max(w[upward[k] : upward[k + 1] + 1]))
            peak_speeds.append(peak)
            features.append((cycle_periods[-1], peak))

    regime: int | None
    regime_sticks: list[float] = []
    regime_slips: list[float] = []
    if gamma <= 0.01:
        regime = 0
    else:
        regime = _periodic_regime(features, regime_tolerance, dt)
        if regime and stick_intervals:
            regime_sticks = [f[0] for f in features[-regime:]]
            regime_slips = [f[1] for f in features[-regime:]]
    # A k-cycle regime's mean period is that of its last k cycles (a whole group); otherwise
    # the mean over every cycle in the window.
    group = cycle_periods[-regime:] if regime else cycle_periods
    period = float(np.mean(group)) if group else None
    return ResponseMetrics(
        gamma=gamma, omega=float(omega), speed_min=float(np.min(w)), speed_max=float(np.max(w)),
        window_start_s=float(t[0]), window_end_s=float(t[-1]),
        stick_threshold_rad_s=float(stick_threshold), period_s=period,
        stick_durations_s=stick_durations, slip_durations_s=slip_durations,
        peak_speeds_rad_s=peak_speeds, cycle_periods_s=cycle_periods, regime=regime,
        regime_stick_durations_s=regime_sticks, regime_slip_durations_s=regime_slips,
    )


def _periodic_regime(features: list[tuple[float, ...]], tolerance: float, dt: float) -> int | None:
    """Smallest k such that cycle j matches cycle j + k for every j (needs 2k cycles)."""
    if not features:
        return None
    values = np.asarray(features, dtype=float)
    for k in range(1, MAX_REGIME + 1):
        if len(values) < 2 * k:
            return None
        difference = np.abs(values[k:] - values[:-k])
        # Durations are quantised by the sampling step; allow two samples on top.
        allowed = tolerance * np.abs(values[:-k]) + 2.0 * dt
        allowed[:, -1] = tolerance * np.abs(values[:-k, -1])
        if np.all(difference <= allowed):
            return k
    return None


def _crossing_times(t: np.ndarray, w: np.ndarray, level: float) -> np.ndarray:
    """For each sample index i, the interpolated time where w crosses ``level`` between samples
    i - 1 and i (``t[i]`` when it does not cross there)."""
    crossing = t.copy()
    previous, current = w[:-1], w[1:]
    changes = np.flatnonzero((previous < level) != (current < level)) + 1
    fraction = (level - w[changes - 1]) / (w[changes] - w[changes - 1])
    crossing[changes] = t[changes - 1] + fraction * (t[changes] - t[changes - 1])
    return crossing
