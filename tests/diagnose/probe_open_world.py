"""Probe (a script for people, not a test): the open-world WOB x speed twin diagnosed with the

turning points judged, its residual RMS at the turning points (those the calibration leaves
out) and elsewhere, for the baseline and the written effect::

    PYTHONPATH=. python tests/diagnose/probe_open_world.py
"""
# ruff: noqa: E402, E501, E702, E401
import tempfile
from pathlib import Path

import numpy as np

from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.discovery import discover_diagnosis, write_effect
from drillid.model.effects import load_effect_file
from tests.diagnose.open_world import hidden_record, null_record

frame, _, _ = hidden_record("wob_speed")
null, _ = null_record(seed=3)
dm = Diagnosis("paper", effects=[], mask_turning_points=True)
dm.data_ = dm.prepare(frame, ["wob_N"])
tp_keep = dm.data_.used
for label, fr in (("null", null), ("wob", frame)):
    d = Diagnosis("paper", effects=[]).fit(fr)
    rows = [("baseline", d)]
    if label == "wob":
        found = discover_diagnosis(d, fr)
        path = write_effect(found.form_, found.findings_, Path(tempfile.mkdtemp()) / "w.py", name="fw")
        load_effect_file(path); d.add_candidate("fw", fr)
    used = d.data_.used
    keep_tp = (dm.prepare(fr, ["wob_N"]).used if label == "null" else tp_keep)[used]
    for name in d.problems_:
        p = d.problems_[name]; r = p.measured - p.predict(d.scores_[name].full.z)
        print(label, name, "n", r.size, "rms all", np.sqrt(np.mean(r**2)).round(1), "rms at turning points", np.sqrt(np.mean(r[~keep_tp]**2)).round(1), "n_tp", int((~keep_tp).sum()), "rms elsewhere", np.sqrt(np.mean(r[keep_tp]**2)).round(1), flush=True)
