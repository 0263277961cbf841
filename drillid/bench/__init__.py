"""Benchmarks run by ``drillid bench``: one module per case, registered in :data:`CASES`.

A case is a function ``run(quick: bool) -> dict`` returning JSON-ready results that include a
``"rows"`` list of ``{"metric", "value", "unit", "target", "ok"}`` for the table (``ok`` None
for a row without a target: the table says "-", not "met"). Ratios are computed between
numbers measured in the same run. A timing row of a ``--quick`` run is not judged
(:func:`judge_timing`): the quick sizes are smaller, so a target met there says nothing.
"""

from __future__ import annotations

from typing import Any

#: What the target cell of a timing row says in a quick run.
NOT_JUDGED_QUICK = "not judged: quick run"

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


def judge_timing(row: dict[str, Any], quick: bool) -> dict[str, Any]:
    """``row`` as it stands in a full run; in a quick run its verdict withheld.

    Parameters
    ----------
    row
        A table row whose ``ok`` compares a time (or a ratio of times) with its target.
    quick
        Whether the case ran at its quick size.

    Returns
    -------
    dict
        ``row`` unchanged when ``quick`` is false; otherwise a copy with ``ok`` None (the table
        says "-") and :data:`NOT_JUDGED_QUICK` after the target, in parentheses.
    """
    if not quick:
        return row
    return {**row, "ok": None, "target": f"{row['target']} ({NOT_JUDGED_QUICK})"}
