"""Canonical measurement columns, column mappings and data cards.

A measurement file names its channels however its logger did (``Bit_Speed_Sample_175_complete``
in RPM, say). drillid works on a fixed set of canonical columns in SI units; a *column mapping*
says which source column feeds which canonical column and in which unit it was recorded. A
mapping comes from the ``--columns`` command-line string or from the ``[columns]`` table of a TOML
*data card*, which also records where the data came from and whether it is synthetic, so a fit
can always be traced back to its input.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drillid.data.units import canonical_unit, si_unit
from drillid.errors import DataError
from drillid.serialize import read_toml

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Column:
    """A canonical measurement column.

    Parameters
    ----------
    key
        Short key used in mappings (``"bit_speed"``).
    name
        Column name in :attr:`Measurements.frame` (``"bit_speed_rad_s"``).
    quantity
        Physical quantity, a key of :data:`drillid.data.units.UNITS`.
    required
        Whether every measurement file must provide it.
    description
        One line saying what the channel is.
    """

    key: str
    name: str
    quantity: str
    required: bool
    description: str

    @property
    def unit(self) -> str:
        """SI unit of the column."""
        return si_unit(self.quantity)


COLUMNS: dict[str, Column] = {
    column.key: column
    for column in (
        Column("time", "time_s", "time", True, "sample time"),
        Column("bit_speed", "bit_speed_rad_s", "angular_speed", True, "angular speed of the bit"),
        Column(
            "torque_on_bit",
            "torque_on_bit_Nm",
            "torque",
            True,
            "resisting torque on the bit, positive as sensors report it",
        ),
        Column("top_speed", "top_speed_rad_s", "angular_speed", False, "top-drive angular speed"),
        Column("wob", "wob_N", "force", False, "weight on bit"),
        Column("top_torque", "top_torque_Nm", "torque", False, "torque at the top drive"),
        Column("depth", "depth_m", "length", False, "bit depth"),
    )
}

#: Canonical column names in frame order.
CANONICAL_NAMES: list[str] = [column.name for column in COLUMNS.values()]
REQUIRED_NAMES: list[str] = [column.name for column in COLUMNS.values() if column.required]
_BY_NAME: dict[str, Column] = {column.name: column for column in COLUMNS.values()}

COLUMNS_SYNTAX = (
    "--columns 'time=NAME[:s],bit_speed=NAME[:rpm],torque_on_bit=NAME[:N m],...' "
    f"(keys: {', '.join(COLUMNS)})"
)


def column_for(key: str) -> Column:
    """Return the :class:`Column` for a short key or a canonical name.

    Raises
    ------
    DataError
        If ``key`` is neither; the message lists the valid keys.
    """
    if key in COLUMNS:
        return COLUMNS[key]
    if key in _BY_NAME:
        return _BY_NAME[key]
    raise DataError(f"unknown column key {key!r}; valid keys: {', '.join(COLUMNS)}")


@dataclass(frozen=True)
class ColumnSpec:
    """Where one canonical column comes from.

    Parameters
    ----------
    key
        Short key of the canonical column.
    source
        Name of the column (or MATLAB variable) in the file.
    unit
        Unit the source is recorded in, spelled as in the unit registry.
    """

    key: str
    source: str
    unit: str

    @property
    def column(self) -> Column:
        return COLUMNS[self.key]


def make_spec(key: str, source: str, unit: str | None = None) -> ColumnSpec:
    """Build a validated :class:`ColumnSpec`; ``unit=None`` means the SI unit."""
    column = column_for(key.strip())
    source = source.strip()
    if not source:
        raise DataError(f"column {column.key!r}: empty source name; expected {COLUMNS_SYNTAX}")
    unit = column.unit if unit is None or not unit.strip() else unit
    return ColumnSpec(column.key, source, canonical_unit(column.quantity, unit.strip()))


def parse_column_mapping(text: str) -> dict[str, ColumnSpec]:
    """Parse the command-line mapping ``key=source[:unit],key=source[:unit],...``.

    Examples
    --------
    >>> mapping = parse_column_mapping("time=T,bit_speed=Speed:rpm")
    >>> mapping["bit_speed"].unit
    'rpm'
    """
    mapping: dict[str, ColumnSpec] = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        if "=" not in item:
            raise DataError(f"column mapping item {item!r} has no '='; expected {COLUMNS_SYNTAX}")
        key, rest = (part.strip() for part in item.split("=", 1))
        source, unit = rest.rsplit(":", 1) if ":" in rest else (rest, None)
        spec = make_spec(key, source, unit)
        _add(mapping, spec)
    if not mapping:
        raise DataError(f"empty column mapping; expected {COLUMNS_SYNTAX}")
    return mapping


def normalise_mapping(
    columns: str | Mapping[str, Any] | None,
) -> dict[str, ColumnSpec] | None:
    """Turn any accepted mapping form into ``{key: ColumnSpec}``.

    Accepted forms: ``None``; the command-line string; a mapping whose values are
    :class:`ColumnSpec`, ``"source[:unit]"`` strings, ``(source, unit)`` pairs or
    ``{"name": ..., "unit": ...}`` tables (the data-card form).
    """
    if columns is None:
        return None
    if isinstance(columns, str):
        return parse_column_mapping(columns)
    mapping: dict[str, ColumnSpec] = {}
    for key, value in columns.items():
        if isinstance(value, ColumnSpec):
            spec = make_spec(key, value.source, value.unit)
        elif isinstance(value, str):
            source, unit = value.rsplit(":", 1) if ":" in value else (value, None)
            spec = make_spec(key, source, unit)
        elif isinstance(value, tuple | list) and len(value) == 2:
            spec = make_spec(key, str(value[0]), str(value[1]))
        elif isinstance(value, Mapping):
            unknown = sorted(set(value) - {"name", "unit"})
            if unknown or "name" not in value:
                raise DataError(
                    f'column {key!r}: expected a table {{name = "...", unit = "..."}}, got '
                    f"keys {sorted(value)}"
                )
            spec = make_spec(key, str(value["name"]), value.get("unit"))
        else:
            raise DataError(f"column {key!r}: cannot read mapping value {value!r}")
        _add(mapping, spec)
    return mapping


def _add(mapping: dict[str, ColumnSpec], spec: ColumnSpec) -> None:
    if spec.key in mapping:
        raise DataError(f"column {spec.key!r} is mapped twice")
    mapping[spec.key] = spec


def resolve_columns(
    available: Iterable[str], mapping: Mapping[str, ColumnSpec] | None
) -> dict[str, ColumnSpec]:
    """Decide which source column feeds each canonical column.

    Explicit entries of ``mapping`` win; any canonical column not mapped is taken from a source
    column carrying its canonical name (already in SI), so a file written by drillid needs no
    mapping at all.

    Raises
    ------
    DataError
        If a mapped source column is absent or a required column cannot be found. The message lists
        the available columns and shows the ``--columns`` syntax.
    """
    available = list(available)
    present = set(available)
    resolved: dict[str, ColumnSpec] = {}
    for key, column in COLUMNS.items():
        if mapping is not None and key in mapping:
            resolved[key] = mapping[key]
        elif column.name in present:
            resolved[key] = ColumnSpec(key, column.name, column.unit)
    absent = [spec for spec in resolved.values() if spec.source not in present]
    missing = [c for c in COLUMNS.values() if c.required and c.key not in resolved]
    if absent or missing:
        problems = [f"mapped column {s.source!r} (for {s.key}) is not in the file" for s in absent]
        problems += [f"required column {c.name!r} ({c.description}) is missing" for c in missing]
        raise DataError(
            "; ".join(problems)
            + f". Available columns: {', '.join(map(str, available)) or '(none)'}. "
            f"Map them with {COLUMNS_SYNTAX}"
        )
    return resolved


_CARD_DATA_KEYS = {"file", "description", "synthetic", "sample_rate_hz", "source", "how_made"}


@dataclass(frozen=True)
class DataCard:
    """A TOML data card: which file, what it is, and how its columns map.

    Example card::

        [data]
        file = "175_completo_1.mat"          # relative to the card
        description = "UFRJ lab rig, 2018"
        synthetic = false
        sample_rate_hz = 1000
        source = "thiagoritto/drillstring"

        [columns]
        time = {name = "Time_Sample_175_complete", unit = "s"}
        bit_speed = {name = "Bit_Speed_Sample_175_complete", unit = "rpm"}
        torque_on_bit = {name = "Bit_Torque_Sample_175_complete", unit = "N m"}

    ``synthetic`` is required: whoever writes the card must say whether the data is real, so a
    calibration on simulated data can never pass for one on measurements.

    ``hidden_effect`` is the ``hidden_effect`` of a generated record's ``[data.how_made]``
    table (``"none"`` when nothing was hidden; None when the card does not say): what a blind
    diagnosis can be checked against afterwards, never an input of one.
    """

    path: Path
    file: Path
    synthetic: bool
    description: str = ""
    sample_rate_hz: float | None = None
    source: str = ""
    how_made: str = ""
    columns: dict[str, ColumnSpec] | None = field(default=None)
    hidden_effect: str | None = None

    def metadata(self) -> dict[str, Any]:
        """Card fields as plain values, for reports."""
        return {
            "card": str(self.path),
            "file": str(self.file),
            "description": self.description,
            "synthetic": self.synthetic,
            "sample_rate_hz": self.sample_rate_hz,
            "source": self.source,
            "how_made": self.how_made,
            "hidden_effect": self.hidden_effect,
        }


def read_data_card(path: str | Path) -> DataCard:
    """Read a TOML data card; its ``file`` is resolved relative to the card's folder.

    Raises
    ------
    DataError
        If the card is missing, not valid TOML, has unknown tables or keys, or lacks ``file`` or
        ``synthetic``.
    """
    path = Path(path)
    content = read_toml(path, "data card", DataError)
    unknown_tables = sorted(set(content) - {"data", "columns"})
    if unknown_tables:
        raise DataError(
            f"data card {path}: unknown table(s) {', '.join(unknown_tables)}; "
            "valid tables: data, columns"
        )
    data = content.get("data", {})
    unknown = sorted(set(data) - _CARD_DATA_KEYS)
    if unknown:
        raise DataError(
            f"data card {path}: unknown key(s) {', '.join(unknown)} in [data]; "
            f"valid keys: {', '.join(sorted(_CARD_DATA_KEYS))}"
        )
    for key in ("file", "synthetic"):
        if key not in data:
            raise DataError(f"data card {path}: [data] must set {key!r}")
    if not isinstance(data["synthetic"], bool):
        raise DataError(f"data card {path}: 'synthetic' must be true or false")
    rate = data.get("sample_rate_hz")
    if rate is not None and not (
        isinstance(rate, int | float) and math.isfinite(rate) and rate > 0
    ):
        raise DataError(f"data card {path}: sample_rate_hz must be a positive number, got {rate!r}")
    try:
        columns = normalise_mapping(content["columns"]) if "columns" in content else None
    except DataError as error:
        raise DataError(f"data card {path}: {error}") from error
    return DataCard(
        path=path,
        file=(path.parent / str(data["file"])).resolve(),
        synthetic=data["synthetic"],
        description=str(data.get("description", "")),
        sample_rate_hz=None if rate is None else float(rate),
        source=str(data.get("source", "")),
        how_made=str(data.get("how_made", "")),
        columns=columns,
        hidden_effect=_hidden_effect(data.get("how_made")),
    )


def _hidden_effect(how_made: Any) -> str | None:
    """``hidden_effect`` of a card's ``[data.how_made]`` table; None when it does not say."""
    if isinstance(how_made, dict) and isinstance(how_made.get("hidden_effect"), str):
        return how_made["hidden_effect"]
    return None
