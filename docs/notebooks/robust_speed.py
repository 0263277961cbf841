# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Robust minimum top-drive speed
#
# How likely is severe stick-slip (gamma > 0.5) at a top-drive speed, and which speeds keep
# that risk below 5 %? The paper answers from a full Monte Carlo grid; drillid searches
# directly with common random numbers, sequential sampling and bisection.
#
# The notebook runs from any folder: the paper's string and parameters are package resources
# (`drillid.resources`; the repository's readable copies are in `calibration/`). The figure
# goes to `notebook_output/` in the working folder. Set `DRILLID_NOTEBOOK_TESTING=1` to run a
# small version (the test suite does) that writes it to a new temporary folder instead.

# %%
import os
import tempfile
from pathlib import Path

from drillid.design.robust_speed import RobustSpeed, deterministic_threshold
from drillid.design.sampler import CommonRandomSampler
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.plots.design import risk_curve
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path

TESTING = os.environ.get("DRILLID_NOTEBOOK_TESTING") == "1"
OUT = Path("notebook_output")
if TESTING:  # a testing run leaves nothing beside the notebook
    OUT = Path(tempfile.mkdtemp(prefix="drillid-notebook-"))
OUT.mkdir(parents=True, exist_ok=True)
print("figures go to", OUT.resolve())
DURATION = 300.0 if TESTING else 2000.0
MAX_SAMPLES = 60 if TESTING else 500

# %% [markdown]
# The paper's string and its printed stochastic bit-rock law.

# %%
parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
string = StringDescription.from_toml(resource_path(FIELD_STRING))
sampler = CommonRandomSampler(parameters, string, duration=DURATION)
print(parameters.law.label, parameters.psd)

# %% [markdown]
# Search 4-8 rad/s (3-27 rad/s in the full study of `docs/design.md`): scan every rad/s,
# sample until the one-sided bounds decide, bisect the boundaries.

# %%
search = RobustSpeed(omega_range=(4.0, 8.0), resolution=0.25, max_samples=MAX_SAMPLES)
search.fit(sampler, progress=print)
print(search.message())
print(f"{search.realizations_} realizations, a full grid would need {search.grid_realizations_}")

# %% [markdown]
# The deterministic law for comparison: the paper's deterministic threshold is the speed above
# which gamma stays below 0.5; with the printed parameters gamma *rises* with speed instead.

# %%
deterministic = deterministic_threshold(sampler, [4.0, 5.0, 6.0, 7.0, 8.0], 0.5)
print(deterministic)

# %% [markdown]
# The risk curve: estimated P(gamma > 0.5) with its bounds at every speed visited.

# %%
figure = risk_curve(search.to_dict(deterministic["falls_below_at"]), OUT / "risk_curve.png")
print(figure)
