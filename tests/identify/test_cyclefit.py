"""Cycle-level calibration (drillid.identify.cyclefit, drillid.identify.calibration).

Twin experiments: the truth is a velocity-weakening change of the paper's law whose bit fully
sticks at 12.6 rad/s (b2 = b3 = 2, b4 = 0.3, b5 = 1.1). The fit starts elsewhere; the tests
check that the start was not already the answer, then that the answer reproduces the truth's
cycle statistics and torque curve. The same on a noisy record made by the synthetic generator is
the CYCLES benchmark's test (``tests/bench/test_cases.py``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from drillid.bench.cycles import STICKING_TRUTH
from drillid.bench.reference import law_curve_error
from drillid.data.cycles import CycleStatistic, CycleTargets, trace_statistics
from drillid.errors import ConfigError, DataError
from drillid.identify.calibration import calibrate_cycles
from drillid.identify.cyclefit import CycleFit, TorqueCurve, damping_mode
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, resource_path
from drillid.simulate.runner import Simulator

OMEGA = 12.6
TRUTH = STICKING_TRUTH
START = {"b2": 1.4, "b3": 2.6, "b4": 0.3, "b5": 1.3}


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml(resource_path(FIELD_STRING))


@pytest.fixture(scope="module")
def truth_targets(string) -> CycleTargets:
    """The truth's cycles from a noiseless simulation at the default scheme's own step."""
    result = Simulator(string, BitRockLaw.named("paper")).run(OMEGA, 600.0, TRUTH)
    keep = result.time >= 100.0
    frame = pd.DataFrame({"time_s": result.time[keep], "bit_speed_rad_s": result.bit_speed[keep],
                          "torque_on_bit_Nm": result.torque_on_bit[keep]})
    return CycleTargets.from_record(frame, OMEGA, source="noiseless twin")


@pytest.fixture(scope="module")
def twin_fit(string, truth_targets) -> CycleFit:
    return CycleFit(string, params=START, free=("b2", "b3", "b5"), starts=1).fit(truth_targets)


def _relative_errors(model: dict[str, float], measured: dict[str, float]) -> dict[str, float]:
    return {name: abs(model[name] / measured[name] - 1) for name in measured}


def _curve_error(values: dict[str, float]) -> float:
    """Torque-curve error over 1.5-25 rad/s, both hysteresis branches (numpy reference)."""
    law = BitRockLaw.named("paper")
    return law_curve_error(law.parameters.resolve(TRUTH), law.parameters.resolve(values))


def test_cycle_fit_recovers_the_cycles_of_a_twin_from_a_wrong_start(twin_fit, truth_targets):
    fit = twin_fit
    measured = {n: s.value for n, s in truth_targets.statistics.items()}
    # The start is not the answer: a thousand times the final misfit, its curve 10 % off.
    assert fit.start_objective_ > 1e3 * fit.objective_
    assert max(_relative_errors(fit.cycles_model_, measured).values()) < 0.01
    # Cycle statistics alone recover the law's curve too (the twin has no other law).
    assert _curve_error(fit.params_) < 0.01
    assert _curve_error(START) > 0.1
    assert set(fit.determined_by_) == {"b2", "b3", "b5"}
    # The answer was simulated at a step the accuracy check accepts for the answer itself.
    from drillid.simulate.convergence import resolve_step

    needed, _ = resolve_step("auto", fit.string_, BitRockLaw.named("paper"), fit.params_,
                             [OMEGA])
    assert fit.dt_ <= needed and fit.step_rounds_[-1] == fit.dt_
    assert fit.n_simulations_ > 0 and fit.ipopt_status_.startswith(
        ("converged", "Solve_Succeeded", "Solved_To_Acceptable_Level"))


def test_cycle_statistics_alone_leave_b2_and_b3_tied_and_say_so(twin_fit):
    """Six statistics of one top speed move b2 and b3 along one valley (both scale the
    speed-weakening part): the fit must report the pair as one combination, not two values."""
    fit = twin_fit
    correlation = fit.correlation_.loc["b2", "b3"]
    assert abs(correlation) > 0.9
    if abs(correlation) > 0.95:
        assert not fit.determined_["b2"] and not fit.determined_["b3"]
        assert any("b2" in w and "not separately determined" in w for w in fit.warnings_)


def test_targets_from_a_toml_give_the_answer_of_the_record_they_summarise(string,
                                                                           truth_targets,
                                                                           tmp_path):
    path = truth_targets.to_toml(tmp_path / "cycles.toml")
    read = CycleTargets.from_toml(path)
    assert read.threshold == truth_targets.threshold
    options = {"params": START, "free": ("b2", "b5"), "starts": 1, "duration": 300.0}
    from_record = CycleFit(string, **options).fit(truth_targets)
    from_file = CycleFit(string, **options).fit(read)
    for name in ("b2", "b5"):
        assert from_file.values_[name] == pytest.approx(from_record.values_[name], rel=1e-9)


def test_torque_curve_bins_weight_by_the_spread_over_cycles():
    """Two cycles whose torque differs by 100 N m in every bin: spread 70.7 N m (std, ddof 1),
    measured value the mean; a law evaluated at the same samples is compared bin by bin."""
    time = np.arange(0.0, 20.0, 0.02)
    speed = 2.0 + 20.0 * (time % 10.0) / 10.0
    torque = 5000.0 + np.where(time < 10.0, 0.0, 100.0)
    cycles = pd.DataFrame({"start_s": [0.0, 10.0], "end_s": [10.0, 20.0]})
    curve = TorqueCurve.from_samples(time, speed, np.zeros_like(time), torque, cycles, n_bins=4)
    assert curve.spread == pytest.approx(np.full(4, 100.0 / np.sqrt(2)))
    assert curve.measured == pytest.approx(np.full(4, 5050.0))
    law = BitRockLaw.named("paper")
    values = law.parameters.defaults()
    expected = [np.mean(law.evaluate(speed[curve.bins == b], 0.0, values)) for b in range(4)]
    assert curve.model(law, values) == pytest.approx(expected)
    with pytest.raises(DataError, match="two cycles"):
        TorqueCurve.from_samples(time[:400], speed[:400], np.zeros(400), torque[:400],
                                 cycles.iloc[:1])


def test_bad_input_is_named(string, truth_targets):
    with pytest.raises(ConfigError, match="unknown parameter 'b9'"):
        CycleFit(string, free=("b9",)).fit(truth_targets)
    with pytest.raises(ConfigError, match="zeta1..zeta10"):
        CycleFit(string, free=("zeta11",)).fit(truth_targets)
    with pytest.raises(ConfigError, match="nothing to fit"):
        CycleFit(string, free=()).fit(truth_targets)
    with pytest.raises(ConfigError, match="outside its bounds"):
        CycleFit(string.with_options(damping_ratios=(0.9, 0.03, 0.03)),
                 free=("zeta1",)).fit(truth_targets)
    with pytest.raises(ConfigError, match="needs a record"):
        calibrate_cycles(None, string=resource_path(FIELD_STRING))
    assert damping_mode("zeta1") == 0 and damping_mode("zeta0") is None
    assert damping_mode("b2") is None


def test_a_record_without_stick_has_no_cycles_to_fit(string):
    result = Simulator(string, BitRockLaw.named("paper")).run(OMEGA, 300.0)
    frame = pd.DataFrame({"time_s": result.time, "bit_speed_rad_s": result.bit_speed,
                          "torque_on_bit_Nm": result.torque_on_bit})
    with pytest.raises(DataError, match="complete stick-slip cycle"):
        CycleTargets.from_record(frame, OMEGA)


@pytest.fixture(scope="module")
def damped_targets(string) -> CycleTargets:
    """Cycles of the printed law (no stick: they run peak to peak) on the string with the first
    mode's damping ratio 0.02, four times the string file's 0.005."""
    truth = string.with_options(damping_ratios=(0.02, 0.03, 0.03))
    result = Simulator(truth, BitRockLaw.named("paper")).run(OMEGA, 400.0)
    keep = result.time >= 150.0
    measured = trace_statistics(result.time[keep], result.bit_speed[keep],
                                result.torque_on_bit[keep], OMEGA, 0.1)
    return CycleTargets(
        {name: CycleStatistic(measured[name], 0.01 * abs(measured[name]), 10)
         for name in ("period_s", "gamma", "torque_slip_top_Nm")}, OMEGA, "no-stick twin",
        threshold_rad_s=0.1)


def test_damping_of_the_first_mode_is_recovered_without_stick(string, damped_targets):
    """zeta1 alone: the truth 0.02 from the string file's 0.005."""
    law = BitRockLaw.named("paper")
    targets = damped_targets
    assert string.damping_ratio(0) == 0.005
    fit = CycleFit(string, law, free=("zeta1",), starts=1).fit(targets)
    assert fit.values_["zeta1"] == pytest.approx(0.02, abs=0.002)
    assert fit.string_.damping_ratio(0) == pytest.approx(fit.values_["zeta1"])
    assert fit.start_["zeta1"] == 0.005


def test_a_value_stopped_by_the_search_range_is_named_with_the_fix(string, damped_targets):
    """With a search range of a factor 2 the truth (4 times the start) is out of reach: zeta1
    ends at 0.01 and the warning says how to widen the range."""
    fit = CycleFit(string, free=("zeta1",), starts=1, search_range=2.0).fit(damped_targets)
    assert fit.values_["zeta1"] == pytest.approx(0.01, rel=1e-3)
    assert any("edge of the searched range" in w and "--search-range" in w
               for w in fit.warnings_)
    with pytest.raises(ConfigError, match="search_range must be a factor above 1"):
        CycleFit(string, free=("zeta1",), search_range=1.0).fit(damped_targets)
