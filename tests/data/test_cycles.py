"""Cycle statistics of a record and of a targets file (drillid.data.cycles)."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.bench.reference import paper_torque
from drillid.data.cycles import CYCLE_STATISTICS, CycleTargets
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
    # The torque when the bit stops is the first stick sample's.
    onset = frame["torque_on_bit_Nm"].to_numpy()[targets.cycles["stick_index"].to_numpy()]
    assert stats["torque_stick_onset_Nm"].value == pytest.approx(np.mean(onset), rel=1e-12)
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
