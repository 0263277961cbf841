"""Load measurement records into canonical, checked, SI-unit form.

:func:`load_measurements` is the one entry point: it reads CSV, Parquet, MATLAB ``.mat`` or a
TOML data card, maps and converts columns, and runs every check in turn. Problems that make the
record unusable raise :class:`~drillid.errors.DataError`; problems confined to some samples
(non-finite values under ``nan_policy="mask"``, sensor glitches) mask those samples and are
listed in :attr:`Measurements.report`, which is also logged.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from drillid.data.checks import (
    check_speed_units,
    check_time,
    check_torque_units,
    describe_irregularity,
    describe_mask,
    detect_glitches,
    fill_gaps,
    resample_uniform,
    sampling_rate,
)
from drillid.data.columns import (
    CANONICAL_NAMES,
    COLUMNS,
    ColumnSpec,
    DataCard,
    normalise_mapping,
    read_data_card,
    resolve_columns,
)
from drillid.data.preprocess import segment_cycles, segment_phases
from drillid.data.units import to_si
from drillid.errors import DataError

logger = logging.getLogger(__name__)

SUPPORTED_SUFFIXES = (".csv", ".parquet", ".pq", ".mat", ".toml")


@dataclass
class Measurements:
    """A checked measurement record.

    Attributes
    ----------
    frame
        Canonical columns (see :data:`drillid.data.columns.COLUMNS`) in SI units, float64.
        Masked samples keep their raw values (NaN stays NaN); use :attr:`valid`.
    valid
        Boolean array, False where any flag is set.
    flags
        Boolean DataFrame, one column per reason: ``nan:<column>``, ``spike:<column>``,
        ``stuck:<column>``, ``erratic:<column>``.
    source
        Path of the data file.
    sha256
        SHA-256 of the data file's bytes, so a result can be tied to its exact input.
    sample_rate_hz
        Uniform sample rate of ``frame``.
    report
        Human-readable findings, in the order the checks ran.
    metadata
        Column mapping used, data-card fields, resampling and cycle counts.
    """

    frame: pd.DataFrame
    valid: np.ndarray
    flags: pd.DataFrame
    source: Path
    sha256: str
    sample_rate_hz: float
    report: list[str] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_masked(self) -> int:
        """Number of masked samples."""
        return int((~self.valid).sum())

    def valid_for(self, *columns: str) -> np.ndarray:
        """Mask of samples whose flags on the given canonical columns are all clear.

        A top-speed glitch makes a sample invalid overall, but a fit that uses only bit speed and
        torque may still use it: ``m.valid_for("bit_speed_rad_s", "torque_on_bit_Nm")``.
        """
        unknown = sorted(set(columns) - set(self.frame.columns))
        if unknown:
            raise DataError(
                f"unknown column(s) {', '.join(unknown)}; frame has {', '.join(self.frame)}"
            )
        keep = np.ones(len(self.frame), dtype=bool)
        for reason in self.flags.columns:
            if reason.split(":", 1)[-1] in columns:
                keep &= ~self.flags[reason].to_numpy()
        return keep

    def summary(self) -> dict[str, Any]:
        """Plain-value summary for reports and logs."""
        time = self.frame["time_s"].to_numpy()
        return {
            "source": str(self.source),
            "sha256": self.sha256,
            "n_samples": len(self.frame),
            "sample_rate_hz": self.sample_rate_hz,
            "start_s": float(time[0]),
            "end_s": float(time[-1]),
            "columns": list(self.frame.columns),
            "n_masked": self.n_masked,
            "masked_fraction": self.n_masked / len(self.frame),
            "flags": {reason: int(mask.sum()) for reason, mask in self.flags.items() if mask.any()},
            "n_cycles": self.metadata.get("n_cycles"),
            "report": list(self.report),
        }


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _read_mat(path: Path) -> dict[str, np.ndarray]:
    with path.open("rb") as handle:
        header = handle.read(128)
    if header.startswith(b"MATLAB 7.3") or b"\x89HDF" in header[:8] or _is_hdf5(path):
        return _read_mat_hdf5(path)
    from scipy.io import loadmat

    try:
        content = loadmat(path, squeeze_me=False)
    except (ValueError, TypeError, OSError, NotImplementedError) as error:
        raise DataError(f"cannot read MATLAB file {path}: {error}") from error
    return {
        name: value
        for name, value in content.items()
        if not name.startswith("__") and isinstance(value, np.ndarray)
    }


def _is_hdf5(path: Path) -> bool:
    # MATLAB v7.3 files are HDF5 with a 512-byte user block holding the MATLAB header.
    with path.open("rb") as handle:
        handle.seek(512)
        return handle.read(8) == b"\x89HDF\r\n\x1a\n"


def _read_mat_hdf5(path: Path) -> dict[str, np.ndarray]:
    try:
        import h5py
    except ImportError as error:
        raise DataError(
            f"{path} is a MATLAB v7.3 (HDF5) file, which scipy cannot read. Install h5py "
            "(pip install h5py), or re-save it in MATLAB with save(..., '-v7')"
        ) from error
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as handle:
        for name, item in handle.items():
            if isinstance(item, h5py.Dataset) and item.dtype.kind in "fiub":
                # HDF5 stores MATLAB arrays transposed; vectors only need flattening.
                out[name] = np.asarray(item).T
    return out


def _read_table(path: Path) -> tuple[dict[str, np.ndarray], list[str]]:
    """Read a data file into ``{column: 1-d array}`` plus the column order."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            table = pd.read_csv(path, skipinitialspace=True)
        elif suffix in (".parquet", ".pq"):
            table = pd.read_parquet(path)
        elif suffix == ".mat":
            return _mat_columns(path)
        else:
            raise DataError(
                f"cannot read {path}: unsupported file type {suffix!r}; supported: "
                f"{', '.join(SUPPORTED_SUFFIXES)}"
            )
    except DataError:
        raise
    except Exception as error:  # pandas and pyarrow raise many unrelated types on bad files
        raise DataError(f"cannot read {path} as {suffix[1:]}: {error}") from error
    table.columns = [str(name).strip() for name in table.columns]
    return {name: table[name].to_numpy() for name in table.columns}, list(table.columns)


