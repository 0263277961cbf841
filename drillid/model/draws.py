"""Parameter draws: a table of parameter sets (one row each) with how they were made.

A posterior of the bit-rock law and of the PSD of eta (made by
:class:`drillid.identify.posterior.Posterior`) is handed to the design as draws: one row per
parameter set, one column per parameter name (every parameter of the law, fixed ones as
constants, and the PSD's ``f0, A0, a, b``). The file is CSV or Parquet, chosen by its
extension; the sampler's diagnostics travel with it (a ``# drillid-posterior: {json}`` first
line in CSV, the schema's key-value metadata in Parquet), so the design can refuse draws whose
sampler has not converged.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drillid.errors import ConfigError, DataError
from drillid.model.law import BitRockLaw
from drillid.model.psd import PaperPSD
from drillid.serialize import plain

logger = logging.getLogger(__name__)

__all__ = ["MIN_DRAWS", "PSD_COLUMNS", "ParameterDraws", "read_draws"]

#: Fewest draws a design accepts: fewer cannot represent a posterior's spread (the 5 % and
#: 95 % quantiles need at least 20 values to be more than the extremes).
MIN_DRAWS = 20

#: PSD columns of a draws table (Eq. 15's parameters; ``scale`` stays the model's).
PSD_COLUMNS = ("f0", "A0", "a", "b")

_CSV_HEADER = "# drillid-posterior: "
_PARQUET_KEY = b"drillid-posterior"


@dataclass
class ParameterDraws:
    """Draws of the law's and the PSD's parameters.

    Attributes
    ----------
    frame
        One row per draw; columns: the law's parameters, then :data:`PSD_COLUMNS`.
    metadata
        How the draws were made: ``method``, ``converged`` (bool), ``diagnostics`` (per
        parameter ``ess_bulk``, ``r_hat``), ``source`` (the record), ``law`` (its label).
    """

    frame: Any
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of draws."""
        return int(len(self.frame))

    @property
    def converged(self) -> bool:
        """True when the sampler that made the draws reported convergence."""
        return bool(self.metadata.get("converged", False))

    def law_values(self, row: int) -> dict[str, float]:
        """The law's parameter values of draw ``row`` (every column but the PSD's)."""
        record = self.frame.iloc[row]
        return {name: float(record[name]) for name in self.frame.columns
                if name not in PSD_COLUMNS}

    def psd_values(self, row: int) -> dict[str, float]:
        """The PSD's ``f0, A0, a, b`` of draw ``row``."""
        record = self.frame.iloc[row]
        return {name: float(record[name]) for name in PSD_COLUMNS}

    def check(self, law: BitRockLaw | None = None) -> ParameterDraws:
        """Validate the table (and its columns against ``law``); returns self.

        Raises
        ------
        DataError
            Fewer than :data:`MIN_DRAWS` rows, a non-finite value, a missing PSD column, or
            (with ``law``) a column that is not one of its parameters or a parameter without
            a column.
        """
        columns = [str(c) for c in self.frame.columns]
        missing_psd = [c for c in PSD_COLUMNS if c not in columns]
        if missing_psd:
            raise DataError(f"the draws have no column(s) {', '.join(missing_psd)}: a posterior "
                            "file holds the PSD's f0, A0, a, b beside the law's parameters "
                            "(write one with drillid calibrate DATA --posterior N "
                            "--posterior-out FILE)")
        if law is not None:
            names = list(law.parameters.names)
            unknown = [c for c in columns if c not in names and c not in PSD_COLUMNS]
            absent = [n for n in names if n not in columns]
            if unknown:
                raise DataError(f"the draws' column(s) {', '.join(unknown)} are not parameters "
                                f"of the law {law.label} ({', '.join(names)}): the file was "
                                "made for another law; give the matching --params or --law")
            if absent:
                raise DataError(f"the draws have no column for the law parameter(s) "
                                f"{', '.join(absent)} of {law.label}: the file was made for "
                                "another law; give the matching --params or --law")
        if self.n < MIN_DRAWS:
            raise DataError(f"the draws hold {self.n} rows; a design needs at least {MIN_DRAWS} "
                            "(use --posterior N with N >= 20 when calibrating)")
        values = self.frame.to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            rows, cols = np.nonzero(bad)
            raise DataError(f"draw {int(rows[0])} has a non-finite {columns[int(cols[0])]} "
                            f"({int(bad.sum())} non-finite values in all): remove those rows "
                            "or draw again")
        if (self.frame["f0"] <= 0).any():
            raise DataError("a draw has f0 <= 0 Hz: the PSD's break frequency must be positive")
        return self

    def psd(self, row: int, scale: float = 1.0) -> PaperPSD:
        """The PSD model of draw ``row``."""
        return PaperPSD(**self.psd_values(row), scale=scale)

    def write(self, path: str | Path) -> Path:
        """Write the draws to ``path`` (``.csv`` or ``.parquet``), atomically."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise ConfigError(f"posterior file {path}: the extension must be .csv or .parquet")
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(path.name + ".partial")
        text = json.dumps(plain(self.metadata), sort_keys=True)
        if suffix == ".csv":
            with open(partial, "w", encoding="utf-8", newline="") as handle:
                handle.write(_CSV_HEADER + text + "\n")
                self.frame.to_csv(handle, index=False, float_format="%.17g")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(self.frame, preserve_index=False)
            table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                                   _PARQUET_KEY: text.encode()})
            pq.write_table(table, partial)
        partial.replace(path)
        return path


def read_draws(path: str | Path, law: BitRockLaw | None = None) -> ParameterDraws:
    """Read and validate a draws file written by :meth:`ParameterDraws.write`.

    Raises
    ------
    DataError
        The file is missing or unreadable, or fails :meth:`ParameterDraws.check`.
    """
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise DataError(f"posterior file {path} does not exist")
    suffix = path.suffix.lower()
    metadata: dict[str, Any] = {}
    try:
        if suffix == ".csv":
            with open(path, encoding="utf-8") as handle:
                first = handle.readline()
            if first.startswith(_CSV_HEADER):
                metadata = json.loads(first[len(_CSV_HEADER):])
            frame = pd.read_csv(path, comment="#")
        elif suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            raw = (table.schema.metadata or {}).get(_PARQUET_KEY)
            metadata = json.loads(raw.decode()) if raw else {}
            frame = table.to_pandas()
        else:
            raise DataError(f"posterior file {path}: the extension must be .csv or .parquet")
    except (OSError, ValueError) as error:
        raise DataError(f"posterior file {path} cannot be read: {error}") from None
    try:
        frame = frame.astype(float)
    except (TypeError, ValueError):
        raise DataError(f"posterior file {path} has non-numeric values: every column is a "
                        "parameter value") from None
    return ParameterDraws(frame, metadata).check(law)

