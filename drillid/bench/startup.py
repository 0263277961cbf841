"""Benchmark STARTUP: how long a command takes before and around its work, against ``import
numpy``.

Each command runs as a user runs it, in a fresh interpreter (``python -c "from drillid.cli.main
import cli; cli()"``, what the ``drillid`` script does), best of a few repeats, and is compared
with ``python -c "import numpy"`` measured in the same run:

* ``drillid --help``: target <= 4x (it lists the commands from the command table and imports
  none of their modules);
* ``drillid simulate --omega 12.6 --duration 20``, end to end (its compiled kernel cached, as
  after the first run): target <= 8x.

The modules each command's module imports that are slow to import (plotting, statistics,
signal processing, dataframes, Dask) are listed: none, when every one is imported where it is
used.

Quick: two repeats instead of five, the two ratios not judged.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time as timer
from pathlib import Path
from typing import Any

from drillid.bench import judge_timing

HELP_TARGET = 4.0
SIMULATE_TARGET = 8.0
#: Slow to import (tenths of a second to seconds each), so imported where used.
DEFERRED = ("matplotlib", "dask", "scipy.stats", "scipy.signal", "pandas")
SIMULATE = ["simulate", "--omega", "12.6", "--duration", "20"]


def _best_wall(arguments: list[str], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = timer.perf_counter()
        subprocess.run(arguments, capture_output=True, check=True)
        best = min(best, timer.perf_counter() - started)
    return best


def _deferred_imports(module: str) -> list[str]:
    script = (f"import importlib, json, sys\nimportlib.import_module({module!r})\n"
              "print(json.dumps(sorted(sys.modules)))")
    output = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True).stdout
    loaded = json.loads(output.splitlines()[-1])
    return sorted({d for d in DEFERRED for m in loaded if m == d or m.startswith(d + ".")})


def _command_modules() -> list[str]:
    """The command modules, from the command line's own table, read in a fresh interpreter
    (the CLI sits above the benchmarks: it is measured from outside, as ``STUDY`` runs it)."""
    script = ("import json\nfrom drillid.cli.main import COMMANDS\n"
              "print(json.dumps(sorted({e.target.split(':')[0] for e in COMMANDS.values()})))")
    output = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True).stdout
    return json.loads(output.splitlines()[-1])


def run(quick: bool = False) -> dict[str, Any]:
    repeats = 2 if quick else 5
    drillid = [sys.executable, "-c", "from drillid.cli.main import cli; cli()"]
    with tempfile.TemporaryDirectory() as folder:
        # Once outside the timing: the compiled kernel and the step choice are cached after a
        # user's first run.
        subprocess.run(drillid + SIMULATE, capture_output=True, check=True, cwd=folder)
        numpy_s = _best_wall([sys.executable, "-c", "import numpy"], repeats)
        help_s = _best_wall(drillid + ["--help"], repeats)
        simulate_s = _best_wall(drillid + SIMULATE, repeats)
    imports = {module: _deferred_imports(module) for module in _command_modules()}
    help_ratio, simulate_ratio = help_s / numpy_s, simulate_s / numpy_s
    rows = [
        {"metric": "python -c 'import numpy'", "value": numpy_s, "unit": "s", "target": "-",
         "ok": None},
        judge_timing({"metric": "drillid --help / numpy import", "value": help_ratio,
                      "unit": "x", "target": f"<= {HELP_TARGET:g}",
                      "ok": help_ratio <= HELP_TARGET}, quick),
        judge_timing({"metric": "drillid simulate --omega 12.6 --duration 20, end to end / "
                                "numpy import", "value": simulate_ratio, "unit": "x",
                      "target": f"<= {SIMULATE_TARGET:g}",
                      "ok": simulate_ratio <= SIMULATE_TARGET}, quick),
    ]
    for module, loaded in imports.items():
        rows.append({"metric": f"{module} imports ({', '.join(DEFERRED)})",
                     "value": ", ".join(loaded) or "none", "unit": "", "target": "none",
                     "ok": not loaded})
    return {"case": "STARTUP", "numpy_s": numpy_s, "help_s": help_s,
            "simulate_s": simulate_s, "help_ratio": help_ratio,
            "simulate_ratio": simulate_ratio, "repeats": repeats,
            "deferred_imports": imports, "python": str(Path(sys.executable)), "rows": rows}
