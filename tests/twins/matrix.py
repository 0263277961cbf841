"""The conventions matrix: drillid's default calibration on records it did not make.

Each *cell* is a record of the independent generator (:mod:`tests.twins.generator`) with one
set of sensor conventions: smoothing {none, 0.1-s moving average, 2-Hz low-pass}, sample rate
{50, 200 Hz}, length {300, 600, 1200 s}, torque noise {30, 60, 120 N m}, speed noise {0.01,
0.03, 0.1 rad/s}, regime {the paper's law (no full stick), a velocity-weakening law with full
stick}. Not every product: a base cell per regime (no smoothing, 50 Hz, 600 s, 60 N m,
0.03 rad/s), every other level of every factor changed one at a time from it, and the corner
"no smoothing + short + noisy" (300 s, 120 N m, 0.1 rad/s).

In every cell :func:`drillid.identify.calibration.calibrate_file` runs on its defaults (what
``drillid calibrate DATA`` does) and is scored against the truth the generator hid, with this
module's own numpy (nothing of drillid's fitting code):

* the law curve error: the largest relative difference of the fitted and the true torque on
  both branches, at accelerations -2, -0.5, 0, 0.5 and 2 rad/s^2, over the record's slip
  speeds (the 1st to the 99th percentile of the true speed where the bit slips);
* eta's PSD slope against the true -3.13 (with its standard error);
* the white torque-noise floor against the generator's torque noise (before any smoothing).

Targets (issue "Identification that holds on records drillid did not make"): curve error
<= 1 % (1.5 % with full stick), slope within 0.3 of the truth (or, on records too short for
that, the 95 % interval covering the truth in >= 90 % of seeds), noise floor within 25 %.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tests.twins.generator import PAPER_PSD, TwinSpec, law_torque, make_record, write_record

#: Accelerations of the law curve error [rad/s^2].
CURVE_ACCELERATIONS = (-2.0, -0.5, 0.0, 0.5, 2.0)
#: Targets of the issue.
CURVE_TARGET = {"paper": 0.01, "full_stick": 0.015}
SLOPE_TARGET = 0.3
FLOOR_TARGET = 0.25
#: The base cell's conventions.
BASE = {"smoothing": "none", "sample_rate_hz": 50.0, "duration_s": 600.0,
        "torque_noise_Nm": 60.0, "speed_noise_rad_s": 0.03}
#: The other level of every factor, changed one at a time from the base.
LEVELS = {
    "smoothing": ("moving_average", "lowpass"),
    "sample_rate_hz": (200.0,),
    "duration_s": (300.0, 1200.0),
    "torque_noise_Nm": (30.0, 120.0),
    "speed_noise_rad_s": (0.01, 0.1),
}
#: The corner: no smoothing, short, noisy.
CORNER = {"smoothing": "none", "duration_s": 300.0, "torque_noise_Nm": 120.0,
          "speed_noise_rad_s": 0.1}
REGIMES = ("paper", "full_stick")


@dataclass(frozen=True)
class Cell:
    """One record's conventions (a name and the generator's spec)."""

    name: str
    spec: TwinSpec


def cells(regimes: Iterable[str] = REGIMES, seed: int = 1) -> list[Cell]:
    """The matrix of the module docstring, base cell first in each regime."""
    out = []
    for regime in regimes:
        base = TwinSpec(regime=regime, seed=seed, **BASE)
        out.append(Cell(f"{regime}: base", base))
        for factor, levels in LEVELS.items():
            for level in levels:
                out.append(Cell(f"{regime}: {factor} = {level:g}" if isinstance(level, float)
                                else f"{regime}: {factor} = {level}",
                                replace(base, **{factor: level})))
        out.append(Cell(f"{regime}: corner (none, 300 s, 120 N m, 0.1 rad/s)",
                        replace(base, **CORNER)))
    return out


#: The compact design: every level of every factor in three cells per regime, the first the
#: corner (no smoothing, short, noisy).
COMPACT = (
    {"smoothing": "none", "sample_rate_hz": 50.0, "duration_s": 300.0,
     "torque_noise_Nm": 120.0, "speed_noise_rad_s": 0.1},
    {"smoothing": "moving_average", "sample_rate_hz": 200.0, "duration_s": 600.0,
     "torque_noise_Nm": 30.0, "speed_noise_rad_s": 0.01},
    {"smoothing": "lowpass", "sample_rate_hz": 50.0, "duration_s": 1200.0,
     "torque_noise_Nm": 60.0, "speed_noise_rad_s": 0.03},
)


def compact_cells(regimes: Iterable[str] = REGIMES, seed: int = 1) -> list[Cell]:
    """The base cell and the three :data:`COMPACT` cells of each regime."""
    out = []
    for regime in regimes:
        base = TwinSpec(regime=regime, seed=seed, **BASE)
        out.append(Cell(f"{regime}: base", base))
        for changes in COMPACT:
            label = ", ".join(f"{v:g}" if isinstance(v, float) else str(v)
                              for v in changes.values())
            out.append(Cell(f"{regime}: {label}", replace(base, **changes)))
    return out


def curve_error(true: dict[str, float], fitted: dict[str, float],
                speeds: tuple[float, float], n: int = 200) -> tuple[float, float, float]:
    """Largest relative curve difference and where (acceleration, speed)."""
    w = np.linspace(*speeds, n)
    worst, where_a, where_w = 0.0, math.nan, math.nan
    for a in CURVE_ACCELERATIONS:
        reference = law_torque(w, np.full(n, a), true)
        other = law_torque(w, np.full(n, a), fitted)
        error = np.abs(other - reference) / np.abs(reference)
        k = int(np.argmax(error))
        if error[k] > worst:
            worst, where_a, where_w = float(error[k]), a, float(w[k])
    return worst, where_a, where_w


def slip_speeds(truth: Any) -> tuple[float, float]:
    """1st to 99th percentile of the true bit speed where the bit slips (> 0.1 rad/s)."""
    speed = truth.signals["bit_speed_rad_s"].to_numpy()
    slipping = speed[speed > 0.1]
    return float(np.percentile(slipping, 1)), float(np.percentile(slipping, 99))


def run_cell(cell: Cell, **calibrate_options: Any) -> dict[str, Any]:
    """Generate the cell's record, run the default calibration, score it (module docstring)."""
    from drillid.identify.calibration import calibrate_file

    started = time.perf_counter()
    frame, truth = make_record(cell.spec)
    generated = time.perf_counter() - started
    with tempfile.TemporaryDirectory() as folder:
        path = write_record(frame, Path(folder) / "record.csv")
        started = time.perf_counter()
        result = calibrate_file(path, min_cycles=0, **calibrate_options)
        calibrated = time.perf_counter() - started
    fit, psd_fit = result["fit"], result["psd_fit"]
    fitted = dict(fit.params_)
    error, at_a, at_w = curve_error(dict(truth.law), fitted, slip_speeds(truth))
    row: dict[str, Any] = {
        "cell": cell.name, "regime": cell.spec.regime, "curve_error": error,
        "true_noise_Nm": cell.spec.torque_noise_Nm,
        "curve_error_at": [at_a, at_w], "curve_target": CURVE_TARGET[cell.spec.regime],
        "window_s": fit.smoothing_.window_s, "beta2": fitted.get("beta2", math.nan),
        "fit_rmse_Nm": fit.fit_rmse_Nm_, "generate_s": generated, "calibrate_s": calibrated,
        "parameters": fitted,
    }
    true_slope = PAPER_PSD["a"]
    if psd_fit is None:
        row.update({"slope": math.nan, "slope_std_error": math.nan, "floor_Nm": math.nan,
                    "psd_error": result["psd_error"]})
    else:
        floor = psd_fit.noise_std_Nm_ or 0.0
        # The floor's interval from the PSD floor's own (the noise std goes as its root).
        relative = (0.5 * psd_fit.noise_psd_std_error_ / psd_fit.noise_psd_
                    if psd_fit.noise_psd_ > 0 else math.nan)
        row.update({"slope": psd_fit.params_["a"], "slope_std_error": psd_fit.std_errors_["a"],
                    "floor_Nm": floor, "floor_std_error_Nm": floor * relative,
                    "psd_band_hz": list(psd_fit.band_), "psd_r2": psd_fit.r2_loglog_})
    row["slope_error"] = row["slope"] - true_slope
    row["floor_error"] = row["floor_Nm"] / cell.spec.torque_noise_Nm - 1.0
    row["curve_ok"] = bool(error <= CURVE_TARGET[cell.spec.regime])
    row["slope_ok"] = bool(abs(row["slope_error"]) <= SLOPE_TARGET)
    # The fallback for records too short for 0.3: the 95 % interval holds the truth.
    row["slope_covers"] = bool(abs(row["slope_error"]) <= 1.96 * row["slope_std_error"])
    row["floor_ok"] = bool(abs(row["floor_error"]) <= FLOOR_TARGET)
    return row