def _mat_columns(path: Path) -> tuple[dict[str, np.ndarray], list[str]]:
    variables = _read_mat(path)
    columns: dict[str, np.ndarray] = {}
    for name, value in variables.items():
        if value.dtype.kind not in "fiub":
            continue
        # MATLAB saves vectors as (N, 1) or (1, N); anything else is not a channel.
        if value.ndim == 2 and 1 in value.shape and value.size > 1:
            columns[name] = value.reshape(-1)
        elif value.ndim == 1 and value.size > 1:
            columns[name] = value
    if not columns:
        raise DataError(
            f"{path} holds no numeric vector variables (found: {', '.join(variables) or 'none'})"
        )
    return columns, list(columns)


def _canonical_frame(table: dict[str, np.ndarray], resolved: dict[str, ColumnSpec]) -> pd.DataFrame:
    lengths = {spec.source: table[spec.source].size for spec in resolved.values()}
    if len(set(lengths.values())) > 1:
        listing = ", ".join(f"{name} ({size})" for name, size in lengths.items())
        raise DataError(f"mapped columns have different lengths: {listing}")
    out: dict[str, np.ndarray] = {}
    for key, spec in resolved.items():
        column = COLUMNS[key]
        raw = table[spec.source]
        try:
            numbers = np.asarray(pd.to_numeric(pd.Series(raw), errors="raise"), dtype=np.float64)
        except (ValueError, TypeError) as error:
            raise DataError(
                f"column {spec.source!r} (for {column.name}) is not numeric: {error}"
            ) from error
        out[column.name] = to_si(numbers, column.quantity, spec.unit)
    return pd.DataFrame({name: out[name] for name in CANONICAL_NAMES if name in out})


def _note(report: list[str], message: str, level: int = logging.INFO) -> None:
    report.append(message)
    logger.log(level, message)


