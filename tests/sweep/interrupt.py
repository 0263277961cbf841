"""Kill a `drillid sweep` process mid-run and run the same command again (resume tests)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from drillid.sweep.store import ResultStore

REPOSITORY = Path(__file__).resolve().parents[2]


def sweep_command(out: Path, *options: str) -> list[str]:
    """``drillid sweep --out OUT OPTIONS`` with the console script of the tests' interpreter."""
    script = Path(sys.executable).with_name("drillid")
    return [str(script), "sweep", "--out", str(out), *options]


def _environment() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPOSITORY)}


def kill_once_stored(folder: Path, options: list[str], parts: int = 3) -> int:
    """Start the sweep, SIGKILL its process group once ``parts`` parts are stored; the rows
    stored then."""
    process = subprocess.Popen(sweep_command(folder, *options), cwd=REPOSITORY,
                               env=_environment(), start_new_session=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    store = ResultStore(folder)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if len(store.parts()) >= parts:
            break
        time.sleep(0.02)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    return len(store.table())


def run_sweep_command(folder: Path, options: list[str]) -> tuple[int, int]:
    """Run the sweep to the end; (realizations computed, realizations already stored)."""
    completed = subprocess.run(sweep_command(folder, *options), cwd=REPOSITORY,
                               env=_environment(), capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    computed, already = re.search(r"(\d+) realizations computed, (\d+) already stored",
                                  completed.stdout).groups()
    return int(computed), int(already)
