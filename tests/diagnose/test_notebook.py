"""The discrepancy notebook runs from its own folder at a small size; its .ipynb is in sync.

Jupyter starts a notebook's kernel in the notebook's folder, so the script is run with
``docs/notebooks`` as working folder and nothing but ``DRILLID_NOTEBOOK_TESTING`` set: it must
find the shipped record as a package resource. Its testing run writes the figures to a new
temporary folder, which ``TMPDIR`` places in ``tmp_path``, so nothing lands in the repository.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FOLDER = ROOT / "docs" / "notebooks"
SCRIPT = FOLDER / "discrepancy_story.py"
NOTEBOOK = SCRIPT.with_suffix(".ipynb")
# Variables the notebooks once read; the run must not depend on them.
RETIRED = ("DRILLID_ROOT", "DRILLID_REPOSITORY", "DRILLID_NOTEBOOK_OUT")


def test_notebook_reads_one_environment_variable() -> None:
    source = SCRIPT.read_text()
    assert set(re.findall(r"environ(?:\.get)?\(\s*[\"'](\w+)", source)) == {
        "DRILLID_NOTEBOOK_TESTING"}
    assert "field_data/" not in source.replace("`field_data/`", "")


@pytest.mark.slow
def test_notebook_script_runs_small_from_its_folder(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in RETIRED}
    env.update(DRILLID_NOTEBOOK_TESTING="1", TMPDIR=str(tmp_path), MPLBACKEND="Agg")
    before = sorted(FOLDER.iterdir())
    completed = subprocess.run([sys.executable, SCRIPT.name], cwd=FOLDER, env=env,
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "verdict:" in completed.stdout
    [out] = tmp_path.glob("drillid-notebook-*")
    assert (out / "residual_maps.png").stat().st_size > 10_000
    assert (out / "error_by_version.png").stat().st_size > 5_000
    assert sorted(FOLDER.iterdir()) == before  # nothing written beside the notebook


def test_ipynb_matches_the_script() -> None:
    jupytext = pytest.importorskip("jupytext")
    script = jupytext.read(SCRIPT)
    notebook = jupytext.read(NOTEBOOK)
    assert [c.source for c in script.cells] == [c.source for c in notebook.cells], (
        "docs/notebooks/discrepancy_story.ipynb is out of date; run "
        "`jupytext --to ipynb docs/notebooks/discrepancy_story.py`"
    )
    assert [c.cell_type for c in script.cells] == [c.cell_type for c in notebook.cells]
