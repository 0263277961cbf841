"""The default law fit on field-like twins, against a plain scipy baseline that can beat it.

Twins and baseline: :mod:`drillid.bench.defaults` and :mod:`drillid.bench.reference` (numpy
and scipy only: the baseline shares no code with the fit under test). Truth is the generator's
input. Goal (the identification issue): the default fit within 1 % of the true torque curve
over 1.5-25 rad/s on both branches, on every twin, and not worse than the baseline.

"Not worse" allows :data:`RESOLUTION`: the two fits see slightly different samples (the
baseline keeps every sample above 0.3 rad/s, the fit drops those below its stick threshold and
next to stick phases), which alone moves the curve error by up to about 0.02 percentage points
when both use the same window (measured: 0.388 % against 0.383 % on the 0.1 rad/s twin).
"""

from __future__ import annotations

import pytest

from drillid.bench.defaults import TARGET, TWINS, compare

#: Resolution of the comparison with the baseline [fraction], see the module docstring.
RESOLUTION = 0.0003


@pytest.mark.slow
@pytest.mark.parametrize(("stick", "speed_noise"), TWINS)
def test_default_fit_is_within_one_percent_and_not_worse_than_the_baseline(
        stick: bool, speed_noise: float) -> None:
    result = compare(stick, speed_noise, seed=1)
    assert result["default_error"] < TARGET, result
    assert result["default_error"] <= result["baseline_error"] + RESOLUTION, result
