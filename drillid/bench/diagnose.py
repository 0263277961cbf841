"""Benchmark DIAGNOSE: diagnose 10 minutes of 50 Hz synthetic data against every candidate.

The record is a 600-s, 50 Hz twin with hidden stiction (:func:`drillid.synth.generate`, seed
2018); :class:`~drillid.diagnose.candidates.Diagnosis` fits it as ``drillid diagnose`` does.
Its wall time is compared with B1's reference run measured in the same run (the paper's scheme
hand-written in C, 2000 s of the field string at 12.6 rad/s,
:func:`drillid.bench.paper_loop.reference_run_seconds`, timed before and after the diagnosis,
the faster kept): target <= 20x. Quick: a 300-s record, the timing rows not judged.
"""

from __future__ import annotations

import os
import time as timer
from typing import Any

from drillid.bench import judge_timing

TARGET_S = 120.0
#: Diagnosis wall time / B1's reference run.
TARGET_RATIO = 20.0


def run(quick: bool) -> dict[str, Any]:
    """Generate a 600-s record with hidden stiction (300 s when quick) and diagnose it."""
    from drillid import synth
    from drillid.bench.paper_loop import reference_run_seconds
    from drillid.diagnose.candidates import Diagnosis

    duration = 300.0 if quick else 600.0
    load_start = os.getloadavg()[0]
    reference_before = reference_run_seconds()
    frame = synth.generate(hidden="stiction", duration=duration, seed=2018).frame
    started = timer.perf_counter()
    diagnosis = Diagnosis("paper").fit(frame)
    wall = timer.perf_counter() - started
    reference_s = min(reference_before, reference_run_seconds())
    load_end = os.getloadavg()[0]
    ratio = wall / reference_s
    rows = [
        judge_timing({"metric": f"diagnose wall time ({duration:g} s at 50 Hz, "
                                f"{len(diagnosis.candidates_)} candidates)",
                      "value": wall, "unit": "s", "target": f"<= {TARGET_S:g}",
                      "ok": wall <= TARGET_S}, quick),
        {"metric": "B1's reference run (paper scheme hand-written in C, 2000 s), same run",
         "value": reference_s, "unit": "s", "target": "-", "ok": None},
        judge_timing({"metric": "diagnose / B1's reference run", "value": ratio, "unit": "x",
                      "target": f"<= {TARGET_RATIO:g}", "ok": ratio <= TARGET_RATIO}, quick),
        {"metric": "verdict is the hidden effect (stiction)", "value": diagnosis.verdict_,
         "unit": "", "target": "stiction", "ok": diagnosis.verdict_ == "stiction"},
        {"metric": "load average (start, end)", "value": f"{load_start:.1f},{load_end:.1f}",
         "unit": "-", "target": "-", "ok": None},
    ]
    return {
        "case": "DIAGNOSE",
        "duration_s": duration,
        "n_candidates": len(diagnosis.candidates_),
        "verdict": diagnosis.verdict_,
        "wall_s": wall,
        "reference_s": reference_s,
        "ratio_to_reference": ratio,
        "load_average": [load_start, load_end],
        "rows": rows,
        "description": __doc__.split("\n\n", 1)[1].strip() if __doc__ else "",
    }
