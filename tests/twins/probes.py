"""Probes of the conventions matrix: one cell's law fit with one setting changed, or over seeds.

The numbers quoted for the matrix's misses (issue notes, docs/identification.md) that the
report does not print come from these runs::

    python -m tests.twins.probes window "full_stick: smoothing = moving_average"
    python -m tests.twins.probes margin "full_stick: smoothing = moving_average" 0.04,0.06
    python -m tests.twins.probes seeds "paper: base" 1,2,3,4,5,6,7

(from the checkout's root; a script for people, not a test).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from tests.twins import make_record
from tests.twins.matrix import Cell, cells, curve_error, run_cell, slip_speeds

CHANNELS = ["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]


def _cell(name: str) -> Cell:
    for cell in cells():
        if cell.name == name:
            return cell
    raise SystemExit(f"no cell {name!r}; cells: {[c.name for c in cells()]}")


def _law_fit_rows(cell: Cell, settings: list[dict]) -> None:
    from drillid.identify.lawfit import LawFit

    frame, truth = make_record(cell.spec)
    for options in settings:
        fit = LawFit(**options).fit(frame[CHANNELS])
        error, at_a, at_w = curve_error(dict(truth.law), dict(fit.params_), slip_speeds(truth))
        print(f"{cell.name} {options}: curve {100 * error:.2f} % at ({at_a:g}, {at_w:.2f}); "
              f"window {fit.smoothing_.window_s} s, margin {fit.data_.margin_s:.3g} s")


def main() -> None:  # pragma: no cover - a script for people
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("probe", choices=("window", "margin", "seeds"))
    parser.add_argument("cell")
    parser.add_argument("values", nargs="?", default="")
    args = parser.parse_args()
    cell = _cell(args.cell)
    if args.probe == "window":
        windows = [float(v) for v in args.values.split(",")] if args.values else [
            0.1, 0.2, 0.3, 0.5]
        _law_fit_rows(cell, [{"smoothing": "auto"}] + [{"smoothing": w} for w in windows])
    elif args.probe == "margin":
        _law_fit_rows(cell, [{"margin_s": float(v)} for v in args.values.split(",")])
    else:
        for seed in [int(v) for v in args.values.split(",")]:
            row = run_cell(Cell(cell.name, replace(cell.spec, seed=seed)))
            print(f"{cell.name} seed {seed}: curve {100 * row['curve_error']:.2f} %, slope "
                  f"{row['slope']:.2f} +/- {row['slope_std_error']:.2f}, floor / true "
                  f"{1 + row['floor_error']:.2f}")


if __name__ == "__main__":  # pragma: no cover
    main()
