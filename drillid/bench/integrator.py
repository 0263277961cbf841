"""Case B1: the compiled integrator on the paper's field string (issues 2 and 13).

Field string, 100 elements, m = 10 modes, top speed 12.6 rad/s, the paper's hysteretic law,
2000 s simulated, output at 50 Hz. Measured in one run, best of ``repeats`` on one core:

* the default scheme at the step chosen by accuracy (``dt = "auto"``,
  :func:`drillid.simulate.convergence.choose_step`, its check not timed: it is cached);
* the **independent reference** implemented in the benchmark itself: the paper's scheme at
  the paper's step written by hand in C (:mod:`drillid.bench.paper_loop`), the ratio of the two
  wall times being the speed-up target (>= 9x);
* drillid's own ``paper`` scheme (same numerics as the reference, through drillid's generated
  kernels and driver);
* compile time cold (empty cache) and cached, and each run's gamma and period against a
  converged reference (``paper`` at dt = 0.064 ms).

Quick: 200 s simulated, the timing rows not judged.
"""

from __future__ import annotations

import os
import tempfile
import time

from drillid.bench import judge_timing
from drillid.bench.paper_loop import run_paper_reference
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate import compiler
from drillid.simulate.convergence import DEFAULT_TOLERANCE, choose_step
from drillid.simulate.runner import Simulator
from drillid.simulate.schemes import DEFAULT_SCHEME

OMEGA = 12.6
TARGET_DEFAULT_S = 0.035
TARGET_PAPER_S = 1.0
TARGET_SPEEDUP = 9.0
TARGET_ACCURACY = DEFAULT_TOLERANCE


def _best_of(simulator: Simulator, duration: float, values, repeats: int):
    best = None
    for _ in range(repeats):
        result = simulator.run(OMEGA, duration, values)
        if best is None or result.wall_s < best.wall_s:
            best = result
    return best


def run(quick: bool = False) -> dict:
    duration = 200.0 if quick else 2000.0
    repeats = 2 if quick else 5
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    law, values = parameters.law, parameters.values

    # Cold compile: an empty cache folder and nothing loaded in this process.
    previous_cache = os.environ.get("DRILLID_CACHE_DIR")
    with tempfile.TemporaryDirectory() as empty:
        os.environ["DRILLID_CACHE_DIR"] = empty
        compiler.clear_loaded()
        started = time.perf_counter()
        Simulator(string, law).compiled  # noqa: B018 - builds the library
        cold = time.perf_counter() - started
        compiler.clear_loaded()
        started = time.perf_counter()
        Simulator(string, law).compiled  # noqa: B018 - loads it from the disk cache
        cached = time.perf_counter() - started
    if previous_cache is None:
        os.environ.pop("DRILLID_CACHE_DIR", None)
    else:
        os.environ["DRILLID_CACHE_DIR"] = previous_cache
    compiler.clear_loaded()

    reference = Simulator(string, law, scheme="paper", dt=0.064e-3).run(OMEGA, duration, values)
    reference_metrics = reference.metrics()
    choice = choose_step(string, law, values, [OMEGA])
    schemes = {}
    for name, dt in ((DEFAULT_SCHEME, choice.dt_s), ("paper", None)):
        simulator = Simulator(string, law, scheme=name, dt=dt)
        simulator.run(OMEGA, 10.0, values)  # compile and warm up outside the timing
        best = _best_of(simulator, duration, values, repeats)
        metrics = best.metrics()
        schemes[name] = {
            "dt_s": best.dt_s,
            "wall_s": best.wall_s,
            "ns_per_step": 1e9 * best.wall_s / best.stats["steps"],
            "evaluations_per_step": best.stats["evaluations_per_step"],
            "gamma": metrics.gamma,
            "period_s": metrics.period_s,
            "gamma_error": metrics.gamma / reference_metrics.gamma - 1,
            "period_error": metrics.period_s / reference_metrics.period_s - 1,
        }
    # The independent reference: the paper's scheme hand-written in C, best of `repeats`.
    run_paper_reference(string, values, OMEGA, 10.0)  # compile and warm up outside the timing
    independent = min((run_paper_reference(string, values, OMEGA, duration)
                       for _ in range(repeats)), key=lambda result: result.wall_s)
    independent_metrics = independent.metrics()
    schemes["reference (hand-written C, paper scheme)"] = {
        "dt_s": independent.dt_s, "wall_s": independent.wall_s,
        "ns_per_step": 1e9 * independent.wall_s / independent.steps,
        "evaluations_per_step": independent.evaluations_per_step,
        "gamma": independent_metrics.gamma, "period_s": independent_metrics.period_s,
        "gamma_error": independent_metrics.gamma / reference_metrics.gamma - 1,
        "period_error": independent_metrics.period_s / reference_metrics.period_s - 1,
    }
    default = schemes[DEFAULT_SCHEME]
    paper = schemes["paper"]
    speedup = independent.wall_s / default["wall_s"]
    scale = 2000.0 / duration  # targets are per 2000 s simulated
    rows = [
        judge_timing({"metric": f"{DEFAULT_SCHEME} (dt = {default['dt_s'] * 1e3:g} ms, auto) "
                                "wall per 2000 s", "value": default["wall_s"] * scale,
                      "unit": "s", "target": f"<= {TARGET_DEFAULT_S}",
                      "ok": default["wall_s"] * scale <= TARGET_DEFAULT_S}, quick),
        {"metric": "reference: paper scheme hand-written in C, wall per 2000 s",
         "value": independent.wall_s * scale, "unit": "s", "target": "-", "ok": None},
        judge_timing({"metric": "speed-up default / hand-written reference", "value": speedup,
                      "unit": "x", "target": f">= {TARGET_SPEEDUP:g}",
                      "ok": speedup >= TARGET_SPEEDUP}, quick),
        judge_timing({"metric": "drillid paper scheme wall per 2000 s",
                      "value": paper["wall_s"] * scale, "unit": "s",
                      "target": f"<= {TARGET_PAPER_S}",
                      "ok": paper["wall_s"] * scale <= TARGET_PAPER_S}, quick),
        {"metric": f"{DEFAULT_SCHEME} residual evaluations per step",
         "value": default["evaluations_per_step"], "unit": "-", "target": "-", "ok": None},
    ]
    for name, entry in schemes.items():
        for quantity in ("gamma", "period"):
            error = entry[f"{quantity}_error"]
            rows.append({"metric": f"{name} {quantity} vs reference", "value": 100 * error,
                         "unit": "%", "target": f"abs <= {100 * TARGET_ACCURACY}",
                         "ok": abs(error) <= TARGET_ACCURACY})
    rows += [
        {"metric": "compile, cold", "value": cold, "unit": "s", "target": "-", "ok": None},
        {"metric": "compile, cached", "value": cached, "unit": "s", "target": "-", "ok": None},
    ]
    return {
        "case": "B1",
        "description": "field string, 100 elements, 10 modes, 12.6 rad/s, paper law, "
                       f"{duration:g} s, 50 Hz output",
        "duration_s": duration,
        "reference": {"scheme": "paper", "dt_s": 0.064e-3, "gamma": reference_metrics.gamma,
                      "period_s": reference_metrics.period_s, "wall_s": reference.wall_s},
        "schemes": schemes,
        "step_choice": choice.to_dict(),
        "speedup_vs_reference": speedup,
        "compile_cold_s": cold,
        "compile_cached_s": cached,
        "rows": rows,
    }
