"""Parameter files: the calibrated (or published) stochastic bit-rock model on disk.

One TOML format serves ``calibration/paper.toml`` and everything ``drillid calibrate`` writes;
every command taking ``--params`` reads it. Each parameter carries its unit, value, standard
error (``nan`` when unknown) and source::

    [drillid]
    version = "0.1.0"
    kind = "bit-rock parameters"

    [source]
    description = "..."
    data_file = "..."          # calibrated files: the data and its SHA-256
    data_sha256 = "..."

    [law]
    effects = ["hysteresis"]

    [law.parameters.b0]
    value = -3478.0
    unit = "N m"
    std_error = nan
    source = "paper, Eq. (11)"

    [psd]
    model = "paper"
    [psd.parameters.f0]
    value = 0.27
    ...

    [string]                   # optional: string-level values (dynamic calibration)
    file = "field_string.toml"
    damping_ratios = [...]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drillid import __version__
from drillid.data.units import file_number
from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.psd import PSDModel, get_psd_model, psd_from_dict
from drillid.model.string import StringDescription
from drillid.serialize import read_toml, write_toml

KIND = "bit-rock parameters"


@dataclass
class ModelParameters:
    """A bit-rock law with its parameter values, and optionally the PSD of eta.

    Attributes
    ----------
    law
        The law structure (base law + effects).
    values
        Value of every law parameter, by name.
    std_errors
        Standard errors by name (NaN when unknown).
    psd
        The PSD model of the fluctuation eta, or None for a deterministic law.
    sources
        Where each value comes from (a citation or "drillid calibrate on FILE").
    metadata
        ``[source]`` table: description, data file and its hash, fit summary.
    string
        ``[string]`` table: string file and dynamic-calibrated values, if any.
    """

    law: BitRockLaw
    values: dict[str, float]
    std_errors: dict[str, float] = field(default_factory=dict)
    psd: PSDModel | None = None
    sources: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    string: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def __post_init__(self) -> None:
        self.values = self.law.parameters.resolve(self.values)

    @classmethod
    def paper(cls) -> ModelParameters:
        from drillid.model.psd import PaperPSD

        law = BitRockLaw.named("paper")
        return cls(law=law, values=law.parameters.defaults(), psd=PaperPSD(),
                   sources={p.name: p.citation for p in law.parameters},
                   metadata={"description": "the paper's printed values"})

    # ------------------------------------------------------------------ reading
    @classmethod
    def read(cls, path: str | Path) -> ModelParameters:
        """Read a parameter file (the format of ``calibration/paper.toml``).

        Raises
        ------
        ConfigError
            Naming the file, the table and key, the value found and what was expected: for a
            file of another kind, missing or unknown parameters, a unit other than drillid's,
            a value that is not a number in its unit, or one outside its bounds.
        """
        path = Path(path)
        document = read_toml(path, "parameter file")
        header = document.get("drillid", {})
        if not isinstance(header, dict) or header.get("kind") != KIND:
            raise ConfigError(
                f"{path} is not a drillid parameter file (its [drillid] table must say "
                f"kind = {KIND!r}); write one with `drillid calibrate` or copy "
                "calibration/paper.toml"
            )
        law_table = document.get("law")
        if not isinstance(law_table, dict) or not isinstance(law_table.get("parameters"), dict):
            raise ConfigError(f"{path}: missing [law] table with [law.parameters.*] entries")
        effects = law_table.get("effects", [])
        if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
            raise ConfigError(
                f"{path}: [law] effects = {effects!r}; expected an array of effect names, "
                'such as ["hysteresis"]'
            )
        try:
            law = BitRockLaw(tuple(effects))
        except ConfigError as error:
            raise ConfigError(f"{path}: [law] effects: {error}") from error
        values, errors, sources = {}, {}, {}
        for name, entry in law_table["parameters"].items():
            if not isinstance(entry, dict) or "value" not in entry:
                raise ConfigError(f"{path}: [law.parameters.{name}] needs a `value`")
            if name not in law.parameters:
                raise ConfigError(
                    f"{path}: parameter {name!r} does not belong to the law "
                    f"{law.label} (its parameters: {', '.join(law.parameters.names)})"
                )
            expected_unit = law.parameters[name].unit
            if "unit" in entry and entry["unit"] != expected_unit:
                raise ConfigError(
                    f"{path}: parameter {name!r} is given in {entry['unit']!r} but drillid "
                    f"expects {expected_unit!r}; convert the value"
                )
            where = f"{path}: [law.parameters.{name}]"
            values[name] = file_number(entry["value"], f"{where} value", expected_unit)
            errors[name] = file_number(
                entry.get("std_error", math.nan), f"{where} std_error", expected_unit
            )
            sources[name] = str(entry.get("source", ""))
        missing = [n for n in law.parameters.names if n not in values]
        if missing:
            raise ConfigError(f"{path}: missing value(s) for {', '.join(missing)}")
        try:
            values = law.parameters.resolve(values)
        except ConfigError as error:
            raise ConfigError(f"{path}: [law.parameters]: {error}") from error
        psd = _read_psd(document["psd"], path) if "psd" in document else None
        return cls(law=law, values=values, std_errors=errors, psd=psd, sources=sources,
                   metadata=dict(document.get("source", {})),
                   string=_read_string_table(document.get("string", {}), path), path=path)

    # ------------------------------------------------------------------ writing
    def to_document(self) -> dict[str, Any]:
        law_parameters = {}
        for parameter in self.law.parameters:
            law_parameters[parameter.name] = {
                "value": float(self.values[parameter.name]),
                "unit": parameter.unit,
                "std_error": float(self.std_errors.get(parameter.name, math.nan)),
                "source": self.sources.get(parameter.name, parameter.citation),
            }
        document: dict[str, Any] = {
            "drillid": {"version": __version__, "kind": KIND},
            "source": {k: v for k, v in self.metadata.items() if v is not None},
            "law": {"effects": self.law.effect_names, "parameters": law_parameters},
        }
        if self.psd is not None:
            described = self.psd.to_dict()
            units = {p.name: p.unit for p in self.psd.parameters}
            document["psd"] = {
                "model": described["model"],
                "parameters": {
                    name: {"value": float(value), "unit": units.get(name, "")}
                    for name, value in described["parameters"].items()
                },
            }
        if self.string:
            document["string"] = self.string
        return document

    def write(self, path: str | Path) -> Path:
        return write_toml(path, self.to_document())

    def apply_to_string(self, string: StringDescription) -> StringDescription:
        """``string`` with the string-level values of the ``[string]`` table (dynamic
        calibration: modal damping ratios); unchanged when the table has none."""
        table = self.string or {}
        changes: dict[str, Any] = {}
        if "damping_ratios" in table:
            changes["damping_ratios"] = tuple(float(v) for v in table["damping_ratios"])
        if "damping_ratio_rest" in table:
            changes["damping_ratio_rest"] = float(table["damping_ratio_rest"])
        return string.with_options(**changes) if changes else string

    def with_values(self, values: Mapping[str, float]) -> ModelParameters:
        return ModelParameters(self.law, {**self.values, **values}, dict(self.std_errors),
                               self.psd, dict(self.sources), dict(self.metadata),
                               dict(self.string), self.path)


def _read_psd(table: Any, path: Path) -> PSDModel:
    """The ``[psd]`` table: a model name and its parameters, each a number or ``{value = ...}``."""
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: psd = {table!r} must be a table, [psd]")
    name = table.get("model", "paper")
    try:
        model = get_psd_model(name)
    except ConfigError as error:
        raise ConfigError(f"{path}: [psd] model: {error}") from error
    raw = table.get("parameters", {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: [psd] parameters = {raw!r} must be a table, [psd.parameters]")
    values = {}
    for key, entry in raw.items():
        unit = model.PARAMETERS[key].unit if key in model.PARAMETERS else None
        if isinstance(entry, dict):
            if "value" not in entry:
                raise ConfigError(f"{path}: [psd.parameters.{key}] needs a `value`")
            if unit is not None and "unit" in entry and entry["unit"] != unit:
                raise ConfigError(
                    f"{path}: PSD parameter {key!r} is given in {entry['unit']!r} but drillid "
                    f"expects {unit!r}; convert the value"
                )
            values[key] = file_number(entry["value"], f"{path}: [psd.parameters.{key}] value", unit)
        else:
            values[key] = file_number(entry, f"{path}: [psd.parameters] {key}", unit)
    try:
        return psd_from_dict({"model": name, "parameters": values})
    except ConfigError as error:
        raise ConfigError(f"{path}: [psd]: {error}") from error


def _read_string_table(table: Any, path: Path) -> dict[str, Any]:
    """The optional ``[string]`` table, its numbers checked (they set the string's damping)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: string = {table!r} must be a table, [string]")
    ratios = table.get("damping_ratios", [])
    if not isinstance(ratios, list):
        raise ConfigError(
            f"{path}: [string] damping_ratios = {ratios!r}; expected an array of dimensionless "
            "numbers, one per mode from the first"
        )
    checked = dict(table)
    if "damping_ratios" in table:
        checked["damping_ratios"] = [
            file_number(ratio, f"{path}: [string] damping_ratios[{index}]", "1")
            for index, ratio in enumerate(ratios)
        ]
    if "damping_ratio_rest" in table:
        checked["damping_ratio_rest"] = file_number(
            table["damping_ratio_rest"], f"{path}: [string] damping_ratio_rest", "1"
        )
    return checked
