"""Effect present versus parameters separable: the verdict rule on twins.

Records come from :func:`drillid.synth.generate` (the field string simulated with the paper's
law, eta, sensor noise); the truth is the generator's input. Starting from the base law, the
missing effect is hysteresis; a trade-off among hysteresis' own parameters (``beta1 beta2``
for a slow fitted switch) must not veto it, while a viscous term, which the base law's shape
absorbs, must stay not identifiable. On records with nothing hidden the paper's law gets no
verdict.
"""

from __future__ import annotations

import numpy as np
import pytest

from drillid import synth
from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.identifiability import absorption

DURATION_S = 200.0


def _record(eta_scale: float = 1.0, speed_noise: float | None = None, seed: int = 11):
    noise = {} if speed_noise is None else {"bit_speed_rad_s": speed_noise}
    return synth.generate(hidden=None, eta_scale=eta_scale, duration=DURATION_S, seed=seed,
                          sensor_noise=noise).frame


def test_absorption_is_the_largest_principal_angle() -> None:
    rng = np.random.default_rng(1)
    base = rng.normal(size=(400, 3))
    inside = base @ np.array([[1.0], [2.0], [-1.0]])
    outside = rng.normal(size=(400, 1))
    assert absorption(np.hstack([base, inside]), [3]) == pytest.approx(1.0, abs=1e-12)
    assert absorption(np.hstack([base, outside]), [3]) < 0.3
    # Two collinear effect columns (a trade-off among the effect's own parameters) do not
    # change R: it is a property of the span.
    pair = np.hstack([base, outside, 2.0 * outside + 1e-6 * rng.normal(size=(400, 1))])
    assert absorption(pair, [3, 4]) == pytest.approx(absorption(np.hstack([base, outside]), [3]),
                                                     abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize(("eta_scale", "speed_noise"),
                         [(1.0, None), (5.0, None), (1.0, 0.01), (1.0, 0.03), (1.0, 0.1)])
def test_hysteresis_is_named_from_the_base_law(eta_scale: float,
                                               speed_noise: float | None) -> None:
    diagnosis = Diagnosis("base", effects=["hysteresis", "viscous"]).fit(
        _record(eta_scale, speed_noise))
    assert diagnosis.verdict_ == "hysteresis", diagnosis.to_dict()["candidates"]
    by_name = {c["effect"]: c for c in diagnosis.candidates_}
    hysteresis = by_name["hysteresis"]
    assert hysteresis["folds_improved"] >= hysteresis["folds_required"]
    assert hysteresis["absorption"] < 0.99
    # The viscous term is absorbed by the base law's shape (R above the limit).
    assert not by_name["viscous"]["identifiable"]


@pytest.mark.slow
def test_null_records_give_no_false_discovery_over_ten_seeds() -> None:
    verdicts = {}
    for seed in range(10):
        diagnosis = Diagnosis("paper", effects=["stiction", "viscous", "sensor_lag",
                                                "rock_drift"], fit_rate_hz=10.0).fit(
            _record(seed=100 + seed).drop(columns=["depth_m"]))
        verdicts[seed] = diagnosis.verdict_
    assert all(v is None for v in verdicts.values()), verdicts
