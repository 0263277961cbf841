"""Benchmark LAWFIT: the law fit on 30 000 synthetic 50 Hz samples (target <= 10 s).

The record is a twin (:func:`drillid.synth.law_record`) made from the paper's
law with eta, sensor noise and window smoothing; the fit uses the default settings (4 starts
screened on a decimated subset, polished on all samples, HAC standard errors). Reported: the
wall time of ``fit``, the time inside Ipopt calls and the share of it spent evaluating the NLP
functions (the compiled-graph work), and the accuracy of the fitted law's torque curve
(:func:`drillid.bench.reference.law_curve_error`; single parameters are shown too, but they
trade off along directions the fit names, so the curve is what is asserted).
"""

from __future__ import annotations

import time
from typing import Any

from drillid.bench import judge_timing

TARGET_SECONDS = 10.0
N_SAMPLES = 30_000


def run(quick: bool = False) -> dict[str, Any]:
    """Run the case; ``quick`` uses 6000 samples (same code path)."""
    from drillid.bench.reference import law_curve_error
    from drillid.identify.lawfit import LawFit
    from drillid.model.law import BitRockLaw
    from drillid.synth import law_record

    law = BitRockLaw.named("paper")
    truth = law.parameters.defaults()
    n_samples = 6_000 if quick else N_SAMPLES
    # With stick phases and their margins about a third of the record is excluded; make the
    # fitted part 30 000 samples.
    frame = law_record(law, truth, duration=(1.5 * n_samples) / 50.0, seed=11)
    started = time.perf_counter()
    fit = LawFit(law).fit(frame)
    wall = time.perf_counter() - started
    used = fit.n_samples_used_
    relative = {name: abs(fit.params_[name] / truth[name] - 1.0) for name in fit.free_}
    curve_error = law_curve_error(truth, fit.params_)
    inside = fit.ipopt_seconds_ / wall
    rows = [
        {"metric": "fitted samples", "value": used, "unit": "samples",
         "target": f">= {n_samples}", "ok": used >= n_samples},
        judge_timing({"metric": "law fit wall time", "value": round(wall, 3), "unit": "s",
                      "target": f"<= {TARGET_SECONDS:g}", "ok": wall <= TARGET_SECONDS}, quick),
        {"metric": "share of wall time inside Ipopt calls", "value": round(inside, 3),
         "unit": "1", "target": ">= 0.5", "ok": inside >= 0.5},
        {"metric": "share of Ipopt time evaluating NLP functions",
         "value": round(fit.evaluation_seconds_ / max(fit.ipopt_seconds_, 1e-12), 3),
         "unit": "1", "target": "-", "ok": None},
        {"metric": "Ipopt status", "value": fit.ipopt_status_, "unit": "", "target":
         "Solve_Succeeded", "ok": fit.ipopt_status_ == "Solve_Succeeded"},
        {"metric": "law curve error, 1.5-25 rad/s, both branches", "value":
         round(100 * curve_error, 3), "unit": "%", "target": "<= 1", "ok": curve_error <= 0.01},
        # Single parameters trade off along directions the fit names (b0 against b0 b2, b4
        # against b5): their errors are shown, the curve is what is asserted.
        {"metric": "largest relative error of one parameter b0..b5, beta1", "value":
         round(max(v for k, v in relative.items() if k != "beta2"), 4), "unit": "1",
         "target": "-", "ok": None},
    ]
    return {"case": "LAWFIT", "n_samples": used, "wall_s": wall, "ipopt_s": fit.ipopt_seconds_,
            "evaluation_s": fit.evaluation_seconds_, "build_s": fit.build_seconds_,
            "iterations": [s["iterations"] for s in fit.starts_],
            "params": fit.params_, "truth": truth, "rows": rows}
