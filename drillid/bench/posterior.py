"""Benchmark POSTERIOR: the posterior's cost against the law fit, and its coverage on twins.

Timed in one run on the shipped field record (``field_data/synthetic_field_record.toml``, the
printed law's twin; its first 300 s):

* the law fit (:class:`~drillid.identify.lawfit.LawFit` on drillid's defaults), the unit;
* the Laplace approximation (500 draws and its PSIS check): target <= 2x the law fit;
* the ensemble sampler run until it has converged (R-hat <= 1.01 and at least 200 effective
  draws of every coordinate, both blocks): target <= 20x the law fit.

Coverage (inside a drillid checkout: the independent generator is test code): over seeded
300-s twins of drillid's generator and of the independent one
(:mod:`tests.identify.posterior_coverage`), the share whose 95 % posterior band (method
``auto``) holds the truth, for the law torque at 2, 5, 10 and 20 rad/s (zero acceleration)
and for the PSD slope; target 0.90-0.98 pooled. Full: 20 seeds of each generator (40 twins,
about half an hour); quick: 3 of each (indicative only, not judged). Quick shortens only the
coverage: its timing rows are the full measurement.
"""

from __future__ import annotations

import sys
import time as timer
from typing import Any

from drillid.errors import ConfigError
from drillid.resources import find_checkout

LAPLACE_TARGET = 2.0
SAMPLER_TARGET = 20.0
COVERAGE_RANGE = (0.90, 0.98)


def _coverage_module() -> Any:
    checkout = find_checkout()
    if checkout is None or not (checkout / "tests" / "identify" /
                                "posterior_coverage.py").is_file():
        raise ConfigError("the coverage rows need the independent twin generator of drillid's "
                          "tests: run the POSTERIOR case inside a drillid checkout")
    if str(checkout) not in sys.path:
        sys.path.insert(0, str(checkout))
    import tests.identify.posterior_coverage as coverage

    return coverage


def run(quick: bool = False, progress: Any = None) -> dict[str, Any]:
    from drillid.data import load_measurements
    from drillid.identify.calibration import calibrate_file
    from drillid.identify.lawfit import LawFit
    from drillid.identify.posterior import Posterior
    from drillid.resources import FIELD_RECORD, resource_path

    say = progress or (lambda message: None)
    path = resource_path(FIELD_RECORD)
    record = load_measurements(path, min_cycles=0, time_window=(0.0, 300.0))
    started = timer.perf_counter()
    LawFit().fit(record)
    fit_s = timer.perf_counter() - started
    result = calibrate_file(path, window=(0.0, 300.0), min_cycles=0)
    fit, psd = result["fit"], result["psd_fit"]
    Posterior(20, method="laplace").fit(fit, psd)  # imports (arviz) outside the timing
    started = timer.perf_counter()
    laplace = Posterior(500, method="laplace").fit(fit, psd)
    laplace_s = timer.perf_counter() - started
    started = timer.perf_counter()
    sampler = Posterior(500, method="emcee").fit(fit, psd)
    sampler_s = timer.perf_counter() - started
    ess = min(min(d["ess_bulk"].values()) for d in sampler.diagnostics_.values())
    r_hat = max(max(d["r_hat"].values()) for d in sampler.diagnostics_.values())
    rows = [
        {"metric": "law fit, 300 s at 50 Hz (the unit)", "value": fit_s, "unit": "s",
         "target": "-", "ok": None},
        {"metric": "Laplace, 500 draws with its PSIS check / law fit",
         "value": laplace_s / fit_s, "unit": "x", "target": f"<= {LAPLACE_TARGET:g}",
         "ok": laplace_s / fit_s <= LAPLACE_TARGET},
        {"metric": f"sampler to convergence (min bulk ESS {ess:.0f}, max R-hat {r_hat:.3f}) "
                   "/ law fit", "value": sampler_s / fit_s, "unit": "x",
         "target": f"<= {SAMPLER_TARGET:g}, converged",
         "ok": bool(sampler.converged_ and sampler_s / fit_s <= SAMPLER_TARGET)},
    ]
    coverage_rows: list[dict[str, Any]] = []
    coverage = None
    try:
        module = _coverage_module()
    except ConfigError as error:
        rows.append({"metric": "coverage", "value": str(error), "unit": "", "target": "-",
                     "ok": None})
    else:
        from tqdm import tqdm

        seeds = range(3) if quick else range(20)
        twins = [(source, seed) for source in ("drillid", "independent") for seed in seeds]
        for source, seed in tqdm(twins, desc="coverage twins", unit="twin", file=sys.stderr):
            row = module.coverage_row(seed, source, "auto")
            coverage_rows.append(row)
            say(f"coverage {source} seed {seed}: "
                + ", ".join(f"{q} {'in' if row[q] else 'OUT'}" for q in module.QUANTITIES))
        coverage = {source: module.coverage([r for r in coverage_rows if r["source"] == source])
                    for source in ("drillid", "independent")}
        pooled = module.coverage(coverage_rows)
        coverage["both"] = pooled
        low, high = COVERAGE_RANGE
        for quantity in (*module.QUANTITIES, "pooled"):
            judged = quantity == "pooled" and not quick
            rows.append({
                "metric": f"coverage of the 95 % band, {quantity} ({len(coverage_rows)} twins: "
                          f"drillid {coverage['drillid'][quantity]:.2f}, independent "
                          f"{coverage['independent'][quantity]:.2f})",
                "value": pooled[quantity], "unit": "",
                "target": f"{low:g}-{high:g}" if judged else "-",
                "ok": (low <= pooled[quantity] <= high) if judged else None})
    return {"case": "POSTERIOR", "law_fit_s": fit_s, "laplace_s": laplace_s,
            "sampler_s": sampler_s, "sampler_converged": sampler.converged_,
            "sampler_diagnostics": sampler.diagnostics_, "laplace_diagnostics":
            laplace.diagnostics_, "coverage": coverage,
            "coverage_rows": [{k: v for k, v in r.items()} for r in coverage_rows],
            "rows": rows}
