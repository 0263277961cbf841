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

import importlib
from typing import Any

#: Each public name and the submodule it lives in. The submodules are imported when a name is
#: first used (PEP 562): every command imports some part of drillid.data (a unit table, a
#: column name), and importing all of it at once pulled pandas into ``drillid simulate``.
_WHERE = {
    "detect_glitches": "checks", "fill_gaps": "checks", "find_erratic": "checks",
    "find_spikes": "checks", "find_stuck": "checks",
    "CANONICAL_NAMES": "columns", "COLUMNS": "columns", "REQUIRED_NAMES": "columns",
    "Column": "columns", "ColumnSpec": "columns", "DataCard": "columns",
    "parse_column_mapping": "columns", "read_data_card": "columns",
    "Measurements": "load", "load_measurements": "load",
    "PreparedData": "prepared", "default_margin": "prepared", "prepare_data": "prepared",
    "slip_mask": "prepared", "with_smoothing": "prepared",
    "Phases": "preprocess", "bit_acceleration": "preprocess", "lowpass": "preprocess",
    "mean_cycle": "preprocess", "segment_cycles": "preprocess", "segment_phases": "preprocess",
    "stick_threshold": "preprocess",
    "UNITS": "units", "conversion_factor": "units", "known_units": "units", "to_si": "units",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'drillid.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"drillid.data.{module}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


__all__ = sorted(_WHERE)
