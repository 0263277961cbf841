"""One place for reading TOML and writing JSON and TOML.

Every layer writes summaries (the CLI, the sweep store, the synthetic generator) and reads
description files (strings, parameters, data cards). They share these helpers so that a NaN
becomes ``null`` in every JSON file, a write is atomic everywhere, and a broken file gives the
same kind of message whoever reads it. This module sits at the bottom of the package, beside
:mod:`drillid.errors`: it imports nothing from drillid but the exceptions.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from drillid.errors import ConfigError, DrillidError

__all__ = ["plain", "read_toml", "toml_ready", "write_json", "write_text_atomic", "write_toml"]


def _converted(value: Any, leaf: Callable[[Any], Any]) -> Any:
    """``value`` with containers rebuilt, arrays and NumPy scalars made Python, ``leaf`` applied
    to every scalar (the one walk behind :func:`plain` and :func:`toml_ready`)."""
    if isinstance(value, Mapping):
        return {str(k): _converted(v, leaf) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_converted(v, leaf) for v in value]
    if isinstance(value, np.ndarray):
        return _converted(value.tolist(), leaf)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    return leaf(value)


def _json_scalar(value: Any) -> Any:
    # JSON has no NaN or infinity: json.dumps would write the invalid token NaN.
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _toml_scalar(value: Any) -> Any:
    # TOML has no null.
    return "none" if value is None else value


def plain(value: Any) -> Any:
    """Numbers, arrays, paths and nested containers as plain JSON values.

    NaN and infinities become ``None`` (JSON has no such numbers, and ``json.dumps`` would write
    the invalid token ``NaN``).
    """
    return _converted(value, _json_scalar)


def toml_ready(value: Any) -> Any:
    """Nested values TOML can hold: ``None`` becomes the string ``"none"`` (TOML has no null)."""
    return _converted(value, _toml_scalar)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file, so a reader never sees half a file.

    Raises
    ------
    ConfigError
        If the folder cannot be created or written (the message names the folder).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_text(text, encoding="utf-8")
        temporary.replace(path)
    except OSError as error:
        raise ConfigError(
            f"cannot write {path}: {error.strerror or error}; choose a folder you can write to"
        ) from None
    return path


def write_json(path: str | Path, payload: Mapping[str, Any], *, sort_keys: bool = False) -> Path:
    """Write ``payload`` as indented JSON (NaN as null), atomically."""
    return write_text_atomic(path, json.dumps(plain(payload), indent=2, sort_keys=sort_keys) + "\n")


def write_toml(path: str | Path, document: Mapping[str, Any], *, header: str = "") -> Path:
    """Write ``document`` as TOML, after an optional comment ``header``, atomically."""
    return write_text_atomic(path, header + tomli_w.dumps(toml_ready(document)))


def read_toml(
    path: str | Path, what: str, error: type[DrillidError] = ConfigError
) -> dict[str, Any]:
    """Read a TOML file, raising ``error`` with a message that names ``what`` the file is.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for messages ("string description file", "data card", ...).
    error
        The project exception to raise (a data card raises :class:`~drillid.errors.DataError`).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except (OSError, UnicodeDecodeError) as failure:
        raise error(f"cannot read {what} {path}: {failure}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as failure:
        raise error(f"{what} {path} is not valid TOML: {failure}") from None
