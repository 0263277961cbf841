"""Benchmark IDENTIFY: the default calibration on records drillid did not make.

The records come from the independent twin generator of drillid's tests (``tests/twins``:
numpy and scipy only, written from the paper, sharing no code with drillid) with the sensor
conventions of the conventions matrix (``tests/twins/matrix.py``): smoothing, sample rate,
length, torque and speed noise, the paper's law or a full-stick law. In every cell
``drillid calibrate``'s defaults run, and the fitted law curve, eta's PSD slope and the torque
noise floor are scored against the truth the generator hid, by the matrix module's own numpy.

The generator is test code, not shipped: the case runs inside a drillid checkout (it says so
elsewhere). ``drillid identification-report`` writes the matrix as docs/identification.md
(:func:`write_identification_page`): one row per cell with the law curve error, eta's PSD
slope with its standard error and the torque-noise floor against the truth, then what each
step of the preprocessing removes and the cells that miss, with the reason measured.
Quick: the compact cells (every level of every factor in three cells per regime, plus the
base cells) instead of one factor at a time.
"""

from __future__ import annotations

import logging
import math
import sys
import time as timer
from pathlib import Path
from typing import Any

from drillid.errors import ConfigError
from drillid.resources import find_checkout
from drillid.serialize import write_text_atomic

logger = logging.getLogger(__name__)

__all__ = ["matrix_module", "run", "run_matrix", "write_identification_page"]


def matrix_module() -> Any:
    """``tests.twins.matrix`` of the checkout holding the working folder.

    Raises
    ------
    ConfigError
        Outside a checkout (the independent generator is test code, not installed).
    """
    checkout = find_checkout()
    if checkout is None or not (checkout / "tests" / "twins" / "matrix.py").is_file():
        raise ConfigError(
            "the identification matrix needs the independent twin generator of drillid's "
            "tests (tests/twins, not installed with drillid): run it inside a drillid checkout")
    if str(checkout) not in sys.path:
        sys.path.insert(0, str(checkout))
    import tests.twins.matrix as matrix

    return matrix


def run_matrix(quick: bool = False, progress: Any = None) -> list[dict[str, Any]]:
    """Every cell's scores (``tests.twins.matrix.run_cell``); ``quick`` the compact cells.

    ``progress(row)`` is called after each cell.
    """
    matrix = matrix_module()
    rows = []
    for cell in (matrix.compact_cells() if quick else matrix.cells()):
        started = timer.perf_counter()
        row = matrix.run_cell(cell)
        row["wall_s"] = timer.perf_counter() - started
        rows.append(row)
        logger.info("identification matrix: %s done (%.0f s)", cell.name, row["wall_s"])
        if progress is not None:
            progress(row)
    return rows


def run(quick: bool = False) -> dict[str, Any]:
    """The case for ``drillid bench --cases IDENTIFY``: one row per cell and target."""
    matrix = matrix_module()
    cells = run_matrix(quick)
    rows = []
    for cell in cells:
        rows += [
            {"metric": f"{cell['cell']}: law curve error", "value": 100 * cell["curve_error"],
             "unit": "%", "target": f"<= {100 * cell['curve_target']:g}", "ok": cell["curve_ok"]},
            {"metric": f"{cell['cell']}: PSD slope - true", "value": cell["slope_error"],
             "unit": "", "target": f"abs <= {matrix.SLOPE_TARGET:g}", "ok": cell["slope_ok"]},
            {"metric": f"{cell['cell']}: noise floor / true - 1", "value": cell["floor_error"],
             "unit": "", "target": f"abs <= {matrix.FLOOR_TARGET:g}", "ok": cell["floor_ok"]},
        ]
    return {"case": "IDENTIFY", "description": (__doc__ or "").splitlines()[0],
            "cells": cells, "rows": rows}


