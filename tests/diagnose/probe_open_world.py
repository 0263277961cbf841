"""Probe (a script for people, not a test): why the WOB x speed twin's reference is the exact
form, not the record without the effect.

Diagnoses the open-world WOB x speed twin and its twin without the term (same seed, eta and
noise) with the turning points judged, adds the written effect and the exact form (the oracle
of :func:`tests.diagnose.open_world.register_oracles`), and prints for each model the share of
turning points among the judged samples, the residual RMS at the turning points (those the
calibration leaves out) and elsewhere, and the share of the added MSE each term removes
against both references::

    PYTHONPATH=. python tests/diagnose/probe_open_world.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.discovery import discover_diagnosis, write_effect
from drillid.model.effects import load_effect_file
from tests.diagnose.open_world import hidden_record, null_record, register_oracles


def turning_points(diagnosis: Diagnosis, frame) -> np.ndarray:
    """True at the judged samples the calibration would leave out as turning points."""
    masked = Diagnosis("paper", effects=[], mask_turning_points=True)
    keep = masked.prepare(frame, ["wob_N"]).used
    return ~keep[diagnosis.data_.used]


def rows(diagnosis: Diagnosis, at_turning: np.ndarray, label: str) -> None:
    print(f"{label}: turning points {at_turning.mean():.0%} of {at_turning.size} judged samples")
    for name, problem in diagnosis.problems_.items():
        residual = problem.measured - problem.predict(diagnosis.scores_[name].full.z)
        print(f"  {name:18s} RMS {np.sqrt(np.mean(residual**2)):6.1f} N m, at turning points "
              f"{np.sqrt(np.mean(residual[at_turning]**2)):6.1f}, elsewhere "
              f"{np.sqrt(np.mean(residual[~at_turning]**2)):6.1f}")


def main() -> None:
    oracle = register_oracles()["wob_speed"]
    null, _ = null_record(seed=3)
    plain = Diagnosis("paper", effects=[]).fit(null)
    rows(plain, turning_points(plain, null), "without the term")
    frame, _, _ = hidden_record("wob_speed")
    diagnosis = Diagnosis("paper", effects=[]).fit(frame)
    found = discover_diagnosis(diagnosis, frame)
    path = write_effect(found.form_, found.findings_, Path(tempfile.mkdtemp()) / "found.py",
                        name="found_wob_speed")
    load_effect_file(path)
    written = diagnosis.add_candidate("found_wob_speed", frame)
    exact = diagnosis.add_candidate(oracle, frame)
    rows(diagnosis, turning_points(diagnosis, frame), "with the term")
    baseline = diagnosis.baseline_["cv_rmse_Nm"] ** 2
    null_mse = plain.baseline_["cv_rmse_Nm"] ** 2
    print(f"CV RMSE: baseline {baseline**0.5:.1f}, written {written['cv_rmse_Nm']:.1f}, exact "
          f"form {exact['cv_rmse_Nm']:.1f}, record without the term {null_mse**0.5:.1f} N m; "
          f"exact coefficient {exact['parameters']}")
    for label, candidate in (("written", written), ("exact form", exact)):
        removed = baseline - candidate["cv_rmse_Nm"] ** 2
        print(f"{label} removes {removed / (baseline - null_mse):.0%} of the MSE above the "
              f"record without the term, {removed / (baseline - exact['cv_rmse_Nm']**2):.0%} "
              "of that above the exact form")


if __name__ == "__main__":
    main()
