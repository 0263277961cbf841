"""Small sweep configurations shared by the sweep tests."""

from __future__ import annotations

import pytest

from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.sweep.plan import SweepConfig


@pytest.fixture(scope="session")
def paper_model() -> ModelParameters:
    return ModelParameters.read("calibration/paper.toml")


@pytest.fixture(scope="session")
def field_string() -> StringDescription:
    return StringDescription.from_toml("calibration/field_string.toml")


@pytest.fixture
def small_config(paper_model, field_string):
    """Factory of short sweeps (a few 150-s runs: about 10 ms each)."""

    def make(**changes) -> SweepConfig:
        options = {"omegas": [6.0, 9.0, 12.0], "samples": 3, "duration": 150.0}
        options.update(changes)
        omegas, samples = options.pop("omegas"), options.pop("samples")
        return SweepConfig.from_parameters(paper_model, field_string, omegas, samples,
                                           **options)

    return make
