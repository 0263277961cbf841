"""The whole diagnosis loop on the real UFRJ lab-rig record (skips when the data is absent)."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.reports.lab_diagnosis import run_lab_loop


@pytest.mark.slow
def test_lab_loop_runs_end_to_end_and_the_error_falls(lab_data_dir) -> None:
    record, auto, _ = run_lab_loop(lab_data_dir, quick=True)
    table = auto.table()
    assert len(table) >= 1
    assert np.all(np.isfinite(table["cv_rmse_Nm"]))
    # Torques of the rig are 0.5-4 N m: a base-law error of a few tenths of a N m.
    assert 0.05 < table["cv_rmse_Nm"].iloc[0] < 1.0
    # Every added effect lowered the cross-validated error (that is what "added" means).
    assert np.all(np.diff(table["cv_rmse_Nm"].to_numpy()) < 0)
    assert auto.steps_[0].diagnosis["model"]["law"] == "base"
