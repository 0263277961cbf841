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
from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.psd import PSDModel, psd_from_dict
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
        path = Path(path)
        document = read_toml(path, "parameter file")
        header = document.get("drillid", {})
        if header.get("kind") != KIND:
            raise ConfigError(
                f"{path} is not a drillid parameter file (its [drillid] table must say "
                f"kind = {KIND!r}); write one with `drillid calibrate` or copy "
                "calibration/paper.toml"
            )
        law_table = document.get("law")
        if not isinstance(law_table, dict) or "parameters" not in law_table:
            raise ConfigError(f"{path}: missing [law] table with [law.parameters.*] entries")
        law = BitRockLaw(tuple(law_table.get("effects", [])))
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
            values[name] = float(entry["value"])
            errors[name] = float(entry.get("std_error", math.nan))
            sources[name] = str(entry.get("source", ""))
        missing = [n for n in law.parameters.names if n not in values]
        if missing:
            raise ConfigError(f"{path}: missing value(s) for {', '.join(missing)}")
        psd = None
        if "psd" in document:
            table = document["psd"]
            psd = psd_from_dict({
                "model": table.get("model", "paper"),
                "parameters": {k: v["value"] if isinstance(v, dict) else v
                               for k, v in table.get("parameters", {}).items()},
            })
        return cls(law=law, values=values, std_errors=errors, psd=psd, sources=sources,
                   metadata=dict(document.get("source", {})),
                   string=dict(document.get("string", {})), path=path)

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
