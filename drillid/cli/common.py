"""Helpers shared by the CLI commands: error reporting, paths, JSON output."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from drillid.errors import DrillidError
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path

REPOSITORY_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_STRING = resource_path(FIELD_STRING)
DEFAULT_PARAMS = resource_path(PAPER_PARAMETERS)


def _file_option(flag: str, destination: str, default: Path | None, help: str,
                 exists: bool) -> Callable:
    return click.option(flag, destination,
                        type=click.Path(exists=exists, dir_okay=False, path_type=Path),
                        default=default, show_default=default is not None, help=help)


def params_option(default: Path | None = DEFAULT_PARAMS,
                  help: str = "Parameter file (law and PSD).", exists: bool = False) -> Callable:
    """The ``--params FILE`` option (a parameter file as written by ``drillid calibrate``)."""
    return _file_option("--params", "params", default, help, exists)


def string_option(default: Path | None = DEFAULT_STRING,
                  help: str = "String description file.", exists: bool = False) -> Callable:
    """The ``--string FILE`` option (a string description, passed as ``string_path``)."""
    return _file_option("--string", "string_path", default, help, exists)


def parse_smoothing(text: str) -> str | float | None:
    """``--smoothing``: ``auto``, ``none`` or a Savitzky-Golay window in seconds."""
    value = text.strip().lower()
    if value in ("auto", "none"):
        return None if value == "none" else "auto"
    try:
        seconds = float(value)
    except ValueError:
        raise click.BadParameter(f"{text!r}: give auto, none or a window in seconds (e.g. 0.4)",
                                 param_hint="--smoothing") from None
    if not (seconds > 0 and seconds < 60):
        raise click.BadParameter(f"{text!r}: the window must be a positive time in seconds",
                                 param_hint="--smoothing")
    return seconds


def smoothing_option() -> Callable:
    """The ``--smoothing auto|none|SECONDS`` option (passed as ``smoothing``)."""
    return click.option(
        "--smoothing", "smoothing", default="auto", show_default=True,
        callback=lambda _context, _param, value: parse_smoothing(value),
        help="Speed smoothing and acceleration estimate: auto (a Savitzky-Golay window chosen "
             "from the record by the fit), none (speed as given), or a window in seconds.")


class DrillidCommandError(click.ClickException):
    """A library error shown to the user as one message (exit code 2)."""

    exit_code = 2

    def format_message(self) -> str:
        return self.message


def reports_errors(function: Callable) -> Callable:
    """Turn :class:`DrillidError` into a clean CLI error instead of a traceback."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except DrillidError as error:
            raise DrillidCommandError(f"{type(error).__name__}: {error}") from error

    return wrapper


def parse_range(text: str, name: str = "range") -> tuple[float, float, float | None]:
    """``"6:27:1"`` -> (6, 27, 1); ``"6:27"`` -> (6, 27, None)."""
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise click.BadParameter(f"{name} must look like START:STOP[:STEP], got {text!r}") from None
    if len(values) not in (2, 3):
        raise click.BadParameter(f"{name} must look like START:STOP[:STEP], got {text!r}")
    start, stop = values[0], values[1]
    step = values[2] if len(values) == 3 else None
    if not stop > start:
        raise click.BadParameter(f"{name} {text!r} is empty or reversed: STOP must exceed START")
    if step is not None and not step > 0:
        raise click.BadParameter(f"{name} step must be positive, got {step}")
    return start, stop, step
