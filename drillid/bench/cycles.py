"""Benchmark CYCLES: cycle-level calibration of a 600-s record (targets <= 5 minutes, <= 60x).

The record is a twin made by the synthetic generator (:func:`drillid.synth.write_record`,
50 Hz, sensor noise, eta, 0.1 s smoothing) from :data:`STICKING_TRUTH`, a velocity-weakening
change of the paper's law whose bit fully sticks at 12.6 rad/s. ``calibrate --level cycles``
runs as a user runs it (law-level fit, then the cycle fit of b2, b3, b5 with the record's
smoothing declared), except that the cycle fit starts from :data:`WRONG_START`. Reported: the
wall time, the simulations it needed, and how close the answer's cycles and torque curve are to
the truth (the curve by :func:`drillid.bench.reference.law_curve_error`, numpy, both hysteresis
branches). The wall time is also compared with B1's reference run measured in the same run
(the paper's scheme hand-written in C, 2000 s of the field string at 12.6 rad/s,
:func:`drillid.bench.paper_loop.reference_run_seconds`, timed before and after the
calibration, the faster kept): target <= 60x. Quick: a 300-s record and two starts, the timing
rows not judged.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from drillid.bench import judge_timing

TARGET_SECONDS = 300.0
#: Calibration wall time / B1's reference run.
TARGET_RATIO = 60.0
#: The twin's law: the printed one with a speed-weakening part that peaks near 0.2 rad/s.
STICKING_TRUTH = {"b2": 2.0, "b3": 2.0, "b4": 0.3, "b5": 1.1}
#: Accuracy the field-cycles issue asks of a twin: cycles and torque curve within 3 %.
TARGET_ERROR = 0.03
#: Where the cycle fit starts: the law-level fit's values with these moved away from the truth
#: (the issue asks for recovery "from a start that is not the answer"; the law-level fit of a
#: record can already be close).
WRONG_START = {"b2": 1.4, "b3": 2.6, "b5": 1.3}


def run(quick: bool = False) -> dict[str, Any]:
    """Run the case; ``quick`` uses a 300-s record and two starts (same code path)."""
    from drillid.bench.paper_loop import reference_run_seconds
    from drillid.bench.reference import law_curve_error
    from drillid.identify.calibration import calibrate_cycles
    from drillid.model.law import BitRockLaw
    from drillid.resources import FIELD_STRING, resource_path
    from drillid.synth import write_record

    duration = 300.0 if quick else 600.0
    truth = BitRockLaw.named("paper").parameters.resolve(STICKING_TRUTH)
    load_start = os.getloadavg()[0]
    reference_before = reference_run_seconds()
    with tempfile.TemporaryDirectory(prefix="drillid-bench-cycles-") as folder:
        data, _ = write_record(Path(folder) / "twin.csv", None, law_values=STICKING_TRUTH,
                               duration=duration, seed=5)
        started = time.perf_counter()
        result = calibrate_cycles(data, string=resource_path(FIELD_STRING),
                                  record_smoothing_s=0.1, cycle_starts=2 if quick else 6,
                                  start_values=WRONG_START)
        wall = time.perf_counter() - started
    reference_s = min(reference_before, reference_run_seconds())
    load_end = os.getloadavg()[0]
    ratio = wall / reference_s
    fit = result["cycle_fit"]
    cycle_errors = {name: abs(fit.cycles_model_[name] / value - 1)
                    for name, value in fit.cycles_measured_.items()}
    worst = max(cycle_errors, key=cycle_errors.get)
    curve = law_curve_error(truth, fit.params_)
    start_curve = law_curve_error(truth, {**result["law_result"]["fit"].params_,
                                          **WRONG_START})
    rows = [
        judge_timing({"metric": "cycle calibration wall time (law fit + cycle fit, "
                                f"{len(WRONG_START)} free)", "value": round(wall, 1),
                      "unit": "s", "target": f"<= {TARGET_SECONDS:g}",
                      "ok": wall <= TARGET_SECONDS}, quick),
        {"metric": "B1's reference run (paper scheme hand-written in C, 2000 s), same run",
         "value": reference_s, "unit": "s", "target": "-", "ok": None},
        judge_timing({"metric": "calibrate --level cycles / B1's reference run", "value": ratio,
                      "unit": "x", "target": f"<= {TARGET_RATIO:g}",
                      "ok": ratio <= TARGET_RATIO}, quick),
        {"metric": "simulations", "value": fit.n_simulations_, "unit": "runs", "target": "-",
         "ok": None},
        {"metric": "largest cycle statistic error against the record", "value":
         round(100 * cycle_errors[worst], 2), "unit": f"% ({worst})",
         "target": f"<= {100 * TARGET_ERROR:g}", "ok": cycle_errors[worst] <= TARGET_ERROR},
        {"metric": "law curve error against the truth, 1.5-25 rad/s, both branches", "value":
         round(100 * curve, 2), "unit": "%", "target": f"<= {100 * TARGET_ERROR:g}",
         "ok": curve <= TARGET_ERROR},
        {"metric": "law curve error of the start", "value":
         round(100 * start_curve, 2), "unit": "%", "target": "-", "ok": None},
        {"metric": "objective: start -> answer", "value":
         f"{fit.start_objective_:.4g} -> {fit.objective_:.4g}", "unit": "",
         "target": "answer < start", "ok": fit.objective_ < fit.start_objective_},
        {"metric": "load average (start, end)", "value": f"{load_start:.1f},{load_end:.1f}",
         "unit": "-", "target": "-", "ok": None},
    ]
    return {"case": "CYCLES", "wall_s": wall, "reference_s": reference_s,
            "ratio_to_reference": ratio, "load_average": [load_start, load_end],
            "simulations": fit.n_simulations_,
            "record_s": duration, "cycle_errors": cycle_errors, "curve_error": curve,
            "start_curve_error": start_curve, "values": fit.values_, "truth": STICKING_TRUTH,
            "ipopt_status": fit.ipopt_status_, "start": dict(fit.start_),
            "objective": fit.objective_, "start_objective": fit.start_objective_,
            "summary": result["summary"], "rows": rows,
            "description": __doc__.split("\n\n", 1)[1].strip() if __doc__ else ""}
