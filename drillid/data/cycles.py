"""Cycle statistics of a stick-slip record, or of published numbers: the targets of a string-level
fit.

A driller judges a calibrated model by its stick-slip cycles: how long a cycle lasts, how long
the bit sticks and slips, how far the bit speed swings (gamma, Eq. 16) and the torque when the
bit stops and at the top of a slip. :class:`CycleTargets` holds those numbers, each with its
spread over the cycles it was measured on (the weight of that term in a fit is one over the
spread squared) and where it comes from. It is made either from a record
(:meth:`CycleTargets.from_record`, on the complete cycles of
:func:`drillid.data.preprocess.segment_cycles`) or from a TOML file of published values
(:meth:`CycleTargets.from_toml`; ``calibration/paper_field_cycles.toml`` holds the paper's),
and written back with :meth:`CycleTargets.to_toml`, so a record and the file summarising it
give the same targets.

The statistics, per complete cycle (slip onset to the next slip onset):

``period_s``, ``slip_s``, ``stick_s``
    Durations [s].
``gamma``
    ``(peak speed - lowest speed) / (2 Omega)`` over the cycle (Eq. 16 cycle by cycle).
``torque_stick_onset_Nm``
    Torque on bit as the decelerating bit approaches stick: when its speed last passes 1 rad/s
    (or the stick threshold, if higher) before stick, interpolated (:func:`stick_onset_torque`;
    at the stick onset itself the torque collapses within a sample or two).
``torque_slip_top_Nm``
    Torque on bit at the peak speed of the slip.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.preprocess import segment_cycles, segment_phases
from drillid.errors import DataError
from drillid.serialize import read_toml, write_toml

__all__ = ["CYCLE_STATISTICS", "DEFAULT_THRESHOLD_RAD_S", "MIN_CYCLES", "SPEED_STATISTICS",
           "CycleStatistic", "CycleTargets", "record_cycle_statistics", "record_cycles",
           "stick_onset_torque", "trace_statistics"]

#: name -> (unit, description) of every cycle statistic.
CYCLE_STATISTICS: dict[str, tuple[str, str]] = {
    "period_s": ("s", "mean stick-slip period"),
    "stick_s": ("s", "mean stick duration"),
    "slip_s": ("s", "mean slip duration"),
    "gamma": ("-", "severity (peak - lowest speed) / (2 Omega), Eq. 16"),
    "torque_stick_onset_Nm": ("N m", "torque on bit as the bit approaches stick (1 rad/s)"),
    "torque_slip_top_Nm": ("N m", "torque on bit at the peak speed of a slip"),
}
#: Fewest complete cycles a record needs: one cycle has no spread to weight a fit with.
MIN_CYCLES = 2
#: Stick threshold of targets that do not state one (published numbers) [rad/s]. A simulated
#: bit in stick turns at about 1e-4 rad/s and leaves stick at several rad/s per second, so the
#: durations move by a few milliseconds between 0.05 and 0.3 rad/s.
DEFAULT_THRESHOLD_RAD_S = 0.1


@dataclass(frozen=True)
class CycleStatistic:
    """One cycle statistic: its mean, its spread over cycles, how many, and its source.

    ``spread`` is the standard deviation over the cycles it was measured on (for published
    numbers, the uncertainty the source gives or, when it gives none, a stated assumption).
    """

    value: float
    spread: float
    count: int
    source: str = ""

    def __post_init__(self) -> None:
        if not math.isfinite(self.value):
            raise DataError(f"a cycle statistic must be a finite number, got {self.value}")
        if not (math.isfinite(self.spread) and self.spread > 0):
            raise DataError(
                f"the spread of a cycle statistic must be positive (it weights the fit), got "
                f"{self.spread}; give an uncertainty for published values"
            )


@dataclass(frozen=True)
class CycleTargets:
    """Cycle statistics of one top speed (see the module text).

    Attributes
    ----------
    statistics
        Name (a key of :data:`CYCLE_STATISTICS`) -> :class:`CycleStatistic`; a subset is fine.
    omega_rad_s
        The top speed they were measured at [rad/s].
    source
        Where the whole set comes from (a record's path, a paper's reference).
    threshold_rad_s
        Stick threshold the durations were measured with (a record's noise-robust rule), or
        None (published values: :data:`DEFAULT_THRESHOLD_RAD_S` is used).
    cycles
        Per-cycle table when made from a record (empty otherwise).
    """

    statistics: dict[str, CycleStatistic]
    omega_rad_s: float
    source: str = ""
    threshold_rad_s: float | None = None
    cycles: pd.DataFrame = field(default_factory=pd.DataFrame, compare=False, repr=False)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.statistics) - set(CYCLE_STATISTICS))
        if unknown:
            raise DataError(
                f"unknown cycle statistic(s) {', '.join(unknown)}; known: "
                f"{', '.join(CYCLE_STATISTICS)}"
            )
        if not self.statistics:
            raise DataError("no cycle statistic given: name at least one of "
                            f"{', '.join(CYCLE_STATISTICS)}")
        if not (math.isfinite(self.omega_rad_s) and self.omega_rad_s > 0):
            raise DataError(f"the top speed must be positive, got {self.omega_rad_s} rad/s")

    # ------------------------------------------------------------------ from a record
    @classmethod
    def from_record(
        cls,
        frame: pd.DataFrame,
        omega_rad_s: float | None = None,
        *,
        threshold_rad_s: float | None = None,
        source: str = "",
    ) -> CycleTargets:
        """The statistics of the complete cycles of a canonical frame.

        Parameters
        ----------
        frame
            ``time_s``, ``bit_speed_rad_s``, ``torque_on_bit_Nm`` and, when ``omega_rad_s`` is
            None, ``top_speed_rad_s`` (its mean is the top speed).
        omega_rad_s
            Top speed [rad/s].
        threshold_rad_s
            Stick threshold; default the noise-robust rule of
            :func:`~drillid.data.preprocess.stick_threshold`.

        Raises
        ------
        DataError
            When a column is missing or the record has fewer than :data:`MIN_CYCLES` complete
            cycles (the message says how many and what to do).
        """
        needed = ["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]
        if omega_rad_s is None:
            needed.append("top_speed_rad_s")
        missing = [name for name in needed if name not in frame.columns]
        if missing:
            raise DataError(
                f"cycle statistics need the column(s) {', '.join(missing)}"
                + ("; or give the top speed (omega_rad_s)" if "top_speed_rad_s" in missing
                   else "")
            )
        omega = (float(np.mean(frame["top_speed_rad_s"].to_numpy(dtype=float)))
                 if omega_rad_s is None else float(omega_rad_s))
        table, threshold, kind = record_cycles(frame, omega, threshold_rad_s=threshold_rad_s)
        if kind != "stick-slip" or len(table) < MIN_CYCLES:
            raise DataError(
                f"the record has {len(table) if kind == 'stick-slip' else 0} complete "
                f"stick-slip cycle(s) (stick threshold {threshold:.3g} rad/s); cycle statistics "
                f"need at least {MIN_CYCLES}, each from a slip onset to the next: use a longer "
                "record, or one where the bit sticks (a record without stick has no cycles to "
                "fit)"
            )
        statistics = {}
        for name in CYCLE_STATISTICS:
            values = table[name].to_numpy(dtype=float)
            values = values[np.isfinite(values)]  # a slip that never reached 1 rad/s
            if values.size < MIN_CYCLES:
                continue
            spread = float(np.std(values, ddof=1))
            # Identical cycles (a noiseless periodic simulation) have no spread; one part in
            # 1e6 of the value keeps the weight finite without favouring any statistic.
            spread = max(spread, 1e-6 * max(abs(float(np.mean(values))), 1e-9))
            statistics[name] = CycleStatistic(float(np.mean(values)), spread, len(values),
                                              source or "record")
        return cls(statistics, omega, source, float(threshold), table)

    # ------------------------------------------------------------------ TOML
    @classmethod
    def from_toml(cls, path: str | Path) -> CycleTargets:
        """Targets from a TOML file (``[cycles]``: ``omega_rad_s``, ``source`` and one table per
        statistic with ``value``, ``uncertainty``, optional ``count`` and ``source``)."""
        document = read_toml(path, "cycle targets file", DataError)
        table = document.get("cycles")
        if not isinstance(table, Mapping):
            raise DataError(f"{path}: no [cycles] table; see calibration/paper_field_cycles.toml")
        if "omega_rad_s" not in table:
            raise DataError(f"{path}: [cycles] needs omega_rad_s, the top speed in rad/s")
        statistics = {}
        for name, entry in table.items():
            if name in ("omega_rad_s", "source", "stick_threshold_rad_s"):
                continue
            if not isinstance(entry, Mapping):
                raise DataError(f"{path}: [cycles.{name}] must be a table with value and "
                                "uncertainty")
            for key in ("value", "uncertainty"):
                if key not in entry:
                    raise DataError(f"{path}: [cycles.{name}] has no {key}")
                if isinstance(entry[key], bool) or not isinstance(entry[key], int | float):
                    raise DataError(f"{path}: [cycles.{name}] {key} = {entry[key]!r} is not a "
                                    f"number (unit: {CYCLE_STATISTICS.get(name, ('?',))[0]})")
            statistics[name] = CycleStatistic(float(entry["value"]), float(entry["uncertainty"]),
                                              int(entry.get("count", 1)),
                                              str(entry.get("source", "")))
        omega = table["omega_rad_s"]
        if isinstance(omega, bool) or not isinstance(omega, int | float):
            raise DataError(f"{path}: omega_rad_s = {omega!r} is not a number of rad/s")
        threshold = table.get("stick_threshold_rad_s")
        if threshold is not None and (isinstance(threshold, bool)
                                      or not isinstance(threshold, int | float)
                                      or not threshold > 0):
            raise DataError(f"{path}: stick_threshold_rad_s = {threshold!r} must be a positive "
                            "number of rad/s")
        return cls(statistics, float(omega), str(table.get("source", path)),
                   None if threshold is None else float(threshold))

    @property
    def threshold(self) -> float:
        """The stick threshold to measure a model's cycles with [rad/s]."""
        return (self.threshold_rad_s if self.threshold_rad_s is not None
                else DEFAULT_THRESHOLD_RAD_S)

    def to_document(self) -> dict[str, Any]:
        cycles: dict[str, Any] = {"omega_rad_s": self.omega_rad_s, "source": self.source}
        if self.threshold_rad_s is not None:
            cycles["stick_threshold_rad_s"] = self.threshold_rad_s
        for name, statistic in self.statistics.items():
            cycles[name] = {"value": statistic.value, "uncertainty": statistic.spread,
                            "count": statistic.count, "source": statistic.source}
        return {"cycles": cycles}

    def to_toml(self, path: str | Path) -> Path:
        """Write the targets (a record's summary, or edited published values) as TOML."""
        header = ("# Cycle targets for a string-level fit (drillid.data.cycles): value, its "
                  "uncertainty\n# (spread over cycles) and source per statistic.\n")
        return write_toml(path, self.to_document(), header=header)

    def weights(self) -> dict[str, float]:
        """One over the squared spread of each statistic: its weight in a least-squares fit."""
        return {name: 1.0 / s.spread ** 2 for name, s in self.statistics.items()}


#: The statistics of a record's cycles beyond :data:`CYCLE_STATISTICS`, shown by ``compare``.
SPEED_STATISTICS = ("peak_speed_rad_s", "min_speed_rad_s")


def record_cycles(frame: pd.DataFrame, omega_rad_s: float, *,
                  threshold_rad_s: float | None = None) -> tuple[pd.DataFrame, float, str]:
    """The cycles of a measured record, one row each: **the** definition of a record's cycle
    statistics (``CycleTargets.from_record``, ``drillid compare``'s string level and
    ``calibrate --level cycles`` all read them here).

    A record whose bit sticks: every complete cycle from a slip onset to the next
    (:func:`~drillid.data.preprocess.segment_phases` with its noise-robust stick threshold, or
    ``threshold_rad_s``, and :func:`~drillid.data.preprocess.segment_cycles`). A record whose
    bit never sticks: from one peak of the speed to the next (peaks at least half the dominant
    period apart and standing out by a third of the speed's range), stick 0 s, the torque
    "approaching stick" the one at the lowest speed, as :func:`trace_statistics` counts a
    model that does not stick.

    Returns
    -------
    (table, threshold, kind)
        Columns :data:`CYCLE_STATISTICS` and :data:`SPEED_STATISTICS` (plus the sample indices
        of a stick-slip cycle), the stick threshold [rad/s] and ``"stick-slip"``, ``"peaks"``
        or ``"none"`` (no cycle at all).
    """
    from scipy.signal import find_peaks

    from drillid.data.preprocess import dominant_period

    time = frame["time_s"].to_numpy(dtype=float)
    speed = frame["bit_speed_rad_s"].to_numpy(dtype=float)
    torque = frame["torque_on_bit_Nm"].to_numpy(dtype=float)
    phases = segment_phases(speed, threshold_rad_s, time=time)
    threshold = float(phases.threshold_rad_s)
    cycles = segment_cycles(time, speed, phases)
    columns = [*CYCLE_STATISTICS, *SPEED_STATISTICS]
    if len(cycles):
        table = cycles.copy()
        rows = {name: [] for name in ("gamma", "torque_stick_onset_Nm", "torque_slip_top_Nm",
                                      "min_speed_rad_s")}
        for row in cycles.itertuples():
            slip = slice(row.start_index, row.stick_index)
            whole = slice(row.start_index, row.stop_index)
            lowest = float(np.min(speed[whole]))
            rows["gamma"].append((row.peak_speed_rad_s - lowest) / (2 * omega_rad_s))
            rows["torque_stick_onset_Nm"].append(stick_onset_torque(
                time, speed, torque, row.start_index, row.stick_index + 1, threshold))
            rows["torque_slip_top_Nm"].append(
                float(torque[row.start_index + int(np.argmax(speed[slip]))]))
            rows["min_speed_rad_s"].append(lowest)
        for name, values in rows.items():
            table[name] = values
        return table, threshold, "stick-slip"
    if bool(np.any(phases.stick)):
        return pd.DataFrame(columns=columns), threshold, "none"
    rate = 1.0 / float(np.median(np.diff(time))) if time.size > 1 else 1.0
    period = dominant_period(speed, rate)
    spread = float(np.ptp(speed)) if speed.size else 0.0
    if not (math.isfinite(period) and spread > 1e-3 * omega_rad_s):
        return pd.DataFrame(columns=columns), threshold, "none"
    peaks, _ = find_peaks(speed, distance=max(1, int(0.5 * period * rate)),
                          prominence=spread / 3.0)
    rows_list = []
    for first, last in zip(peaks[:-1], peaks[1:], strict=True):
        low = first + int(np.argmin(speed[first:last + 1]))
        cycle_period = float(time[last] - time[first])
        rows_list.append({
            "period_s": cycle_period, "stick_s": 0.0, "slip_s": cycle_period,
            "gamma": (float(speed[first]) - float(speed[low])) / (2 * omega_rad_s),
            "torque_stick_onset_Nm": float(torque[low]),
            "torque_slip_top_Nm": float(torque[first]),
            "peak_speed_rad_s": float(speed[first]), "min_speed_rad_s": float(speed[low]),
        })
    return pd.DataFrame(rows_list, columns=columns), threshold, "peaks"


def record_cycle_statistics(frame: pd.DataFrame, omega_rad_s: float, *,
                            threshold_rad_s: float | None = None) -> dict[str, float]:
    """Means over the record's cycles (:func:`record_cycles`) of :data:`CYCLE_STATISTICS` and
    :data:`SPEED_STATISTICS`, with ``n_cycles`` and ``stick_threshold_rad_s``; NaN where the
    record has fewer than :data:`MIN_CYCLES` cycles."""
    table, threshold, _ = record_cycles(frame, omega_rad_s, threshold_rad_s=threshold_rad_s)
    out: dict[str, float] = {}
    for name in (*CYCLE_STATISTICS, *SPEED_STATISTICS):
        values = (table[name].to_numpy(dtype=float) if len(table) >= MIN_CYCLES
                  else np.zeros(0))
        values = values[np.isfinite(values)]
        out[name] = float(np.mean(values)) if values.size else math.nan
    return out | {"n_cycles": float(len(table)), "stick_threshold_rad_s": threshold}


#: Bit speed at which the torque "when the bit stops" is read [rad/s] (or the stick threshold
#: when that is higher): the paper's section 3 quotes the field torque "when the bit speed is
#: close to 1 rad/s". At the stick onset itself the torque falls by thousands of N m within
#: 0.1 s (the law lets go and the string unloads), so its value there depends on the sampling
#: and the smoothing; at 1 rad/s the law still sets it.
STICK_APPROACH_RAD_S = 1.0


def stick_onset_torque(time: np.ndarray, speed: np.ndarray, torque: np.ndarray,
                       start: int, stop: int, threshold_rad_s: float) -> float:
    """Torque when the decelerating bit last passes :data:`STICK_APPROACH_RAD_S` (or the stick
    threshold, if higher) before stick, linearly interpolated; samples ``start:stop`` are the
    slip phase. NaN when the slip never reaches that speed."""
    level = max(STICK_APPROACH_RAD_S, float(threshold_rad_s))
    magnitude = np.abs(speed[start:stop])
    down = np.flatnonzero((magnitude[:-1] >= level) & (magnitude[1:] < level))
    if down.size == 0:
        return math.nan
    i = start + int(down[-1])
    before, after = abs(float(speed[i])), abs(float(speed[i + 1]))
    fraction = (before - level) / (before - after)
    return float((1.0 - fraction) * torque[i] + fraction * torque[i + 1])


def _crossings(time: np.ndarray, values: np.ndarray, level: float,
               rising: bool) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolated times where ``values`` crosses ``level`` (up or down), and the
    index of the sample before each crossing plus the fraction of the interval."""
    above = values >= level
    change = (~above[:-1] & above[1:]) if rising else (above[:-1] & ~above[1:])
    index = np.flatnonzero(change)
    low, high = values[index], values[index + 1]
    fraction = (level - low) / (high - low)
    return time[index] + fraction * (time[index + 1] - time[index]), index + fraction


def _at(values: np.ndarray, position: float) -> float:
    """``values`` linearly interpolated at a fractional sample position."""
    index = min(int(position), values.size - 2)
    fraction = position - index
    return float((1.0 - fraction) * values[index] + fraction * values[index + 1])


def _peak(values: np.ndarray, index: int) -> tuple[float, float]:
    """Value and fractional position of the parabola through a sample maximum and its two
    neighbours (a sampled maximum moves in jumps of one sample; the parabola's does not)."""
    if index <= 0 or index >= values.size - 1:
        return float(values[index]), float(index)
    left, centre, right = values[index - 1], values[index], values[index + 1]
    curvature = left - 2.0 * centre + right
    if curvature >= 0.0:
        return float(centre), float(index)
    offset = 0.5 * (left - right) / curvature
    return float(centre - 0.25 * (left - right) * offset), index + offset


def trace_statistics(
    time: np.ndarray,
    speed: np.ndarray,
    torque: np.ndarray,
    omega_rad_s: float,
    threshold_rad_s: float,
) -> dict[str, float]:
    """Cycle statistics (:data:`CYCLE_STATISTICS`) of a noiseless trace, e.g. a simulation.

    The statistics mean the same as :meth:`CycleTargets.from_record`'s, but every time is a
    linearly interpolated threshold crossing and every peak a parabola's vertex, so that they
    move continuously with the model's parameters: a fit that differences them needs that
    (sample-index durations of a periodic simulation move in jumps of one output interval).

    A cycle runs from a slip onset (``|speed|`` rising through the threshold) to the next.
    Without stick (the bit never drops below the threshold) a cycle runs from one speed
    maximum to the next, ``stick_s`` is 0 and ``torque_stick_onset_Nm`` is the torque at the
    lowest speed: the limits the stick-slip values approach as the stick shrinks to nothing,
    so the statistics stay continuous where the regime changes.

    Parameters
    ----------
    time, speed, torque
        Samples of a steady-state window [s, rad/s, N m].
    omega_rad_s
        Top speed (for gamma).
    threshold_rad_s
        Stick threshold (the record's, for a model compared with a record).

    Returns
    -------
    dict
        Name -> mean over the complete cycles (:data:`CYCLE_STATISTICS` and
        :data:`SPEED_STATISTICS`), plus ``n_cycles``; every statistic is NaN when the trace
        holds no complete cycle (a steady rotation).
    """
    time = np.asarray(time, dtype=float)
    speed = np.asarray(speed, dtype=float)
    torque = np.asarray(torque, dtype=float)
    magnitude = np.abs(speed)
    nan = dict.fromkeys((*CYCLE_STATISTICS, *SPEED_STATISTICS), math.nan) | {"n_cycles": 0.0}
    if time.size < 3:
        return nan
    slip_times, slip_positions = _crossings(time, magnitude, threshold_rad_s, rising=True)
    stick_times, stick_positions = _crossings(time, magnitude, threshold_rad_s, rising=False)
    rows: list[dict[str, float]] = []
    if slip_times.size >= 2 and stick_times.size:
        for k in range(slip_times.size - 1):
            start, stop = slip_times[k], slip_times[k + 1]
            inside = np.flatnonzero((stick_times > start) & (stick_times < stop))
            if inside.size == 0:
                continue
            stick_at = stick_times[inside[0]]
            first = int(math.ceil(slip_positions[k]))
            last = int(math.floor(slip_positions[k + 1])) + 1
            peak_index = first + int(np.argmax(speed[first:last]))
            peak, peak_position = _peak(speed, peak_index)
            rows.append({
                "period_s": stop - start, "slip_s": stick_at - start, "stick_s": stop - stick_at,
                "gamma": (peak - float(np.min(speed[first:last]))) / (2.0 * omega_rad_s),
                "torque_stick_onset_Nm": stick_onset_torque(
                    time, speed, torque, first, int(stick_positions[inside[0]]) + 2,
                    threshold_rad_s),
                "torque_slip_top_Nm": _at(torque, peak_position),
                "peak_speed_rad_s": peak, "min_speed_rad_s": float(np.min(speed[first:last])),
            })
    elif stick_times.size == 0 and slip_times.size == 0:
        from scipy.signal import find_peaks

        # The cycle's maxima, not every wiggle a varying drive or eta adds near a peak: above
        # the top speed and standing out by a third of the speed's range, as record_cycles
        # finds a record's.
        spread = float(np.ptp(speed))
        maxima, _ = find_peaks(speed, height=omega_rad_s, prominence=max(spread / 3.0, 1e-12))
        if maxima.size >= 2 and spread > 1e-3 * omega_rad_s:
            peaks = [_peak(speed, int(i)) for i in maxima]
            for (peak, position), (_, next_position) in zip(peaks[:-1], peaks[1:], strict=True):
                first, last = int(position), int(next_position) + 1
                low_index = first + int(np.argmin(speed[first:last]))
                period = _at(time, next_position) - _at(time, position)
                rows.append({
                    "period_s": period, "slip_s": period, "stick_s": 0.0,
                    "gamma": (peak - float(speed[low_index])) / (2.0 * omega_rad_s),
                    "torque_stick_onset_Nm": float(torque[low_index]),
                    "torque_slip_top_Nm": _at(torque, position),
                    "peak_speed_rad_s": peak, "min_speed_rad_s": float(speed[low_index]),
                })
    if not rows:
        return nan
    table = pd.DataFrame(rows)
    return {name: float(table[name].mean()) for name in (*CYCLE_STATISTICS, *SPEED_STATISTICS)
            } | {"n_cycles": float(len(rows))}
