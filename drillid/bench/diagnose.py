"""Benchmark DIAGNOSE: diagnose 10 minutes of 50 Hz synthetic data against every candidate."""

from __future__ import annotations

import time as timer
from typing import Any

TARGET_S = 120.0


def run(quick: bool) -> dict[str, Any]:
    """Generate a 600-s record with hidden stiction (300 s when quick) and diagnose it."""
    from drillid import synth
    from drillid.diagnose.candidates import Diagnosis

    duration = 300.0 if quick else 600.0
    frame = synth.generate(hidden="stiction", duration=duration, seed=2018).frame
    started = timer.perf_counter()
    diagnosis = Diagnosis("paper").fit(frame)
    wall = timer.perf_counter() - started
    return {
        "duration_s": duration,
        "n_candidates": len(diagnosis.candidates_),
        "verdict": diagnosis.verdict_,
        "rows": [
            {"metric": f"diagnose wall time ({duration:g} s at 50 Hz, "
                       f"{len(diagnosis.candidates_)} candidates)",
             "value": wall, "unit": "s", "target": f"<= {TARGET_S:g}", "ok": wall <= TARGET_S},
            {"metric": "verdict is the hidden effect (stiction)", "value": diagnosis.verdict_,
             "unit": "", "target": "stiction", "ok": diagnosis.verdict_ == "stiction"},
        ],
    }
