"""Benchmark DISCOVER: the open-world discovery of a 600-s, 50-Hz record, against simulations.

The record is the shipped ``field_data/open_world_record.toml`` (an independent generator's
twin whose torque is modulated once per bit revolution, an effect no library effect holds). The
starting model (the paper's law) is fitted first, as ``drillid diagnose --law paper`` does,
outside the timing; then :class:`~drillid.diagnose.discovery.Discovery` runs on it (what
``--discover`` adds: the residual budget, the dependence search with its nulls, the sparse
regression, the noise model's refit) and is timed. Measured in the same run, the ratios:

* to the **hand-written reference**, the paper's scheme in C over 2000 s
  (:mod:`drillid.bench.paper_loop`, B1's reference and the unit of the user's-waits issue's
  ratios): target <= 40x;
* to drillid's own default simulation of 2000 s (the compiled exponential scheme): reported,
  without a target (it is some twenty times faster than the reference, so the same wait is
  some twenty times the ratio).

Quick: the record's first 300 s and 99 nulls and surrogates (indicative only).
"""

from __future__ import annotations

import time as timer
from typing import Any

from drillid.bench import judge_timing

TARGET_RATIO = 40.0
OMEGA = 12.6


def run(quick: bool = False) -> dict[str, Any]:
    from drillid.bench.paper_loop import run_paper_reference
    from drillid.data import load_measurements
    from drillid.diagnose.candidates import Diagnosis
    from drillid.diagnose.discovery import Discovery, judged_record, record_validity
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.resources import FIELD_STRING, OPEN_WORLD_RECORD, resource_path
    from drillid.simulate.runner import Simulator

    window = (0.0, 300.0) if quick else None
    record = load_measurements(resource_path(OPEN_WORLD_RECORD), nan_policy="mask",
                               min_cycles=0, time_window=window)
    started = timer.perf_counter()
    diagnosis = Diagnosis("paper", effects=[]).fit(record)
    baseline_s = timer.perf_counter() - started
    nulls = 99 if quick else 199
    started = timer.perf_counter()
    discovery = Discovery(n_null=nulls, n_surrogates=nulls).fit(
        judged_record(diagnosis), record.frame, diagnosis.law_,
        diagnosis.baseline_["parameters"], valid=record_validity(record))
    discover_s = timer.perf_counter() - started

    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.paper()
    run_paper_reference(string, parameters.values, OMEGA, 10.0)  # compile and warm up
    reference_s = min(run_paper_reference(string, parameters.values, OMEGA, 2000.0).wall_s
                      for _ in range(3))
    simulator = Simulator(string, parameters.law)
    simulator.run(OMEGA, 10.0, parameters.values)  # compile and warm up
    simulation_s = min(simulator.run(OMEGA, 2000.0, parameters.values).wall_s
                       for _ in range(3))
    ratio = discover_s / reference_s
    first = discovery.findings_[0] if discovery.findings_ else None
    found = first is not None and (first.variable, first.kind) == ("bit_angle_rad", "order 1")
    rows = [
        {"metric": f"--discover wall time ({len(record.frame)} samples, {nulls} nulls)",
         "value": discover_s, "unit": "s", "target": "-", "ok": None},
        judge_timing({"metric": "ratio to the hand-written reference run (paper scheme in C, "
                                "2000 s)", "value": ratio, "unit": "x",
                      "target": f"<= {TARGET_RATIO:g}", "ok": ratio <= TARGET_RATIO}, quick),
        {"metric": "ratio to drillid's default simulation of 2000 s", "value":
         discover_s / simulation_s, "unit": "x", "target": "-", "ok": None},
        {"metric": "starting model's fit (diagnose's baseline, not timed above)",
         "value": baseline_s, "unit": "s", "target": "-", "ok": None},
        {"metric": "first finding is the hidden order-1 modulation of the bit angle",
         "value": f"{first.variable} ({first.kind})" if first else "none", "unit": "",
         "target": "bit_angle_rad (order 1)", "ok": found},
    ]
    return {"case": "DISCOVER", "record_s": float(record.frame["time_s"].iloc[-1]),
            "discover_s": discover_s, "reference_s": reference_s,
            "simulation_s": simulation_s, "ratio_to_reference": ratio,
            "findings": [f.to_dict() for f in discovery.findings_],
            "unexplained_fraction": discovery.budget_.unexplained_fraction, "rows": rows}
