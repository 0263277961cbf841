"""The robust-speed notebook runs at its testing size and its .ipynb matches the script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jupytext

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "docs" / "notebooks" / "robust_speed.py"


def test_notebook_runs_at_testing_size(tmp_path):
    environment = dict(os.environ, DRILLID_NOTEBOOK_TESTING="1", DRILLID_ROOT=str(ROOT),
                       DRILLID_NOTEBOOK_OUT=str(tmp_path), MPLBACKEND="Agg")
    completed = subprocess.run([sys.executable, str(SCRIPT)], cwd=tmp_path, env=environment,
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "realizations" in completed.stdout
    assert (tmp_path / "risk_curve.png").stat().st_size > 10_000


def test_rendered_notebook_is_in_sync_with_the_script():
    script = jupytext.read(SCRIPT)
    rendered = jupytext.read(SCRIPT.with_suffix(".ipynb"))
    assert [c.source for c in script.cells] == [c.source for c in rendered.cells], (
        "docs/notebooks/robust_speed.ipynb is stale: run "
        "`jupytext --to ipynb docs/notebooks/robust_speed.py`"
    )
