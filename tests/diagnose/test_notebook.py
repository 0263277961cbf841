"""The discrepancy notebook runs at a small size and its .ipynb is in sync with the script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "docs" / "notebooks" / "discrepancy_story.py"
NOTEBOOK = SCRIPT.with_suffix(".ipynb")


@pytest.mark.slow
def test_notebook_script_runs_small(tmp_path: Path) -> None:
    env = {**os.environ, "DRILLID_NOTEBOOK_TESTING": "1", "DRILLID_REPOSITORY": str(ROOT),
           "DRILLID_NOTEBOOK_OUT": str(tmp_path / "out"), "MPLBACKEND": "Agg"}
    completed = subprocess.run([sys.executable, str(SCRIPT)], cwd=tmp_path, env=env,
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "verdict:" in completed.stdout
    assert (tmp_path / "out" / "residual_maps.png").stat().st_size > 10_000
    assert (tmp_path / "out" / "error_by_version.png").stat().st_size > 5_000


def test_ipynb_matches_the_script() -> None:
    jupytext = pytest.importorskip("jupytext")
    script = jupytext.read(SCRIPT)
    notebook = jupytext.read(NOTEBOOK)
    assert [c.source for c in script.cells] == [c.source for c in notebook.cells], (
        "docs/notebooks/discrepancy_story.ipynb is out of date; run "
        "`jupytext --to ipynb docs/notebooks/discrepancy_story.py`"
    )
    assert [c.cell_type for c in script.cells] == [c.cell_type for c in notebook.cells]