def miss_reason(spec: TwinSpec, target: str) -> str | None:
    """Why the defaults miss ``target`` (``"curve"``, ``"slope"`` or ``"floor"``) on records of
    these conventions, where the miss was measured and its cause found; None otherwise."""
    lowpass = spec.smoothing == "lowpass"
    if spec.regime == "full_stick" and lowpass:
        return {
            "curve": "a 2-Hz low-pass smears every stick over tenths of a second: the low-speed "
            "end of the curve, seen only next to the sticks, is not in the samples",
            "slope": "the law's error next to the smeared sticks is read as eta",
            "floor": "the white floor is rolled off above the 2-Hz cut-off; what is left there is "
            "the law's error next to the smeared sticks, read as floor (too high)",
        }[target]
    if target == "floor" and spec.smoothing == "moving_average":
        return ("a 0.1-s moving average rolls the white floor off below the frequency where it "
                "rises above eta's tail: the floor left in the band is read low")
    if target == "curve" and spec.duration_s <= 300.0:
        return ("a short, noisy record holds few samples at the lowest slip speeds: the curve's "
                "low end is the law family's extrapolation" + (
                    ", with b2/b3 and b4/b5 trading off" if spec.regime == "full_stick" else ""))
    return None


def table(rows: list[dict[str, Any]]) -> list[str]:
    """The matrix as Markdown table lines."""
    lines = ["| cell | curve error | at (a, w) | window | beta2 | slope (true -3.13) | "
             "noise floor / true | met |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        met = "".join("y" if row[k] else "n" for k in ("curve_ok", "slope_ok", "floor_ok"))
        at = row["curve_error_at"]
        lines.append(
            f"| {row['cell']} | {100 * row['curve_error']:.2f} % | ({at[0]:g}, {at[1]:.3g}) | "
            f"{row['window_s']} | {row['beta2']:.3g} | {row['slope']:.2f} +/- "
            f"{row['slope_std_error']:.2f} | {1 + row['floor_error']:.2f} | {met} |")
    return lines


def main() -> None:  # pragma: no cover - a script for people
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--regime", choices=REGIMES, action="append")
    parser.add_argument("--only", default=None, help="substring of the cell names to run")
    parser.add_argument("--json", default=None)
    parser.add_argument("--seed", type=int, default=1)
    arguments = parser.parse_args()
    rows = []
    for cell in cells(arguments.regime or REGIMES, seed=arguments.seed):
        if arguments.only and arguments.only not in cell.name:
            continue
        row = run_cell(cell)
        rows.append(row)
        print(table([row])[-1], flush=True)
    print("\n".join(table(rows)))
    if arguments.json:
        Path(arguments.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":  # pragma: no cover
    main()
