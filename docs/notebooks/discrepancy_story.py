# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Model discrepancy, the whole story
#
# A (synthetic, field-like) downhole record ships with drillid (`drillid.resources`; the
# repository's readable copy is `field_data/`). We compare it with the paper's law, see where
# the law fails, let the diagnosis name the missing physical effect, add it, and watch the
# cross-validated error fall. The analysis is *not* told which effect the record was made with
# (its data card says it, for people).
#
# The notebook runs from any folder: the shipped files are package resources. Figures go to
# `notebook_output/` in the working folder. Set `DRILLID_NOTEBOOK_TESTING=1` to run a small
# version (the test suite does) that writes them to a new temporary folder instead.

# %%
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from drillid.data import load_measurements
from drillid.diagnose.auto import AutoDiagnosis
from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.compare import compare_law
from drillid.diagnose.residuals import residual_maps, summarize
from drillid.model.params_io import ModelParameters
from drillid.plots.diagnose import before_after, error_by_version, residual_map_figure
from drillid.resources import FIELD_RECORD, resource_path

TESTING = os.environ.get("DRILLID_NOTEBOOK_TESTING") == "1"
OUT = Path("notebook_output")
if TESTING:  # a testing run leaves nothing beside the notebook
    OUT = Path(tempfile.mkdtemp(prefix="drillid-notebook-"))
OUT.mkdir(parents=True, exist_ok=True)
print("figures go to", OUT.resolve())
# Testing shrinks the work: 120 s of data and 3 folds instead of 600 s and 5.
WINDOW = (0.0, 120.0) if TESTING else None
FOLDS = 3 if TESTING else 5

# %%
record = load_measurements(resource_path(FIELD_RECORD), min_cycles=0, time_window=WINDOW)
paper = ModelParameters.paper()
print(f"{len(record.frame)} samples at {record.sample_rate_hz:g} Hz")

# %% [markdown]
# ## 1. Compare: the paper's law against the record

# %%
before = compare_law(record, paper.law, paper.values, n_folds=FOLDS)
print({k: round(v, 4) for k, v in before.metrics.items() if isinstance(v, float)})

# %% [markdown]
# ## 2. Where it fails

# %%
maps = residual_maps(before, paper.psd)
for sentence in summarize(maps):
    print("-", sentence)
residual_map_figure(maps, OUT / "residual_maps.png", title="paper's law")

# %% [markdown]
# ## 3. Diagnose: which effect is missing?

# %%
diagnosis = Diagnosis("paper", values=paper.values, n_folds=FOLDS).fit(record)
for c in diagnosis.candidates_:
    print(f"{c['effect']:18s} improvement {c['improvement']:+.1%}  "
          f"{c['folds_improved']}/{c['n_folds']} folds  significant={c['significant']}  "
          f"identifiable={c['identifiable']}")
print("verdict:", diagnosis.verdict_)

# %% [markdown]
# ## 4. Add it and watch the error fall

# %%
if diagnosis.verdict_ is not None:
    fitted = diagnosis.scores_[diagnosis.verdict_].full.values
    law = paper.law.with_effects(diagnosis.verdict_)
    after = compare_law(record, law, fitted, n_folds=FOLDS)
    print(f"CV RMSE {before.metrics['cv_rmse_Nm']:.0f} -> {after.metrics['cv_rmse_Nm']:.0f} N m")
    before_after(before.predictions, after.predictions, OUT / "before_after.png",
                 (paper.law.label, law.label))

# %%
auto = AutoDiagnosis("paper", values=paper.values, max_steps=1 if TESTING else 3,
                     n_folds=FOLDS).fit(record)
print(auto.table().to_string(index=False))
error_by_version(auto.table(), OUT / "error_by_version.png")
