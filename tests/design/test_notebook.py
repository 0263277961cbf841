"""The robust-speed notebook runs from its own folder at its testing size; its .ipynb matches.

Jupyter starts a notebook's kernel in the notebook's folder, so the script is run with
``docs/notebooks`` as working folder and nothing but ``DRILLID_NOTEBOOK_TESTING`` set: it must
find the shipped string and parameters as package resources. Its testing run writes the figure
to a new temporary folder, which ``TMPDIR`` places in ``tmp_path``, so nothing lands in the
repository.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest

ROOT = Path(__file__).resolve().parents[2]
FOLDER = ROOT / "docs" / "notebooks"
SCRIPT = FOLDER / "robust_speed.py"
# Variables the notebooks once read; the run must not depend on them.
RETIRED = ("DRILLID_ROOT", "DRILLID_REPOSITORY", "DRILLID_NOTEBOOK_OUT")


def test_notebook_reads_one_environment_variable():
    source = SCRIPT.read_text()
    assert set(re.findall(r"environ(?:\.get)?\(\s*[\"'](\w+)", source)) == {
        "DRILLID_NOTEBOOK_TESTING"}
    assert "calibration/" not in source.replace("`calibration/`", "")


@pytest.mark.slow
def test_notebook_runs_from_its_folder_at_testing_size(tmp_path):
    environment = {k: v for k, v in os.environ.items() if k not in RETIRED}
    environment.update(DRILLID_NOTEBOOK_TESTING="1", TMPDIR=str(tmp_path), MPLBACKEND="Agg")
    before = sorted(FOLDER.iterdir())
    completed = subprocess.run([sys.executable, SCRIPT.name], cwd=FOLDER, env=environment,
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "realizations" in completed.stdout
    [figure] = tmp_path.glob("drillid-notebook-*/risk_curve.png")
    assert figure.stat().st_size > 10_000
    assert sorted(FOLDER.iterdir()) == before  # nothing written beside the notebook


def test_rendered_notebook_is_in_sync_with_the_script():
    script = jupytext.read(SCRIPT)
    rendered = jupytext.read(SCRIPT.with_suffix(".ipynb"))
    assert [c.source for c in script.cells] == [c.source for c in rendered.cells], (
        "docs/notebooks/robust_speed.ipynb is stale: run "
        "`jupytext --to ipynb docs/notebooks/robust_speed.py`"
    )
