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
    Torque on bit at the first stick sample (the torque the string holds the stopped bit with).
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

__all__ = ["CYCLE_STATISTICS", "CycleStatistic", "CycleTargets", "MIN_CYCLES"]

#: name -> (unit, description) of every cycle statistic.
CYCLE_STATISTICS: dict[str, tuple[str, str]] = {
    "period_s": ("s", "mean stick-slip period"),
    "stick_s": ("s", "mean stick duration"),
    "slip_s": ("s", "mean slip duration"),
    "gamma": ("-", "severity (peak - lowest speed) / (2 Omega), Eq. 16"),
    "torque_stick_onset_Nm": ("N m", "torque on bit when the bit stops"),
    "torque_slip_top_Nm": ("N m", "torque on bit at the peak speed of a slip"),
}
#: Fewest complete cycles a record needs: one cycle has no spread to weight a fit with.
MIN_CYCLES = 2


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
    cycles
        Per-cycle table when made from a record (empty otherwise).
    """

    statistics: dict[str, CycleStatistic]
    omega_rad_s: float
    source: str = ""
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
        time = frame["time_s"].to_numpy(dtype=float)
        speed = frame["bit_speed_rad_s"].to_numpy(dtype=float)
        torque = frame["torque_on_bit_Nm"].to_numpy(dtype=float)
        omega = (float(np.mean(frame["top_speed_rad_s"].to_numpy(dtype=float)))
                 if omega_rad_s is None else float(omega_rad_s))
        phases = segment_phases(speed, threshold_rad_s, time=time)
        cycles = segment_cycles(time, speed, phases)
        if len(cycles) < MIN_CYCLES:
            raise DataError(
                f"the record has {len(cycles)} complete stick-slip cycle(s) (stick threshold "
                f"{phases.threshold_rad_s:.3g} rad/s); cycle statistics need at least "
                f"{MIN_CYCLES}, each from a slip onset to the next: use a longer record, or "
                "one where the bit sticks (a record without stick has no cycles to fit)"
            )
        table = cycles.copy()
        gammas, onset, top = [], [], []
        for row in cycles.itertuples():
            slip = slice(row.start_index, row.stick_index)
            whole = slice(row.start_index, row.stop_index)
            gammas.append((row.peak_speed_rad_s - float(np.min(speed[whole]))) / (2 * omega))
            onset.append(float(torque[row.stick_index]))
            top.append(float(torque[row.start_index + int(np.argmax(speed[slip]))]))
        table["gamma"] = gammas
        table["torque_stick_onset_Nm"] = onset
        table["torque_slip_top_Nm"] = top
        columns = {"period_s": "period_s", "stick_s": "stick_s", "slip_s": "slip_s",
                   "gamma": "gamma", "torque_stick_onset_Nm": "torque_stick_onset_Nm",
                   "torque_slip_top_Nm": "torque_slip_top_Nm"}
        statistics = {}
        for name, column in columns.items():
            values = table[column].to_numpy(dtype=float)
            spread = float(np.std(values, ddof=1))
            # Identical cycles (a noiseless periodic simulation) have no spread; one part in
            # 1e6 of the value keeps the weight finite without favouring any statistic.
            spread = max(spread, 1e-6 * max(abs(float(np.mean(values))), 1e-9))
            statistics[name] = CycleStatistic(float(np.mean(values)), spread, len(values),
                                              source or "record")
        return cls(statistics, omega, source, table)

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
            if name in ("omega_rad_s", "source"):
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
        return cls(statistics, float(omega), str(table.get("source", path)))

    def to_document(self) -> dict[str, Any]:
        cycles: dict[str, Any] = {"omega_rad_s": self.omega_rad_s, "source": self.source}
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
