"""The posterior's 95 % bands hold the truth on twins of both generators (issue 25, part 2).

The coverage itself (40 twins, 20 per generator) is measured by ``drillid bench --cases
POSTERIOR``; this test keeps a small fixed set in CI: 2 twins of drillid's generator and 2 of
the independent one, 5 bands each (the law torque at 2, 5, 10 and 20 rad/s and the PSD
slope), at least 18 of the 20 holding the truth (at a true coverage of 95 % the chance of
fewer is 7 %).
"""

from __future__ import annotations

import pytest

from tests.identify.posterior_coverage import QUANTITIES, coverage_row


@pytest.mark.slow
def test_posterior_bands_hold_the_truth_on_twins_of_both_generators():
    rows = [coverage_row(seed, source, "laplace", n_draws=300)
            for source in ("drillid", "independent") for seed in (0, 1)]
    held = sum(row[q] for row in rows for q in QUANTITIES)
    assert held >= 18, [{q: row[q] for q in QUANTITIES} for row in rows]
