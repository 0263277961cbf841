"""Cycle statistics of a record and of a targets file (drillid.data.cycles)."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.bench.reference import paper_torque
from drillid.data.cycles import CYCLE_STATISTICS, CycleTargets, trace_statistics
from drillid.data.preprocess import moving_average
from drillid.errors import DataError
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_FIELD_CYCLES, PAPER_PARAMETERS, resource_path
from drillid.simulate.runner import Simulator

OMEGA = 12.6
#: A velocity-weakening change of the paper's law that makes the bit stick fully.
STICKING = {"b3": 1.0, "b5": 1.5}


@pytest.fixture(scope="module")
def sticking_run():
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    values = {**parameters.values, **STICKING}
    result = Simulator(string, parameters.law, dt=0.005).run(OMEGA, 300.0, values)
    frame = result.frame()
    return frame[frame["time_s"] >= 150.0].reset_index(drop=True), result.metrics(
        steady_from=150.0)


def test_record_statistics_agree_with_the_simulation_metrics(sticking_run):
    frame, metrics = sticking_run
    assert metrics.sticks, "the test law must stick"
    targets = CycleTargets.from_record(frame, OMEGA, threshold_rad_s=0.05)
    assert set(targets.statistics) == set(CYCLE_STATISTICS)
    # drillid.simulate.metrics finds phases by its own interpolated crossings; the record
    # statistics work on samples (20 ms): they agree within a sample or two.
    stats = targets.statistics
    assert stats["stick_s"].value == pytest.approx(np.mean(metrics.stick_durations_s), abs=0.04)
    assert stats["slip_s"].value == pytest.approx(np.mean(metrics.slip_durations_s), abs=0.04)
    assert stats["period_s"].value == pytest.approx(np.mean(metrics.cycle_periods_s), abs=0.04)
    assert stats["gamma"].value == pytest.approx(metrics.gamma, rel=0.02)
    assert stats["period_s"].count == len(targets.cycles) >= 2
    # The torque at the top of each slip is the law's (no eta here) at that cycle's peak
    # speed and the acceleration there, written out independently in numpy.
    values = {**ModelParameters.read(resource_path(PAPER_PARAMETERS)).values, **STICKING}
    peaks = [int(row.start_index + np.argmax(frame["bit_speed_rad_s"].to_numpy()[
        row.start_index:row.stick_index])) for row in targets.cycles.itertuples()]
    expected = paper_torque(frame["bit_speed_rad_s"].to_numpy()[peaks],
                             frame["bit_acceleration_rad_s2"].to_numpy()[peaks], values)
    assert stats["torque_slip_top_Nm"].value == pytest.approx(np.mean(expected), rel=1e-9)
    # The torque as the bit approaches stick: the law (numpy, above) where the decelerating
    # bit passes 1 rad/s, speed and acceleration interpolated there.
    speed = frame["bit_speed_rad_s"].to_numpy()
    acceleration = frame["bit_acceleration_rad_s2"].to_numpy()
    expected_onset = []
    for row in targets.cycles.itertuples():
        slip = np.arange(row.start_index, row.stick_index + 1)
        i = slip[np.flatnonzero((speed[slip][:-1] >= 1.0) & (speed[slip][1:] < 1.0))[-1]]
        fraction = (speed[i] - 1.0) / (speed[i] - speed[i + 1])
        a = (1 - fraction) * acceleration[i] + fraction * acceleration[i + 1]
        expected_onset.append(paper_torque(np.array([1.0]), np.array([a]), values)[0])
    assert stats["torque_stick_onset_Nm"].value == pytest.approx(np.mean(expected_onset),
                                                                 rel=0.005)
    # A downhole sub's smoothing moves it (the torque falls steeply near stick): a 0.1 s
    # centred moving average by more than 3 %. The same smoothing applied to the noiseless
    # trace before trace_statistics (what a cycle fit does to its model, CycleFit's
    # smoothing_s) gives the smoothed record's value back within 0.5 %.
    smoothed = frame.copy()
    for column in ("bit_speed_rad_s", "torque_on_bit_Nm"):
        smoothed[column] = moving_average(frame[column].to_numpy(), 5)
    blurred = CycleTargets.from_record(smoothed, OMEGA, threshold_rad_s=0.05)
    moved = blurred.statistics["torque_stick_onset_Nm"].value
    assert abs(moved / stats["torque_stick_onset_Nm"].value - 1) > 0.03
    traced = trace_statistics(smoothed["time_s"].to_numpy(),
                              smoothed["bit_speed_rad_s"].to_numpy(),
                              smoothed["torque_on_bit_Nm"].to_numpy(), OMEGA, 0.05)
    assert traced["torque_stick_onset_Nm"] == pytest.approx(moved, rel=0.005)
    assert frame["bit_speed_rad_s"].to_numpy()[targets.cycles["stick_index"]].max() < 0.05


def test_targets_from_a_toml_equal_the_record_they_summarise(sticking_run, tmp_path):
    frame, _ = sticking_run
    from_record = CycleTargets.from_record(frame, OMEGA, threshold_rad_s=0.05, source="twin")
    path = from_record.to_toml(tmp_path / "targets.toml")
    from_file = CycleTargets.from_toml(path)
    assert from_file.omega_rad_s == OMEGA
    assert from_file.statistics == from_record.statistics
    assert from_file.weights() == pytest.approx(from_record.weights())


def test_the_shipped_paper_targets_cite_their_sections():
    targets = CycleTargets.from_toml(resource_path(PAPER_FIELD_CYCLES))
    stats = targets.statistics
    assert targets.omega_rad_s == 12.6
    assert (stats["stick_s"].value, stats["slip_s"].value) == (2.82, 5.31)
    assert stats["period_s"].value == pytest.approx(2.82 + 5.31)
    assert stats["gamma"].value == 0.99
    for name, statistic in stats.items():
        assert "section" in statistic.source, name
        assert statistic.spread > 0


def test_a_record_without_stick_has_no_cycles_to_fit():
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    # The printed law never sticks on this string (minimum speed about 0.9 rad/s).
    frame = Simulator(string, parameters.law).run(OMEGA, 100.0, parameters.values).frame()
    with pytest.raises(DataError, match="0 complete stick-slip cycle"):
        CycleTargets.from_record(frame, OMEGA, threshold_rad_s=0.05)
    with pytest.raises(DataError, match="top_speed_rad_s"):
        CycleTargets.from_record(frame.drop(columns="top_speed_rad_s"))


@pytest.mark.parametrize(("body", "message"), [
    ("[cycles]\nomega_rad_s = 12.6\n[cycles.stick_s]\nvalue = 2.8\nuncertainty = 0\n",
     "spread"),
    ("[cycles]\nomega_rad_s = 12.6\n[cycles.stick_s]\nvalue = '2.8'\nuncertainty = 0.4\n",
     "not a number"),
    ("[cycles]\nomega_rad_s = 12.6\n[cycles.stick]\nvalue = 2.8\nuncertainty = 0.4\n",
     "unknown cycle statistic"),
    ("[cycles]\n[cycles.stick_s]\nvalue = 2.8\nuncertainty = 0.4\n", "omega_rad_s"),
    ("[other]\n", "no \\[cycles\\] table"),
])
def test_bad_targets_files_name_the_problem(tmp_path, body, message):
    path = tmp_path / "targets.toml"
    path.write_text(body)
    with pytest.raises(DataError, match=message):
        CycleTargets.from_toml(path)


def test_trace_statistics_agree_with_the_record_statistics_and_move_continuously(sticking_run):
    """The interpolated statistics a cycle fit differences mean what the record's mean: within
    a 20 ms sample on the same trace. And they move continuously: shifting the trace by a
    quarter sample moves no duration by more than that quarter (the record's sample-index
    durations jump by whole samples)."""
    frame, _ = sticking_run
    time = frame["time_s"].to_numpy()
    speed = frame["bit_speed_rad_s"].to_numpy()
    torque = frame["torque_on_bit_Nm"].to_numpy()
    record = CycleTargets.from_record(frame, OMEGA, threshold_rad_s=0.05).statistics
    traced = trace_statistics(time, speed, torque, OMEGA, 0.05)
    assert traced["n_cycles"] >= 2
    for name in ("period_s", "stick_s", "slip_s"):
        assert traced[name] == pytest.approx(record[name].value, abs=0.021), name
    assert traced["gamma"] == pytest.approx(record["gamma"].value, rel=0.005)
    for name in ("torque_stick_onset_Nm", "torque_slip_top_Nm"):
        assert traced[name] == pytest.approx(record[name].value, rel=0.01), name
    # Resample a quarter sample later (linear interpolation of the 5-ms-step trace).
    later = time[:-1] + 0.25 * (time[1] - time[0])
    shifted = trace_statistics(later, np.interp(later, time, speed),
                               np.interp(later, time, torque), OMEGA, 0.05)
    for name in ("period_s", "stick_s", "slip_s"):
        assert abs(shifted[name] - traced[name]) < 0.25 * (time[1] - time[0]), name
