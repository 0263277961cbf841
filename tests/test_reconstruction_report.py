"""The validation section on the reconstructed parameter set (issue 12), at its quick size."""

from __future__ import annotations

import re
from pathlib import Path

from drillid.data.cycles import CycleTargets
from drillid.model.params_io import ModelParameters
from drillid.resources import (
    PAPER_FIELD_CYCLES,
    PAPER_PARAMETERS,
    PAPER_RECONSTRUCTED,
    resource_path,
)


def test_the_reconstructed_set_is_labelled_and_differs_from_the_printed_one_only_where_fitted():
    reconstructed = ModelParameters.read(resource_path(PAPER_RECONSTRUCTED))
    printed = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    assert reconstructed.metadata["description"].startswith("RECONSTRUCTED")
    assert "never a default" in reconstructed.metadata["description"]
    assert "4.1" in reconstructed.metadata["cycle_targets"]
    assert reconstructed.metadata["command"].startswith("drillid calibrate --level cycles")
    free = set(reconstructed.metadata["cycle_free"])
    for name, value in printed.values.items():
        if name not in free:
            assert reconstructed.values[name] == value, name
    assert any(reconstructed.values[name] != printed.values[name] for name in free)
    assert reconstructed.psd is not None and reconstructed.psd.values == printed.psd.values
    # Its recorded cycles are the targets it was fitted to.
    targets = CycleTargets.from_toml(resource_path(PAPER_FIELD_CYCLES))
    for name, statistic in targets.statistics.items():
        assert reconstructed.metadata["cycle_measured"][name] == statistic.value


def check_quick_reconstruction_section(page: str, figures: Path) -> None:
    """The quick reconstruction section of a ``drillid validate --quick`` page reports computed
    numbers. Checked by tests/cli/test_core_commands.py on the page it writes: the section
    takes two minutes, so it is computed once in a test run, not twice."""
    text = page[page.index("## The reconstructed parameter set (issue 12)"):]
    assert "**Quick run**" in text
    assert (figures / "validation_reconstructed.png").stat().st_size > 10_000
    # Every target statistic has a row with the field value, ours, and a verdict.
    for name, value in (("stick_s", "2.82"), ("slip_s", "5.31"), ("gamma", "0.99")):
        assert re.search(rf"^\| {name} \(.*\) \| {value} \|.*\| (yes|no) \|$", text,
                         re.MULTILINE), name
    # The stochastic parts need a checked step; for a law whose check cannot run the section
    # says so and why instead of printing numbers from an unchecked step.
    if "**not computed**" in text:
        assert "fine-step reference runs fail" in text
    else:
        assert "P(gamma > 0.5) at 20.5 rad/s is" in text and "Robust speed" in text
