"""A torque recorded in another unit than declared is refused, as rpm read as rad/s is
(issue 27): kN m read as N m in a record from a well, N m declared as kN m anywhere."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from drillid.data import load_measurements
from drillid.errors import DataError
from tests.data.test_load import stick_slip_record, write_csv


def field_record() -> pd.DataFrame:
    """A field-scale stick-slip record: about 10 kN m of torque on bit under 100 kN of WOB."""
    record = stick_slip_record()
    record["torque_on_bit_Nm"] *= 4.0e3
    record["wob_N"] = 1.0e5 + 400.0 * np.sin(record["time_s"])
    return record


def test_a_field_record_in_newton_metres_loads(tmp_path) -> None:
    path = write_csv(field_record(), tmp_path / "field.csv")
    assert load_measurements(path).frame["torque_on_bit_Nm"].median() > 1e3


def test_kilonewton_metres_read_as_newton_metres_are_refused(tmp_path) -> None:
    record = field_record().rename(columns={"torque_on_bit_Nm": "TOB"})
    record["TOB"] /= 1e3  # the logger wrote kN m, the mapping below says N m
    path = write_csv(record, tmp_path / "knm.csv")
    with pytest.raises(DataError, match=r"torque_on_bit_Nm: median \|torque on bit\| .* weight "
                       r"on bit .* looks like it is in kN m read as N m\. Declare the unit with "
                       r"--columns 'torque_on_bit=TOB:kN m'"):
        load_measurements(path, "torque_on_bit=TOB")
    fixed = load_measurements(path, "torque_on_bit=TOB:kN m")
    assert fixed.frame["torque_on_bit_Nm"].median() > 1e3
    assert load_measurements(path, "torque_on_bit=TOB", check_units=False).frame[
        "torque_on_bit_Nm"].median() < 100


def test_a_small_torque_at_depth_is_refused_without_a_weight_channel(tmp_path) -> None:
    record = field_record().drop(columns="wob_N")
    record["torque_on_bit_Nm"] /= 1e3
    record["depth_m"] = 3000.0 + record["time_s"] * 1e-3
    path = write_csv(record, tmp_path / "depth.csv")
    with pytest.raises(DataError, match=r"at a bit depth of 3000 m.*kN m read as N m"):
        load_measurements(path)


def test_a_lab_rig_torque_is_not_taken_for_kilonewton_metres(tmp_path) -> None:
    """The UFRJ rig: a few N m under about 500 N of weight, no depth."""
    path = write_csv(stick_slip_record(), tmp_path / "lab.csv")
    assert load_measurements(path).frame["torque_on_bit_Nm"].median() < 10


def test_newton_metres_declared_as_kilonewton_metres_are_refused(tmp_path) -> None:
    path = write_csv(field_record().rename(columns={"torque_on_bit_Nm": "TOB"}),
                     tmp_path / "nm.csv")
    with pytest.raises(DataError, match=r"beyond any drill string.*N m declared as kN m.*"
                       r"--columns 'torque_on_bit=TOB:N m'"):
        load_measurements(path, "torque_on_bit=TOB:kN m")
