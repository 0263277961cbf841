"""Shared pytest fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def lab_data_dir() -> Path:
    """Folder of the real UFRJ lab-rig record (``../shared/data/lab_rig_real2018``).

    ``DRILLID_LAB_DATA`` overrides the location. Tests using it are skipped when it is absent,
    because the data is not part of the repository.
    """
    override = os.environ.get("DRILLID_LAB_DATA")
    folder = (
        Path(override)
        if override
        else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "lab_rig_real2018"
    )
    if not (folder / "lab_rig_175.csv").is_file():
        pytest.skip(f"real lab-rig data not found at {folder} (set DRILLID_LAB_DATA)")
    return folder