def load_measurements(
    path: str | Path,
    columns: str | Mapping[str, Any] | None = None,
    *,
    nan_policy: Literal["error", "mask"] = "error",
    resample_hz: float | None = None,
    check_units: bool = True,
    min_cycles: int = 3,
    glitches: bool = True,
    time_window: tuple[float, float] | None = None,
) -> Measurements:
    """Load, map, convert and check a measurement record.

    Parameters
    ----------
    path
        A ``.csv``, ``.parquet``, ``.mat`` (MATLAB v5/v7; v7.3 needs h5py) or ``.toml`` data card.
    columns
        Column mapping: the ``--columns`` string ``key=source[:unit],...``, or a dict (see
        :func:`drillid.data.columns.normalise_mapping`). Overrides a card's ``[columns]``.
        Unmapped canonical columns are taken from columns already carrying canonical names.
    nan_policy
        ``"error"``: any NaN/inf in a channel raises. ``"mask"``: such samples are flagged
        ``nan:<column>`` and excluded through :attr:`Measurements.valid`.
    resample_hz
        If given, interpolate linearly onto a uniform grid at this rate (needed for irregular
        time; see :func:`drillid.data.checks.resample_uniform`). Without it irregular sampling
        raises.
    check_units
        Refuse angular speeds that look like rpm declared as rad/s, and torques that look
        like kN m read as N m (or N m declared as kN m); see
        :func:`drillid.data.checks.check_torque_units`.
    min_cycles
        Fewest complete stick-slip cycles (:func:`drillid.data.preprocess.segment_cycles`)
        required; 0 disables the check (for instance for records without stick-slip).
    glitches
        Run the spike, stuck-channel and erratic-channel detectors and mask what they find.
    time_window
        ``(start_s, end_s)``: keep only samples with start <= time <= end before checking, for
        instance the UFRJ authors' calibration window (37, 41).

    Returns
    -------
    Measurements

    Raises
    ------
    DataError
        For every problem that makes the record unusable; the message names it and the fix.
    """
    path = Path(path)
    if not path.exists():
        raise DataError(f"measurement file {path} does not exist")
    if not path.is_file():
        raise DataError(f"measurement path {path} is not a file")
    if nan_policy not in ("error", "mask"):
        raise DataError(f"nan_policy must be 'error' or 'mask', got {nan_policy!r}")
    report: list[str] = []
    metadata: dict[str, Any] = {}
    mapping = normalise_mapping(columns)
    card: DataCard | None = None
    if path.suffix.lower() == ".toml":
        card = read_data_card(path)
        metadata["card"] = card.metadata()
        if mapping is None:
            mapping = card.columns
        elif card.columns is not None:
            _note(report, f"column mapping given explicitly; ignoring the [columns] of {path}")
        path = card.file
        if not path.exists():
            raise DataError(f"data card {card.path} points to {path}, which does not exist")
        if card.synthetic:
            _note(report, f"data card says the data is synthetic: {card.description}")
    table, order = _read_table(path)
    resolved = resolve_columns(order, mapping)
    metadata["columns"] = {
        COLUMNS[key].name: {"source": spec.source, "unit": spec.unit}
        for key, spec in resolved.items()
    }
    frame = _canonical_frame(table, resolved)
    sources = {COLUMNS[key].name: spec.source for key, spec in resolved.items()}

    if time_window is not None:
        start, end = time_window
        time = frame["time_s"].to_numpy()
        inside = (time >= start) & (time <= end)
        if inside.sum() < 2:
            raise DataError(
                f"time window {start}-{end} s holds {int(inside.sum())} sample(s); the record "
                f"spans {np.nanmin(time):.6g}-{np.nanmax(time):.6g} s"
            )
        frame = frame[inside].reset_index(drop=True)
        _note(report, f"kept time window {start}-{end} s ({int(inside.sum())} samples)")

    time = frame["time_s"].to_numpy()
    check_time(time)

    masks: dict[str, np.ndarray] = {}
    for name in frame.columns:
        if name == "time_s":
            continue
        bad = ~np.isfinite(frame[name].to_numpy())
        if not bad.any():
            continue
        first = int(np.flatnonzero(bad)[0])
        if nan_policy == "error":
            raise DataError(
                f"column {name} (source {sources[name]!r}) has {int(bad.sum())} NaN/inf "
                f"value(s), first at index {first} (t = {time[first]:.6g} s); fix the file or "
                "load with nan_policy='mask' to exclude those samples"
            )
        masks[f"nan:{name}"] = bad
        _note(
            report,
            f"masked {int(bad.sum())} NaN/inf sample(s) in {name}, first at t = "
            f"{time[first]:.6g} s",
            logging.WARNING,
        )

    rate, regular = sampling_rate(time)
    if not regular:
        if resample_hz is None:
            raise DataError(
                f"irregular sampling: {describe_irregularity(time)}. Load with resample_hz=... "
                "to interpolate onto a uniform grid"
            )
        _note(report, f"irregular sampling: {describe_irregularity(time)}", logging.WARNING)
    if resample_hz is not None and (not regular or abs(resample_hz - rate) > 1e-9 * rate):
        frame, masks = resample_uniform(frame, masks, resample_hz)
        _note(
            report,
            f"resampled by linear interpolation from about {rate:.6g} Hz onto a uniform "
            f"{resample_hz:.6g} Hz grid ({len(frame)} samples)",
        )
        rate = float(resample_hz)
        time = frame["time_s"].to_numpy()
    metadata["resampled_hz"] = resample_hz
    if card is not None and card.sample_rate_hz is not None and resample_hz is None:
        if abs(card.sample_rate_hz - rate) > 0.01 * rate:
            raise DataError(
                f"data card {card.path} says sample_rate_hz = {card.sample_rate_hz} but the time "
                f"column gives {rate:.6g} Hz; correct the card or the time unit"
            )

    if check_units:
        check_speed_units(frame, sources)
        check_torque_units(frame, sources)

    if glitches:
        found = detect_glitches(frame, rate)
        for reason, mask in found.items():
            if mask.any():
                _note(report, f"{reason}: masked {describe_mask(mask, time)}", logging.WARNING)
        masks.update(found)

    flags = pd.DataFrame(masks, index=frame.index, dtype=bool)
    valid = ~flags.any(axis=1).to_numpy() if masks else np.ones(len(frame), dtype=bool)
    if not valid.any():
        raise DataError("every sample is masked; nothing usable is left in the record")

    if min_cycles > 0:
        # Only the bit-speed flags matter here: a top-speed glitch says nothing about the bit.
        speed_flags = [reason for reason in flags.columns if reason.endswith(":bit_speed_rad_s")]
        speed_valid = ~flags[speed_flags].any(axis=1).to_numpy()
        speed = fill_gaps(frame["bit_speed_rad_s"].to_numpy(), speed_valid)
        phases = segment_phases(speed, time=time, sample_rate_hz=rate)
        cycles = segment_cycles(time, speed, phases)
        metadata["n_cycles"] = len(cycles)
        metadata["stick_threshold_rad_s"] = phases.threshold_rad_s
        if len(cycles) < min_cycles:
            raise DataError(
                f"too few stick-slip cycles: found {len(cycles)} complete cycle(s) (slip onset to "
                f"next slip onset, stick threshold {phases.threshold_rad_s:.3g} rad/s), "
                f"min_cycles = {min_cycles}. Use a longer record or time window, or lower "
                "min_cycles (0 disables the check; `--min-cycles 0` on the command line) if the "
                "record has no stick-slip"
            )
        _note(
            report,
            f"found {len(cycles)} complete stick-slip cycle(s) "
            f"(stick threshold {phases.threshold_rad_s:.3g} rad/s)",
        )

    measurements = Measurements(
        frame=frame.astype(np.float64),
        valid=valid,
        flags=flags,
        source=path,
        sha256=_sha256(path),
        sample_rate_hz=float(rate),
        report=report,
        metadata=metadata,
    )
    _note(
        report,
        f"loaded {path.name}: {len(frame)} samples at {rate:.6g} Hz, "
        f"{measurements.n_masked} masked ({measurements.n_masked / len(frame):.1%})",
    )
    return measurements
