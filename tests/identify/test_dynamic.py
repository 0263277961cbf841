"""Twin experiment of the dynamic calibration of the first modal damping ratio."""

from __future__ import annotations

import pytest

from drillid.cli.common import DEFAULT_STRING
from drillid.errors import ConfigError
from drillid.identify.dynamic import DampingFit, cycle_statistics
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.runner import Simulator


def test_damping_of_the_first_mode_is_recovered_from_cycle_statistics():
    string = StringDescription.from_toml(DEFAULT_STRING)
    law = BitRockLaw.named("paper")
    truth = string.with_options(damping_ratios=(0.02, 0.03, 0.03))
    measured = Simulator(truth, law).run(12.6, 400.0)
    target = cycle_statistics(measured.time, measured.bit_speed, 12.6, 200.0)
    # Start from the file's 0.005, four times too small.
    fit = DampingFit(string, law, modes=(0,)).fit(target, 12.6)
    assert string.damping_ratio(0) == 0.005
    assert fit.damping_ratios_[0] == pytest.approx(0.02, abs=0.002)
    assert fit.n_evaluations_ <= 40
    table = fit.string_table()
    assert table["damping_ratios"][0] == pytest.approx(fit.damping_ratios_[0])


def test_damping_fit_rejects_bad_settings():
    string = StringDescription.from_toml(DEFAULT_STRING)
    with pytest.raises(ConfigError, match="modes"):
        DampingFit(string, modes=(42,)).fit({"gamma": 1.0}, 12.6)
    with pytest.raises(ConfigError, match="target statistics"):
        DampingFit(string).fit({"wobble": 1.0}, 12.6)
