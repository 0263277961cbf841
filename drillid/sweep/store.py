"""The results folder of a sweep: ``config.json`` plus a Parquet dataset written as results arrive.

Layout of ``DIR``::

    config.json            identity of the sweep (see SweepConfig.identity) and its hash
    results/part-*.parquet one file per finished task, one row per (Omega, sample)
    .lock                  held (flock) while a sweep writes; released when the process dies

Each part is written to a hidden temporary file and renamed into place, so a part is either
complete or absent, whatever the moment a sweep is killed. Resuming reads the (omega_index,
sample) pairs already stored and computes only the others; rows are never rewritten.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from drillid.errors import SweepError
from drillid.serialize import write_text_atomic
from drillid.sweep.plan import SweepConfig

logger = logging.getLogger(__name__)

__all__ = ["COLUMNS", "ResultStore", "SCHEMA"]

#: One row per realization. ``seed`` is ``"root/i/j"`` (see drillid.sweep.plan).
SCHEMA = pa.schema([
    ("omega_index", pa.int32()),
    ("omega", pa.float64()),
    ("sample", pa.int32()),
    ("seed", pa.string()),
    ("status", pa.string()),
    ("reason", pa.string()),
    ("gamma", pa.float64()),
    ("speed_min", pa.float64()),
    ("speed_max", pa.float64()),
    ("n_cycles", pa.int32()),
    ("n_stick", pa.int32()),
    ("stick_mean_s", pa.float64()),
    ("stick_max_s", pa.float64()),
    ("slip_mean_s", pa.float64()),
    ("period_s", pa.float64()),
    ("eta_std", pa.float64()),
])
COLUMNS = SCHEMA.names
CONFIG_FILE = "config.json"
RESULTS_FOLDER = "results"


class ResultStore:
    """Append-only Parquet results of one sweep configuration.

    Parameters
    ----------
    directory
        The sweep's output folder (created by :meth:`open`).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.results = self.directory / RESULTS_FOLDER
        self._lock_handle: Any = None

    # ------------------------------------------------------------------ opening
    def open(self, config: SweepConfig) -> ResultStore:
        """Create the folder or check that it holds the same configuration; take the lock.

        Raises :class:`SweepError` naming the differing settings when ``DIR`` was written by a
        different configuration, or when another sweep is writing into it.
        """
        if self.directory.exists() and not self.directory.is_dir():
            raise SweepError(f"{self.directory} exists and is not a folder; choose another --out")
        existing = self.read_config()
        if existing is None and self.directory.exists() and any(self.directory.iterdir()):
            raise SweepError(
                f"{self.directory} is not empty and holds no sweep ({CONFIG_FILE} missing); "
                "choose an empty or new --out folder"
            )
        if existing is not None:
            self.check_config(existing, config)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.results.mkdir(exist_ok=True)
        self._lock()
        if existing is None:
            write_text_atomic(self.directory / CONFIG_FILE,
                               json.dumps(config.to_document(), indent=2, sort_keys=True) + "\n")
        else:
            document = dict(existing)
            document["samples"] = max(int(existing.get("samples", 0)), config.samples)
            write_text_atomic(self.directory / CONFIG_FILE,
                               json.dumps(document, indent=2, sort_keys=True) + "\n")
        self._remove_temporaries()
        return self

    def read_config(self) -> dict[str, Any] | None:
        path = self.directory / CONFIG_FILE
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise SweepError(f"{path} is not valid JSON ({error}); it is not a drillid sweep "
                             "folder, or it was damaged: use another --out") from None

    @staticmethod
    def check_config(existing: Mapping[str, Any], config: SweepConfig) -> None:
        """Refuse to mix results of two configurations; the message lists what differs."""
        if existing.get("config_hash") == config.config_hash():
            return
        old = existing.get("identity", {})
        new = config.identity()
        differences = [
            f"{key}: stored {json.dumps(old.get(key))[:80]} vs requested "
            f"{json.dumps(new.get(key))[:80]}"
            for key in sorted(set(old) | set(new)) if old.get(key) != new.get(key)
        ]
        detail = "; ".join(differences) or "unknown difference (hash mismatch)"
        raise SweepError(
            "the results folder holds a sweep with a different configuration, and results are "
            f"never mixed ({detail}). Use a new --out folder, or rerun with the stored settings"
        )

    def _lock(self) -> None:
        handle = open(self.directory / ".lock", "w")  # noqa: SIM115 - held until close()
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            raise SweepError(
                f"another sweep is writing into {self.directory}; wait for it to finish or use "
                "another --out folder"
            ) from None
        self._lock_handle = handle

    def close(self) -> None:
        if self._lock_handle is not None:
            fcntl.flock(self._lock_handle, fcntl.LOCK_UN)
            self._lock_handle.close()
            self._lock_handle = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writing
    def append(self, rows: Iterable[Mapping[str, Any]]) -> Path | None:
        """Write ``rows`` as one new part file (atomically); returns its path."""
        rows = list(rows)
        if not rows:
            return None
        frame = pd.DataFrame(rows)
        missing = [c for c in COLUMNS if c not in frame]
        if missing:
            raise SweepError(f"result rows lack the column(s) {', '.join(missing)}")
        table = pa.Table.from_pandas(frame[COLUMNS], schema=SCHEMA, preserve_index=False)
        name = f"part-{uuid.uuid4().hex}.parquet"
        temporary = self.results / f".{name}.tmp"
        pq.write_table(table, temporary)
        # fsync before the rename: after a crash a visible part is a complete part.
        with open(temporary, "rb") as handle:
            os.fsync(handle.fileno())
        final = self.results / name
        os.replace(temporary, final)
        return final

    def _remove_temporaries(self) -> None:
        for leftover in self.results.glob(".*.tmp"):
            logger.info("removing %s left by an interrupted sweep", leftover)
            leftover.unlink(missing_ok=True)

    # ------------------------------------------------------------------ reading
    def parts(self) -> list[Path]:
        if not self.results.is_dir():
            return []
        return sorted(self.results.glob("part-*.parquet"))

    def table(self) -> pd.DataFrame:
        """Every stored row, sorted by (omega_index, sample)."""
        parts = self.parts()
        if not parts:
            return pd.DataFrame({name: pd.Series(dtype=field.type.to_pandas_dtype())
                                 for name, field in zip(COLUMNS, SCHEMA, strict=True)})
        table = pa.concat_tables([pq.read_table(p, schema=SCHEMA) for p in parts])
        frame = table.to_pandas()
        return frame.sort_values(["omega_index", "sample"], kind="stable").reset_index(drop=True)

    def done(self) -> set[tuple[int, int]]:
        """The (omega_index, sample) pairs already stored (failed realizations included: they
        are deterministic, rerunning them would fail the same way)."""
        frame = self.table()
        return set(zip(frame["omega_index"].tolist(), frame["sample"].tolist(), strict=True))
