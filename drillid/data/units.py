"""Unit registry for measurement channels, and numbers with units read from files.

Every channel is converted to SI on load, so the rest of drillid never sees a unit string. Each
physical quantity has its own small registry: a unit name is only meaningful together with the
quantity it measures (``"m"`` is a length, never a time), which lets error messages list exactly
the units that would have been accepted.

:func:`file_number` checks one number of a description file (a string section's length, a law
parameter in a parameter file), so that a value typed wrongly is reported with the file, the key,
what was found and the number expected in its unit.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import numpy.typing as npt

from drillid.errors import ConfigError, DataError

#: Factor that converts one unit of each quantity to its SI unit (the first entry of each dict).
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1.0e-3},
    "angular_speed": {"rad/s": 1.0, "rpm": 2.0 * math.pi / 60.0, "deg/s": math.pi / 180.0},
    "torque": {"N m": 1.0, "kN m": 1.0e3},
    "force": {"N": 1.0, "kN": 1.0e3},
    "length": {"m": 1.0, "ft": 0.3048},
}

# Spellings that mean the same unit. Keys are normalised with :func:`_normalise` so "Nm", "N.m",
# "N m", "N*m" and "N·m" all land on the same entry.
_ALIASES: dict[str, dict[str, str]] = {
    "time": {"sec": "s", "second": "s", "seconds": "s", "msec": "ms"},
    "angular_speed": {"rad/sec": "rad/s", "rev/min": "rpm", "r/min": "rpm", "deg/sec": "deg/s"},
    "torque": {},
    "force": {},
    "length": {"feet": "ft", "foot": "ft"},
}


def _normalise(unit: str) -> str:
    """Case- and separator-insensitive form of a unit string (``"kN.m"`` -> ``"knm"``)."""
    return re.sub(r"[\s.*·_]+", "", unit).lower()


def _lookup_table(quantity: str) -> dict[str, str]:
    table = {_normalise(name): name for name in UNITS[quantity]}
    table.update({_normalise(alias): name for alias, name in _ALIASES[quantity].items()})
    return table


def si_unit(quantity: str) -> str:
    """Return the SI unit in which drillid stores ``quantity`` (for instance ``"rad/s"``)."""
    _check_quantity(quantity)
    return next(iter(UNITS[quantity]))


def known_units(quantity: str) -> list[str]:
    """Return the unit names accepted for ``quantity``, SI unit first."""
    _check_quantity(quantity)
    return list(UNITS[quantity])


def canonical_unit(quantity: str, unit: str) -> str:
    """Return the registry spelling of ``unit`` (``"Nm"`` -> ``"N m"``).

    Raises
    ------
    DataError
        If ``unit`` is not a known unit of ``quantity``; the message lists the known units.
    """
    _check_quantity(quantity)
    name = _lookup_table(quantity).get(_normalise(unit))
    if name is None:
        raise DataError(
            f"unknown {quantity.replace('_', ' ')} unit {unit!r}; known units: "
            f"{', '.join(known_units(quantity))}"
        )
    return name


def conversion_factor(quantity: str, unit: str) -> float:
    """Return the factor that converts values in ``unit`` to the SI unit of ``quantity``."""
    return UNITS[quantity][canonical_unit(quantity, unit)]


def to_si(values: npt.ArrayLike, quantity: str, unit: str) -> np.ndarray:
    """Return ``values`` (given in ``unit``) converted to SI as a float64 array."""
    return np.asarray(values, dtype=np.float64) * conversion_factor(quantity, unit)


def _check_quantity(quantity: str) -> None:
    if quantity not in UNITS:
        raise DataError(f"unknown quantity {quantity!r}; known quantities: {', '.join(UNITS)}")


def _toml_text(value: Any) -> str:
    """``value`` as it would be written in a TOML file, with what kind of TOML value it is."""
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f'"{value}" (a string)'
    if isinstance(value, list | tuple):
        return f"{list(value)!r} (an array)"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, float):
        return f"{value!r} (a float)"
    return repr(value)


def file_number(value: Any, where: str, unit: str | None = None, *, integer: bool = False) -> Any:
    """Check that a value read from a description file is a number, and return it.

    TOML types its values, so a quoted ``"0.27"`` is a string, ``true`` a boolean (which Python
    would quietly take as 1) and ``[1, 2]`` an array; each is refused rather than converted, with
    a message that names the place, the value found and the number expected.

    Parameters
    ----------
    value
        The value as read (:func:`drillid.serialize.read_toml`).
    where
        File and key, for instance ``"paper.toml: [law.parameters.b0] value"``.
    unit
        Unit the number is expected in (``"1"`` for dimensionless); None to say nothing of it.
    integer
        Expect a whole number (an element count) rather than any number.

    Returns
    -------
    float or int
        ``float(value)``, or ``value`` itself when ``integer``.

    Raises
    ------
    ConfigError
        ``"<where> = <value> (<kind>); expected <a number in unit>"``.
    """
    # bool is a subclass of int in Python, so it has to be refused by name.
    if integer:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        expected = "a whole number (an integer, without a decimal point)"
    else:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if unit is None:
            expected = "a number"
        elif unit == "1":
            expected = "a dimensionless number"
        else:
            expected = f"a number in {unit}"
    hint = "; write it without quotes" if isinstance(value, str) else ""
    raise ConfigError(f"{where} = {_toml_text(value)}; expected {expected}{hint}")
