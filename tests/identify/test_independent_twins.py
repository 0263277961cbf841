"""drillid's default calibration on records drillid did not make.

The records come from the independent generator (tests/twins: numpy and scipy, written from
the paper, sharing no code with drillid) with the conventions matrix's sensor conventions
(tests/twins/matrix.py scores them with its own numpy). The compact cells hold every level of
every factor (smoothing none / moving average / 2-Hz low-pass, 50 / 200 Hz, 300 / 600 /
1200 s, torque noise 30 / 60 / 120 N m, speed noise 0.01 / 0.03 / 0.1 rad/s) and the corner
(no smoothing, short, noisy); the full one-factor-at-a-time matrix is
``drillid identification-report`` (docs/identification.md).

Where a cell misses a target of the issue by a measured gap the defaults do not close, the
miss is listed in :data:`KNOWN_MISSES` with its reason and the test asserts it still misses: it
fails the day the gap closes, so the page and this file are updated with it.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest

from drillid.identify.lawfit import LawFit
from drillid.identify.psdfit import PSDFit
from tests.twins import TwinSpec, make_record
from tests.twins.matrix import (
    FLOOR_TARGET,
    SLOPE_TARGET,
    Cell,
    compact_cells,
    curve_error,
    miss_reason,
    run_cell,
    slip_speeds,
)

#: Targets each compact cell misses on the defaults, measured (docs/identification.md, "Where
#: it misses"; the reasons are :func:`tests.twins.matrix.miss_reason`); every other target of
#: every cell is met. A documented miss that is met fails the test too, so the page and this
#: table change with the code.
KNOWN_MISSES: dict[str, set[str]] = {
    "paper: none, 50, 300, 120, 0.1": {"curve"},
    "paper: moving_average, 200, 600, 30, 0.01": {"floor"},
    "full_stick: none, 50, 300, 120, 0.1": {"curve"},
    "full_stick: moving_average, 200, 600, 30, 0.01": {"floor"},
    "full_stick: lowpass, 50, 1200, 60, 0.03": {"curve", "slope", "floor"},
}


def test_every_documented_miss_has_its_measured_reason() -> None:
    cells = {cell.name: cell for cell in compact_cells()}
    for name, targets in KNOWN_MISSES.items():
        for target in targets:
            assert miss_reason(cells[name].spec, target), (name, target)


#: Rows of :func:`run_cell` on the defaults, by cell (one pytest process each; run_cell is
#: deterministic: the record is the generator's for the spec's seed, the calibration has no
#: randomness).
_DEFAULT_ROWS: dict[tuple[str, str], dict[str, Any]] = {}


def _default_row(cell: Cell) -> dict[str, Any]:
    """``run_cell(cell)`` with no options, computed once per process.

    The paper's base cell is calibrated on the defaults by the parametrized test and again by
    the turning-points test (its "with the turning points left out" half): the same record
    and the same call, so the second gets the first's row instead of a second calibration of
    a 600-s record. A copy, so a test adding keys does not change what the other sees.
    """
    key = (cell.name, repr(cell.spec))
    if key not in _DEFAULT_ROWS:
        _DEFAULT_ROWS[key] = run_cell(cell)
    return copy.deepcopy(_DEFAULT_ROWS[key])


def _met(row: dict) -> dict[str, bool]:
    short = row["duration_s"] <= 300.0
    return {
        "curve": row["curve_ok"],
        # The fallback for records too short for 0.3: the 95 % interval holds the truth.
        "slope": row["slope_ok"] or (short and row["slope_covers"]),
        "floor": row["floor_ok"],
    }


@pytest.mark.slow
@pytest.mark.parametrize("cell", compact_cells(), ids=lambda cell: cell.name)
def test_the_default_calibration_meets_the_targets_on_a_record_it_did_not_make(cell) -> None:
    row = _default_row(cell)
    row["duration_s"] = cell.spec.duration_s
    misses = KNOWN_MISSES.get(cell.name, {})
    met = _met(row)
    summary = {key: row[key] for key in ("curve_error", "curve_error_at", "slope",
                                         "slope_std_error", "floor_Nm", "window_s")}
    unexpected = [target for target, ok in met.items() if not ok and target not in misses]
    closed = [target for target, ok in met.items() if ok and target in misses]
    assert not unexpected, f"targets missed: {unexpected}; {summary}"
    assert not closed, (f"documented misses now met: {closed}; update KNOWN_MISSES and "
                        f"docs/identification.md; {summary}")


@pytest.mark.slow
def test_leaving_out_the_turning_points_is_what_frees_eta_from_the_laws_error() -> None:
    """The paper's law on the matrix's unsmoothed base record (docs/identification.md, "What
    each step removes"): with the turning points fitted, the law's switch follows the
    acceleration estimate's errors and the PSD fit reads them as eta (the slope far from
    -3.13, the floor pushed to zero); left out, the slope is within 0.3 and the curve within
    1 %. The default calibration, each way, as the page measures it."""
    base = next(cell for cell in compact_cells() if cell.name == "paper: base")
    with_step = _default_row(base)
    without = run_cell(base, fit_options={"mask_turning_points": False})
    assert abs(with_step["slope_error"]) <= SLOPE_TARGET, with_step["slope"]
    assert abs(without["slope_error"]) > SLOPE_TARGET, without["slope"]
    assert with_step["curve_ok"] and not without["curve_ok"], (with_step["curve_error"],
                                                               without["curve_error"])


@pytest.mark.slow
def test_the_smoothing_choice_does_not_soften_the_switch_on_full_stick() -> None:
    """Full stick, unsmoothed: every candidate window is judged on the samples none of them
    leaves out, so the window chosen does not win by a softened switch; the fitted beta2 is not
    below the truth (the record only says the switch is sharp) and the curve holds."""
    frame, truth = make_record(TwinSpec(regime="full_stick", seed=1))
    frame = frame[["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]]
    fit = LawFit().fit(frame)
    assert fit.params_["beta2"] >= truth.law["beta2"]
    assert curve_error(dict(truth.law), dict(fit.params_), slip_speeds(truth))[0] <= 0.015
    windows = {row["window_s"] for row in fit.smoothing_.candidates}
    assert len(windows) >= 3 and fit.smoothing_.window_s in windows


@pytest.mark.slow
def test_the_noise_floor_is_the_generators_on_an_unsmoothed_record() -> None:
    frame, truth = make_record(TwinSpec(regime="paper", seed=11, torque_noise_Nm=120.0))
    fit = LawFit().fit(frame[["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]])
    used = fit.data_.used
    psd = PSDFit().fit_series(fit.eta(), 50.0, valid=used, torque_law=fit.predict())
    assert math.isfinite(psd.noise_std_Nm_)
    assert abs(psd.noise_std_Nm_ / 120.0 - 1.0) <= FLOOR_TARGET
