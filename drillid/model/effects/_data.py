"""Helpers for effects whose constants come from the data (reference time, WOB, depth).

Some effects carry *data-derived constants*: numbers that fix the effect's reference point or
scale (the middle of the record, the median weight on bit) rather than describe physics. They
are ordinary parameters (so parameter files record them and simulations reproduce them), listed
in the effect's ``fixed`` class attribute, and set by the effect's ``guess(data)``. A fit must
hold them at the guessed values; only the remaining parameters are estimated.

This module holds the small pieces those effects share.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from drillid.errors import DataError


def column_of(data: Any, name: str, effect: str) -> np.ndarray:
    """Column ``name`` of ``data`` as a float array of its finite values.

    ``data`` may be a :class:`drillid.data.load.Measurements` (anything with a ``frame``), a
    :class:`pandas.DataFrame` or a mapping of arrays.

    Raises
    ------
    DataError
        If the column is absent or has no finite value; the message names the effect that needs
        it.
    """
    frame = getattr(data, "frame", data)
    if isinstance(frame, Mapping) or hasattr(frame, "columns"):
        present = list(frame.keys()) if isinstance(frame, Mapping) else list(frame.columns)
        if name not in present:
            raise DataError(
                f"effect {effect!r} needs the column {name!r}, which the data lacks (it has: "
                f"{', '.join(map(str, present))}); map it with --columns or drop the effect"
            )
        values = np.asarray(frame[name], dtype=float)
    else:
        raise DataError(
            f"effect {effect!r}: cannot read column {name!r} from a {type(data).__name__}; "
            "pass Measurements, a pandas DataFrame or a mapping of arrays"
        )
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise DataError(f"effect {effect!r}: column {name!r} has no finite value")
    return values


def centre_and_half_span(values: np.ndarray) -> tuple[float, float]:
    """Midpoint and half-range of ``values`` (half-range floored so it is never zero).

    With these, ``(x - centre) / half_span`` runs from -1 to 1 over the record, so a drift
    coefficient reads directly as the relative change from the middle to either end.
    """
    low, high = float(np.min(values)), float(np.max(values))
    half_span = 0.5 * (high - low)
    return 0.5 * (low + high), max(half_span, 1e-9 * max(abs(low), abs(high), 1.0))
