"""Benchmarks run by ``drillid bench``: one module per case, registered in :data:`CASES`.

A case is a function ``run(quick: bool) -> dict`` returning JSON-ready results that include a
``"rows"`` list of ``{"metric", "value", "unit", "target", "ok"}`` for the table (``ok`` None
for a row without a target: the table says "-", not "met"). Ratios are computed between
numbers measured in the same run.
"""

#: case name -> "module:function"
CASES: dict[str, str] = {
    "B1": "drillid.bench.integrator:run",
    "B2": "drillid.bench.sweep:run",
    "B3": "drillid.bench.realization:run",
    "CYCLES": "drillid.bench.cycles:run",
    "DEFAULTS": "drillid.bench.defaults:run",
    "DIAGNOSE": "drillid.bench.diagnose:run",
    "DRIVE": "drillid.bench.top_drive:run",
    "LAWFIT": "drillid.bench.lawfit:run",
    "STARTUP": "drillid.bench.startup:run",
}
#: Cases run only when named (``--cases STUDY``): minutes of work, not part of the default set.
ON_REQUEST: dict[str, str] = {
    "DISCOVER": "drillid.bench.discover:run",
    "IDENTIFY": "drillid.bench.identify:run",
    "POSTERIOR": "drillid.bench.posterior:run",
    "STUDY": "drillid.bench.study:run",
}