def _row(cell: dict[str, Any]) -> str:
    at_a, at_w = cell["curve_error_at"]
    floor = cell["true_noise_Nm"]
    error = cell.get("floor_std_error_Nm", math.nan)
    floor_text = (f"{cell['floor_Nm']:.3g} +/- {error:.2g}" if math.isfinite(error)
                  else f"{cell['floor_Nm']:.3g}")
    met = " ".join(("curve" if cell["curve_ok"] else "~~curve~~",
                    "slope" if cell["slope_ok"] else ("(slope in 95 %)" if cell.get(
                        "slope_covers") else "~~slope~~"),
                    "floor" if cell["floor_ok"] else "~~floor~~"))
    window = cell["window_s"]
    return (f"| {cell['cell']} | {100 * cell['curve_error']:.2f} % "
            f"(<= {100 * cell['curve_target']:g}) | {at_a:g}, {at_w:.2f} | "
            f"{'none' if window is None else f'{window:.2g} s'} | {cell['slope']:.2f} +/- "
            f"{cell['slope_std_error']:.2f} | {floor_text} (true {floor:.3g}) | "
            f"{cell['calibrate_s']:.0f} s | {met} |")


def ablations(cells: list[dict[str, Any]], progress: Any = None) -> list[dict[str, Any]]:
    """The base cells run again with one preprocessing step undone.

    ``cells`` are the rows already run (the base cells are taken from them). Returns one dict
    per step and cell with the rows ``with`` and ``without`` the step.
    """
    import numpy as np

    from drillid.data.prepared import default_margin

    matrix = matrix_module()
    by_name = {row["cell"]: row for row in cells}
    bases = {cell.name: cell for cell in matrix.compact_cells() if cell.name.endswith("base")}
    out = []
    for name, cell in bases.items():
        if name not in by_name:
            continue
        frame, _ = matrix.make_record(cell.spec)
        speed = frame["bit_speed_rad_s"].to_numpy()
        # The margin of the rule for smoothed records (the torque left out, it is not told).
        margin = default_margin(np.nan_to_num(speed), cell.spec.sample_rate_hz)
        undone = {"turning points left out": {"mask_turning_points": False},
                  "two-sample stick margin": {"margin_s": margin}}
        for step, options in undone.items():
            row = matrix.run_cell(cell, fit_options=options)
            out.append({"step": step, "cell": name, "with": by_name[name], "without": row})
            if progress is not None:
                progress({**row, "cell": f"{name} without {step}", "wall_s": row["calibrate_s"]})
    return out


def _ablation_row(row: dict[str, Any]) -> str:
    with_step, without = row["with"], row["without"]
    return (f"| {row['step']} | {row['cell']} | {100 * with_step['curve_error']:.2f} % / "
            f"{100 * without['curve_error']:.2f} % | {with_step['slope']:.2f} / "
            f"{without['slope']:.2f} | {1 + with_step['floor_error']:.2f} / "
            f"{1 + without['floor_error']:.2f} |")


