"""Law-level comparison and residual maps against an independent truth."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.diagnose.compare import compare_law
from drillid.diagnose.residuals import residual_maps, summarize
from drillid.model.law import BitRockLaw
from drillid.model.psd import PaperPSD
from drillid.synth import law_record

LAW = BitRockLaw.named("paper")
VALUES = LAW.parameters.defaults()


def _record(bias: float = 0.0):
    frame = law_record(LAW, VALUES, duration=200.0, seed=4, eta_psd=PaperPSD(scale=0.1),
                       noise_fraction=0.0, speed_noise_rad_s=0.0, smoothing_samples=1)
    speed = frame.attrs["true_speed"]
    acceleration = frame.attrs["true_acceleration"]
    # The known discrepancy: torque 15 % above the law below 2 rad/s while decelerating (the
    # record's bit accelerates out of stick too fast to leave slip samples below 2 rad/s).
    region = (speed > 0) & (speed < 2.0) & (acceleration < 0)
    frame["torque_on_bit_Nm"] = frame["torque_on_bit_Nm"] * np.where(region, 1 + bias, 1.0)
    frame["bit_acceleration_rad_s2"] = acceleration
    return frame


def test_true_law_has_small_error_and_predictions_cover_every_sample() -> None:
    frame = _record()
    result = compare_law(frame, LAW, VALUES, cross_validation=False)
    assert len(result.predictions) == len(frame)
    assert set(result.predictions["phase"]) == {"stick", "slip"}
    # Only eta (std 0.14 %) separates the record from the law.
    assert result.metrics["nrmse"] < 0.005
    assert not result.predictions.loc[result.predictions["phase"] == "stick", "used"].any()


def test_summary_names_the_injected_region() -> None:
    result = compare_law(_record(bias=0.15), LAW, VALUES, cross_validation=False)
    maps = residual_maps(result, PaperPSD())
    sentences = summarize(maps)
    worst = sentences[0]
    assert "while decelerating" in worst and "under-predicts" in worst
    assert "1 and 2 rad/s" in worst or "0.5 and 1 rad/s" in worst
    low = maps["speed_branch"].query("branch == 'decelerating' and speed_high <= 2")
    assert low["relative"].max() == pytest.approx(0.15, abs=0.02)
    accelerating = maps["speed_branch"].query("branch == 'accelerating'")
    assert accelerating["relative"].abs().max() < 0.02
