"""Measurement data: loading, unit conversion, checks, preprocessing and the record as a fit
sees it.

Typical use::

    from drillid.data import load_measurements, slip_mask

    m = load_measurements(
        "175_completo_1.mat",
        "time=Time_Sample_175_complete,bit_speed=Bit_Speed_Sample_175_complete:rpm,"
        "torque_on_bit=Bit_Torque_Sample_175_complete:N m",
    )
    fit_samples = slip_mask(m)
"""

from drillid.data.checks import detect_glitches, fill_gaps, find_erratic, find_spikes, find_stuck
from drillid.data.columns import (
    CANONICAL_NAMES,
    COLUMNS,
    REQUIRED_NAMES,
    Column,
    ColumnSpec,
    DataCard,
    parse_column_mapping,
    read_data_card,
)
from drillid.data.load import Measurements, load_measurements
from drillid.data.prepared import (
    PreparedData,
    default_margin,
    prepare_data,
    slip_mask,
    with_smoothing,
)
from drillid.data.preprocess import (
    Phases,
    bit_acceleration,
    lowpass,
    mean_cycle,
    segment_cycles,
    segment_phases,
    stick_threshold,
)
from drillid.data.units import UNITS, conversion_factor, known_units, to_si

__all__ = [
    "CANONICAL_NAMES",
    "COLUMNS",
    "REQUIRED_NAMES",
    "UNITS",
    "Column",
    "ColumnSpec",
    "DataCard",
    "Measurements",
    "Phases",
    "PreparedData",
    "bit_acceleration",
    "conversion_factor",
    "default_margin",
    "detect_glitches",
    "fill_gaps",
    "find_erratic",
    "find_spikes",
    "find_stuck",
    "known_units",
    "load_measurements",
    "lowpass",
    "mean_cycle",
    "parse_column_mapping",
    "prepare_data",
    "read_data_card",
    "segment_cycles",
    "segment_phases",
    "slip_mask",
    "stick_threshold",
    "to_si",
    "with_smoothing",
]
