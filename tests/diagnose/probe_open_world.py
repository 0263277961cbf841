"""Probe (a script for people, not a test): why an effect's reference is its exact form, not
the record without it.

Diagnoses an open-world twin (default: the WOB x speed one) and its twin without the effect
(same seed, eta and noise) with the turning points judged, adds the written effect and the
exact form (the oracle of :func:`tests.diagnose.open_world.register_oracles`; a measurement
artefact has none), and prints for each model the share of turning points among the judged
samples, the residual RMS at the turning points (those the calibration leaves out) and
elsewhere, and the share of the added MSE each term removes against both references::

    PYTHONPATH=. python tests/diagnose/probe_open_world.py [revolution wob_speed ...]
"""

from __future__ import annotations

import sys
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


def main(names: list[str]) -> None:
    oracles = register_oracles()
    null, _ = null_record(seed=3)
    plain = Diagnosis("paper", effects=[]).fit(null)
    rows(plain, turning_points(plain, null), "without the effect")
    null_mse = plain.baseline_["cv_rmse_Nm"] ** 2
    for name in names:
        frame, _, _ = hidden_record(name)
        diagnosis = Diagnosis("paper", effects=[]).fit(frame)
        found = discover_diagnosis(diagnosis, frame)
        path = write_effect(found.form_, found.findings_,
                            Path(tempfile.mkdtemp()) / "found.py", name=f"found_{name}")
        load_effect_file(path)
        models = {"written": diagnosis.add_candidate(f"found_{name}", frame)}
        if name in oracles:
            models["exact form"] = diagnosis.add_candidate(oracles[name], frame)
        rows(diagnosis, turning_points(diagnosis, frame), f"with {name}")
        baseline = diagnosis.baseline_["cv_rmse_Nm"] ** 2
        reference = (models["exact form"]["cv_rmse_Nm"] ** 2 if "exact form" in models
                     else null_mse)
        print(f"{name}: first finding {found.findings_[0].variable} "
              f"({found.findings_[0].kind}); CV RMSE baseline {baseline**0.5:.1f}, "
              + ", ".join(f"{k} {m['cv_rmse_Nm']:.1f}" for k, m in models.items())
              + f", record without it {null_mse**0.5:.1f} N m; verdict {diagnosis.verdict_}")
        for label, candidate in models.items():
            removed = baseline - candidate["cv_rmse_Nm"] ** 2
            print(f"  {label} removes {removed / (baseline - null_mse):.0%} of the MSE above "
                  f"the record without it, {removed / (baseline - reference):.0%} of that "
                  "above the reference the test uses"
                  + (f" (fitted {candidate['parameters']})" if label == "exact form" else ""))


if __name__ == "__main__":
    main(sys.argv[1:] or ["wob_speed"])