def write_identification_page(docs_dir: str | Path, quick: bool = False,
                              progress: Any = None) -> Path:
    """Run the matrix (``quick``: the compact cells) and write ``identification.md``."""
    matrix = matrix_module()
    started = timer.perf_counter()
    cells = run_matrix(quick, progress)
    seconds = timer.perf_counter() - started
    met = {key: sum(c[key] for c in cells) for key in ("curve_ok", "slope_ok", "floor_ok")}
    covered = sum(c["slope_ok"] or c.get("slope_covers", False) for c in cells)
    lines = [
        "# Identification on records drillid did not make", "",
        "Generated by `drillid identification-report" + (" --quick" if quick else "") + "` "
        f"({seconds / 60:.0f} min), inside a drillid checkout: the records come from the "
        "independent twin generator of the tests (`tests/twins`: numpy and scipy only, written "
        "from the paper, sharing no code with drillid; its own tests reproduce the paper's "
        "first natural frequencies and the converged gamma of 1.007 at 12.6 rad/s). In every "
        "cell `drillid calibrate` runs on its defaults, and `tests/twins/matrix.py` scores the "
        "result against the truth with its own numpy.", "",
        "Cells: " + ("the base cell of each regime and three cells that between them hold "
                     "every level of every factor, the first the corner (no smoothing, "
                     "300 s, 120 N m, 0.1 rad/s)" if quick else
                     "the base cell of each regime (no smoothing, 50 Hz, 600 s, 60 N m, "
                     "0.03 rad/s), every other level of every factor changed one at a time, "
                     "and the corner (no smoothing, 300 s, 120 N m, 0.1 rad/s)") + ". Regimes: "
        "the paper's printed law (the bit never fully sticks) and a velocity-weakening law of "
        "the same family whose bit sticks in every cycle (b2 = 150, b3 = 300, the rest the "
        "paper's; its hysteresis in slip is only 100-250 N m).", "",
        f"Targets: the law curve within {100 * matrix.CURVE_TARGET['paper']:g} % "
        f"({100 * matrix.CURVE_TARGET['full_stick']:g} % with full stick) on both branches at "
        "accelerations -2, -0.5, 0, 0.5, 2 rad/s^2 over the record's slip speeds (1st to 99th "
        f"percentile of the true speed where the bit slips); eta's PSD slope within "
        f"{matrix.SLOPE_TARGET:g} of the true -3.13 (or, where the record is too short for "
        "that, the truth inside the 95 % interval); the white torque-noise floor within "
        f"{100 * matrix.FLOOR_TARGET:g} % of the generator's noise (before any smoothing).", "",
        f"Met: the curve in {met['curve_ok']} of {len(cells)} cells, the slope in "
        f"{met['slope_ok']} ({covered} with the truth inside the 95 % interval), the floor in "
        f"{met['floor_ok']}.", "",
        "| cell | law curve error | at (a, w) | smoothing window | PSD slope | noise floor "
        "[N m] | calibrate | met |", "|---|---|---|---|---|---|---|---|",
        *[_row(c) for c in cells], "",
        "## What each step removes", "",
        "Each step's own cell run again with the step undone, the rest of the defaults kept "
        "(measured in the same run as the table above):", "",
        "| step | cell | curve error with / without | PSD slope with / without | "
        "floor / true with / without |", "|---|---|---|---|---|",
        *[_ablation_row(row) for row in ablations(cells, progress)], "",
        "- **Turning points left out** (`drillid.identify.preprocessing.turning_point_mask`): "
        "where the speed turns, the hysteresis switch flips while the acceleration is below what "
        "the record can tell from zero, and the string sets the torque. Fitted there, the switch "
        "follows the acceleration estimate's errors and the PSD fit reads the misfit as eta "
        "(`tests/identify/test_independent_twins.py` asserts the slope off by more than "
        f"{matrix.SLOPE_TARGET:g} without the step and within it with the step).",
        "- **A stick margin of two samples for unsmoothed records** "
        "(`drillid.data.prepared.default_margin`): a record whose torque noise is white from "
        "sample to sample was not smoothed before it was written, so no stick leaks into its "
        "neighbours; the low-speed end of the curve, which only the samples next to stick "
        "show, is then fitted rather than extrapolated. Undone: the margin of the rule for "
        "smoothed records.",
        "- **The smoothing window judged on the samples no candidate leaves out**: a window is "
        "not preferred for softening the switch where the others do not look "
        "(`tests/identify/test_independent_twins.py` on a full-stick cell: the fitted beta2 "
        "is not below the truth).",
        "- **A polish never ends worse than its start** (`drillid.identify.lawfit`): the "
        "screened optimum is kept when every polish of it ends higher "
        "(`tests/identify/test_lawfit.py`).", "",
    ]
    specs = {cell.name: cell.spec for cell in matrix.cells() + matrix.compact_cells()}
    misses = [c for c in cells if not (c["curve_ok"] and (c["slope_ok"] or c.get(
        "slope_covers")) and c["floor_ok"])]
    if misses:
        lines += ["## Where it misses", "",
                  "Measured in the table above; not reached by the defaults. Each miss with its "
                  "cause, where it was found (`tests/twins/matrix.py`, `miss_reason`):", ""]
        for cell in misses:
            spec = specs[cell["cell"]]
            what = []
            if not cell["curve_ok"]:
                at_a, at_w = cell["curve_error_at"]
                what.append((f"the curve is {100 * cell['curve_error']:.2f} % off at "
                             f"{at_w:.2f} rad/s, {at_a:g} rad/s^2", "curve"))
            if not (cell["slope_ok"] or cell.get("slope_covers")):
                what.append((f"the slope is {cell['slope']:.2f} +/- "
                             f"{cell['slope_std_error']:.2f}", "slope"))
            if not cell["floor_ok"]:
                what.append((f"the floor is {1 + cell['floor_error']:.2f} times the truth",
                             "floor"))
            lines.append(f"- {cell['cell']}: " + "; ".join(
                f"{text} ({matrix.miss_reason(spec, target) or 'cause not yet found'})"
                for text, target in what) + ".")
        lines.append("")
    page = write_text_atomic(Path(docs_dir) / "identification.md", "\n".join(lines))
    logger.info("wrote %s", page)
    return page
