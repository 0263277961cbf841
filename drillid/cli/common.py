"""Helpers shared by the CLI commands: the option vocabulary, error reporting, output folders.

One vocabulary across the commands: ``--string`` for the string file, ``--params`` for
parameters, ``--out`` for the main output, ``--report DIR`` for figures and pages, ``--json``
for summaries, ``--omega 12.6`` for a speed and ``--omega 6:27:1`` for a range of speeds. The
option factories below are the only place these options are declared; a command's old spelling
of an option stays as a hidden alias (:func:`renamed_option`) that still works and says, on
stderr, what the option is called now.

Page writers (``validate``, the lab reports, ``design-report``) default to the ``docs/`` folder
of the drillid checkout holding the working folder (:func:`find_checkout`); elsewhere they need
an explicit output. The checkout is found from the working folder, never from this file's own
path: an installed drillid lives in site-packages, far from any clone.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click
from click.core import ParameterSource

from drillid.errors import ConfigError, DrillidError
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, find_checkout, resource_path
from drillid.serialize import write_json

__all__ = [
    "DEFAULT_PARAMS", "DEFAULT_STRING", "LAB_DATA_VARIABLE", "DrillidCommandError",
    "check_output_file", "check_output_folder", "effect_file_option", "executor_options",
    "find_checkout", "json_option", "lab_data_folder", "lab_data_option", "out_file_option",
    "page_default", "params_option", "parse_assignments", "parse_range", "parse_smoothing",
    "quick_option", "record_options",
    "renamed_option", "report_option", "reports_errors", "run_options",
    "severity_threshold_option", "smoothing_option",
    "speed_option", "speed_range_option", "string_option", "top_drive_option", "write_json",
    "apply_top_drive", "check_steady_window", "format_seconds",
]

DEFAULT_STRING = resource_path(FIELD_STRING)
DEFAULT_PARAMS = resource_path(PAPER_PARAMETERS)
#: Environment variable naming the folder of the real lab-rig record.
LAB_DATA_VARIABLE = "DRILLID_LAB_DATA"
#: The lab record's folder beside a checkout (the data is not part of the repository).
LAB_DATA_BESIDE_CHECKOUT = Path("..") / "shared" / "data" / "lab_rig_real2018"
#: The file that marks a folder as the lab record's.
LAB_RECORD_FILE = "lab_rig_175.csv"


# --------------------------------------------------------------------------- errors
class DrillidCommandError(click.ClickException):
    """A library error shown to the user as one message (exit code 2)."""

    exit_code = 2

    def format_message(self) -> str:
        return self.message


def reports_errors(function: Callable) -> Callable:
    """Turn library and file-system errors into one clean CLI message instead of a traceback.

    :class:`DrillidError` carries a message that names the problem and the fix. An
    :class:`OSError` escaping a command is a path the user named that cannot be used (a full
    disc, a folder without permission, a file where a folder was meant); its message names the
    path.
    """

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except DrillidError as error:
            raise DrillidCommandError(f"{type(error).__name__}: {error}") from error
        except OSError as error:
            where = f" {error.filename}" if error.filename else ""
            raise DrillidCommandError(
                f"cannot use{where}: {error.strerror or error}; check the path and its "
                "permissions") from error

    return wrapper


# --------------------------------------------------------------------------- old spellings
def renamed_option(old: str, new: str, destination: str, *, required: bool = False,
                   **attributes: Any) -> Callable:
    """A hidden old spelling ``old`` of the option ``new``, which stores into ``destination``.

    The old spelling still works: its value is handed to the command as the new option's, and a
    deprecation message on stderr names the new spelling. Giving both is a usage error.

    Parameters
    ----------
    old, new
        The old and the current flag, e.g. ``"--config"`` and ``"--string"``.
    destination
        The command's parameter name of the new option.
    required
        The new option must be given in one spelling or the other (the new option itself is
        then declared optional, or click would refuse the old spelling alone).
    **attributes
        Passed to :func:`click.option` for the old spelling (its ``type``, ``callback``, ...),
        so that its value is converted as the new option's.
    """
    hidden_name = "renamed_" + old.lstrip("-").replace("-", "_")

    def decorator(function: Callable) -> Callable:
        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            value = kwargs.pop(hidden_name, None)
            if value is not None:
                context = click.get_current_context()
                source = context.get_parameter_source(destination)
                if source in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT):
                    raise click.UsageError(f"{old} is the old spelling of {new}: give {new} only")
                click.echo(f"warning: {old} is deprecated, use {new} (the old spelling will "
                           "be removed)", err=True)
                kwargs[destination] = value
            if required and kwargs.get(destination) is None:
                raise click.UsageError(f"Missing option '{new}'.")
            return function(*args, **kwargs)

        return click.option(old, hidden_name, hidden=True, default=None,
                            **attributes)(wrapper)

    return decorator


def _with_aliases(option: Callable, aliases: Sequence[str], new: str, destination: str,
                  required: bool, attributes: dict[str, Any]) -> Callable:
    """``option`` plus a hidden :func:`renamed_option` for each old spelling in ``aliases``."""

    def decorator(function: Callable) -> Callable:
        function = option(function)
        for alias in aliases:
            function = renamed_option(alias, new, destination, required=required,
                                      **attributes)(function)
        return function

    return decorator


# --------------------------------------------------------------------------- output paths
def _blocking_ancestor(path: Path) -> tuple[Path, str] | None:
    """Why the folder ``path`` could not be created, without creating anything; None if it can.

    Nothing is created at parse time: a command refused later (a bad value of another option)
    must leave no empty folder behind.
    """
    path = Path(path).absolute()
    if path.exists():
        if not path.is_dir():
            return path, "is a file, not a folder"
        if not os.access(path, os.W_OK):
            return path, "is not writable"
        return None
    for ancestor in path.parents:
        if ancestor.exists():
            if not ancestor.is_dir():
                return ancestor, "is a file, so no folder can be created under it"
            if not os.access(ancestor, os.W_OK | os.X_OK):
                return ancestor, "is not writable"
            return None
    return None


def check_output_folder(path: Path | None, option: str) -> Path | None:
    """``path`` if the folder exists or can be created, else a :class:`click.BadParameter`."""
    if path is None:
        return None
    blocked = _blocking_ancestor(path)
    if blocked is not None:
        where, why = blocked
        raise click.BadParameter(f"cannot create the folder {path}: {where} {why}; choose "
                                 "another folder", param_hint=option)
    return path


def check_output_file(path: Path | None, option: str) -> Path | None:
    """``path`` if the file can be written (its folder exists or can be created)."""
    if path is None:
        return None
    if Path(path).is_dir():
        raise click.BadParameter(f"{path} is a folder; give a file name", param_hint=option)
    blocked = _blocking_ancestor(Path(path).absolute().parent)
    if blocked is not None:
        where, why = blocked
        raise click.BadParameter(f"cannot write {path}: {where} {why}; choose another path",
                                 param_hint=option)
    return path


def _checked(kind: Callable[[Path | None, str], Path | None]) -> Callable:
    """A click callback running ``kind`` with the flag as typed (an old spelling included)."""

    def callback(_context: click.Context, param: click.Parameter, value: Any) -> Any:
        return kind(value, param.opts[0] if param.opts else str(param.name))

    return callback


# --------------------------------------------------------------------------- the checkout
def page_default(value: Path | None, option: str, relative: str | Path) -> Path:
    """``value``, else ``relative`` inside the checkout holding the working folder.

    Raises
    ------
    click.UsageError
        Outside a checkout without ``value``: a generated page has no home there, so the option
        must be given.
    """
    if value is not None:
        return Path(value)
    checkout = find_checkout()
    if checkout is None:
        raise click.UsageError(
            f"Missing option '{option}': outside a drillid checkout there is no docs/ folder to "
            f"write into; give {option} (inside a checkout it defaults to {relative})")
    return checkout / relative


def lab_data_folder(value: Path | None) -> Path:
    """The folder of the real lab-rig record.

    ``--data-dir`` if given, else the environment variable ``DRILLID_LAB_DATA``, else
    ``../shared/data/lab_rig_real2018`` beside the checkout holding the working folder.
    """
    if value is not None:
        folder, origin = Path(value), "--data-dir"
    elif os.environ.get(LAB_DATA_VARIABLE):
        folder, origin = Path(os.environ[LAB_DATA_VARIABLE]), LAB_DATA_VARIABLE
    else:
        checkout = find_checkout()
        if checkout is None:
            raise click.UsageError(
                f"where is the lab record? Give --data-dir FOLDER or set {LAB_DATA_VARIABLE} "
                f"(inside a drillid checkout the default is {LAB_DATA_BESIDE_CHECKOUT.as_posix()}"
                " beside it)")
        folder = (checkout / LAB_DATA_BESIDE_CHECKOUT).resolve()
        origin = "the default beside the checkout"
    if not (folder / LAB_RECORD_FILE).is_file():
        raise click.UsageError(
            f"lab record {LAB_RECORD_FILE} not found in {folder} ({origin}); give --data-dir "
            f"FOLDER or set {LAB_DATA_VARIABLE}")
    return folder


# --------------------------------------------------------------------------- options
#: How help texts name the shipped defaults (their installed path differs from one machine to
#: the next, so the help and docs/cli.md name the repository's human-readable copy instead).
SHIPPED_LABELS = {DEFAULT_STRING: "shipped calibration/field_string.toml",
                  DEFAULT_PARAMS: "shipped calibration/paper.toml"}


def _file_option(flag: str, destination: str, default: Path | None, help: str,
                 exists: bool, aliases: Sequence[str] = ()) -> Callable:
    path_type = click.Path(exists=exists, dir_okay=False, path_type=Path)
    shown: bool | str = SHIPPED_LABELS.get(default, True) if default is not None else False
    option = click.option(flag, destination, type=path_type, default=default,
                          show_default=shown, help=help)
    return _with_aliases(option, aliases, flag, destination, False, {"type": path_type})


def params_option(default: Path | None = DEFAULT_PARAMS,
                  help: str = "Parameter file (law and PSD).", exists: bool = False) -> Callable:
    """The ``--params FILE`` option (a parameter file as written by ``drillid calibrate``)."""
    return _file_option("--params", "params", default, help, exists)


def string_option(default: Path | None = DEFAULT_STRING,
                  help: str = "String description file.", exists: bool = False,
                  aliases: Sequence[str] = ()) -> Callable:
    """The ``--string FILE`` option (a string description, passed as ``string_path``)."""
    return _file_option("--string", "string_path", default, help, exists, aliases)


def report_option(help: str = "Folder for figures and pages.", *, required: bool = False,
                  default: Path | None = None, aliases: Sequence[str] = ()) -> Callable:
    """The ``--report DIR`` option (passed as ``report_dir``; checked, not created)."""
    attributes: dict[str, Any] = {
        "type": click.Path(file_okay=False, path_type=Path),
        "callback": _checked(check_output_folder),
    }
    # With old spellings the requirement is checked after they are resolved (renamed_option).
    # An explicit default of None would satisfy `required` (click 8.5 counts it as given).
    given_default = {"default": default} if default is not None else {}
    option = click.option("--report", "report_dir", **given_default,
                          show_default=default is not None,
                          required=required and not aliases,
                          help=help + (" [required]" if required and aliases else ""),
                          **attributes)
    return _with_aliases(option, aliases, "--report", "report_dir", required, attributes)


def json_option(help: str = "Write a JSON summary here.", *, required: bool = False) -> Callable:
    """The ``--json FILE`` option (passed as ``json_path``)."""
    # No explicit default: click 8.5 counts an explicit None as given, and `required` would
    # pass unseen (an omitted default is None all the same).
    return click.option("--json", "json_path", required=required,
                        type=click.Path(dir_okay=False, path_type=Path),
                        callback=_checked(check_output_file), help=help)


def out_file_option(help: str, *, required: bool = False, aliases: Sequence[str] = ()
                    ) -> Callable:
    """The ``--out FILE`` option (the main output; passed as ``out``)."""
    attributes: dict[str, Any] = {
        "type": click.Path(dir_okay=False, path_type=Path),
        "callback": _checked(check_output_file),
    }
    option = click.option("--out", "out", required=required and not aliases,
                          help=help, **attributes)
    return _with_aliases(option, aliases, "--out", "out", required, attributes)


def speed_option(default: float | None = 12.6,
                 help: str = "Top-drive speed [rad/s] (the field record's 12.6).") -> Callable:
    """The ``--omega SPEED`` option: one top-drive speed in rad/s (required when ``default`` is
    None)."""
    if default is None:
        # No explicit default: click 8.5 counts an explicit None as given, and `required`
        # would never fire (simulate without --omega then failed deep inside with a TypeError).
        return click.option("--omega", "omega", type=float, required=True, help=help)
    return click.option("--omega", "omega", type=float, default=default, show_default=True,
                        help=help)


def _step_value(_context: click.Context, _param: click.Parameter, value: str | None
                ) -> float | str | None:
    if value is None or value.strip().lower() == "auto":
        return "auto"
    try:
        step = float(value)
    except ValueError:
        raise click.BadParameter(
            f"{value!r} is neither a number of seconds nor 'auto' (e.g. --dt 0.005)") from None
    if not (step > 0 and step < float("inf")):
        raise click.BadParameter(f"the time step must be a positive number of seconds, "
                                 f"got {value}")
    return step


def step_option() -> Callable:
    """``--dt``: a step in seconds, or ``auto`` (default): the step chosen by accuracy."""
    return click.option(
        "--dt", "dt", default="auto", show_default=True, callback=_step_value,
        help="Time step [s], or auto: the largest step that keeps gamma and the period within "
             "0.05 % of a converged reference (checked once per model, cached; the paper's "
             "schemes keep their own step).")


def speed_range_option(default: str, help: str, *, single: bool = True,
                       step: bool = True, aliases: Sequence[str] = ()) -> Callable:
    """The ``--omega START:STOP[:STEP]`` option, passed as ``omega`` = (start, stop, step).

    Parameters
    ----------
    single
        Allow STOP = START (a range of one speed).
    step
        Allow a STEP (False for a search interval that has no grid).
    """

    def callback(_context: click.Context, param: click.Parameter, value: str | None) -> Any:
        if value is None:
            return None
        flag = param.opts[0] if param.opts else "--omega"  # an old spelling as typed
        start, stop, grid = parse_range(value, flag, single=single)
        if grid is not None and not step:
            raise click.BadParameter(f"{value!r}: give LOW:HIGH, a search interval (no STEP)",
                                     param_hint=flag)
        return start, stop, grid

    metavar = "START:STOP:STEP" if step and single else "LOW:HIGH[:STEP]" if step else "LOW:HIGH"
    option = click.option("--omega", "omega", default=default, show_default=True,
                          metavar=metavar, callback=callback, help=help)
    return _with_aliases(option, aliases, "--omega", "omega", False, {"callback": callback})


def _top_drive(_context: click.Context, _param: click.Parameter, value: str | None
               ) -> tuple[str, dict[str, float]] | None:
    if value is None:
        return None
    name, _, settings = value.partition(":")
    try:
        return name.strip(), parse_assignments(settings, "--top-drive") or {}
    except ConfigError as error:
        raise click.BadParameter(f"{error} (NAME[:KEY=VALUE,...], e.g. "
                                 "pi:kp_N_m_s_rad=465)", param_hint="--top-drive") from None


def top_drive_option() -> Callable:
    """``--top-drive NAME[:KEY=VALUE,...]`` (passed as ``top_drive``: (name, values) or None)."""
    from drillid.model.drives import TOP_DRIVES

    return click.option(
        "--top-drive", "top_drive", default=None, metavar="NAME[:KEY=VALUE,...]",
        callback=_top_drive,
        help=f"Top drive: {', '.join(sorted(TOP_DRIVES))}, with optional parameter values "
             "(e.g. pi:kp_N_m_s_rad=465); values not given are derived from the string. "
             "Default: the string file's [top_drive] table, else constant (the paper's).")


def apply_top_drive(string: Any, top_drive: tuple[str, dict[str, float]] | None) -> Any:
    """``string`` driven by the ``--top-drive`` choice (unchanged when there is none)."""
    if top_drive is None:
        return string
    name, values = top_drive
    return string.with_top_drive(name, **values)


#: Fewest periods of the string's first torsional mode the steady-state window must span: a
#: shorter window holds no complete oscillation, and its gamma measures the start-up transient.
MIN_WINDOW_PERIODS = 1.0


def check_steady_window(string: Any, duration: float, steady_from: float | None = None, *,
                        steady_option: str = "--steady-from") -> None:
    """Refuse a run too short for a steady state, before anything long starts.

    The steady-state window runs from ``steady_from`` (default: half the run) to ``duration``;
    it must span at least :data:`MIN_WINDOW_PERIODS` periods of the string's first torsional
    mode (7.6 s for the shipped field string).

    Parameters
    ----------
    string
        The :class:`~drillid.model.string.StringDescription` the runs simulate.
    duration
        Length of each run [s] (``--duration``).
    steady_from
        Start of the steady-state window [s]; None: the second half of each run.
    steady_option
        The option that sets ``steady_from``, named in the message.

    Raises
    ------
    ConfigError
        Naming the window, the period and the shortest ``--duration`` that has a window.
    """
    frequency = float(string.reduced.all_frequencies_hz[0])
    period = 1.0 / frequency
    start = 0.5 * duration if steady_from is None else float(steady_from)
    window = duration - start
    needed = MIN_WINDOW_PERIODS * period
    if window >= needed:
        return
    shortest = needed / 0.5 if steady_from is None else start + needed
    shortest = float(math.ceil(shortest))
    where = (f"its second half, {start:g}-{duration:g} s" if steady_from is None
             else f"{start:g}-{duration:g} s from {steady_option}")
    raise ConfigError(
        f"--duration {duration:g} s is too short: the steady-state window ({where}) lasts "
        f"{window:g} s, shorter than one period of the string's first torsional mode "
        f"({period:.1f} s, {frequency:.3f} Hz), so gamma would measure the start-up transient. "
        f"Give --duration {shortest:g} or more (the paper's runs: 2000 s)")


def format_seconds(seconds: float) -> str:
    """A duration for people: ``'45 s'``, ``'12 min'``, ``'2 h 05 min'``, ``'3.5 days'``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        hours, rest = divmod(round(seconds / 60), 60)
        return f"{hours} h {rest:02d} min"
    return f"{seconds / 86400:.1f} days"


def run_options(duration_help: str = "Length of each run [s].") -> Callable:
    """``--params``, ``--string``, ``--top-drive``, ``--duration`` and ``--seed`` of the
    stochastic commands."""
    options = [
        params_option(help="Parameter file (law and PSD of eta)."),
        string_option(help="String description file."),
        top_drive_option(),
        click.option("--duration", type=float, default=2000.0, show_default=True,
                     help=duration_help),
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Root seed; realization (i, j) uses SeedSequence(seed, "
                          "spawn_key=(i, j))."),
    ]
    return _stack(options)


def severity_threshold_option() -> Callable:
    """``--threshold``: the severity threshold of P(gamma > threshold)."""
    return click.option("--threshold", type=float, default=0.5, show_default=True,
                        help="Severity threshold on gamma: P(gamma > threshold) is estimated.")


def start_option(help: str = "Initial state of every run.", destination: str = "start"
                 ) -> Callable:
    """``--start``: the named initial state of the runs (:mod:`drillid.simulate.start`),
    passed to the command as ``destination``."""
    from drillid.simulate.start import DEFAULT_START, STARTS

    names = "; ".join(f"{name}: {start.summary}" for name, start in STARTS.items())
    return click.option("--start", destination, type=click.Choice(list(STARTS)),
                        default=DEFAULT_START, show_default=True, help=f"{help} ({names}).")


def executor_options() -> Callable:
    """``--workers`` and ``--scheduler``: where the realizations run."""
    return _stack([
        click.option("--workers", type=click.IntRange(min=1), default=None,
                     help="Local worker processes (default: every available core)."),
        click.option("--scheduler", default=None,
                     help="Dask scheduler address (tcp://host:8786); default a local pool."),
    ])


def _window(_context: click.Context, _param: click.Parameter, value: str | None
            ) -> tuple[float, float] | None:
    if value is None:
        return None
    start, stop, _ = parse_range(value, "--window", single=False)
    return start, stop


def record_options(*, resample: bool = True,
                   columns_help: str = "Column mapping key=source[:unit],...",
                   window_help: str = "Time window START:STOP [s].",
                   lowpass_help: str = "Zero-phase low-pass of speed and torque [Hz].") -> Callable:
    """How a measurement file is read and prepared: ``--columns``, ``--window`` (passed as
    ``(start, stop)``), ``--resample`` (as ``resample_hz``; optional), ``--lowpass`` (as
    ``lowpass_hz``), ``--smoothing`` and ``--unit-check/--no-unit-check`` (as
    ``unit_check``: :func:`drillid.data.load_measurements`' ``check_units``)."""
    options = [
        click.option("--columns", default=None, help=columns_help),
        click.option("--window", default=None, metavar="START:STOP", callback=_window,
                     help=window_help),
    ]
    if resample:
        options.append(click.option("--resample", "resample_hz", type=float, default=None,
                                    help="Resample onto a uniform grid at this rate [Hz] "
                                         "(irregular records)."))
    options += [
        click.option("--lowpass", "lowpass_hz", type=float, default=None, help=lowpass_help),
        smoothing_option(),
        click.option("--unit-check/--no-unit-check", "unit_check", default=True,
                     show_default=True,
                     help="Refuse speeds that look like rpm declared as rad/s and torques that "
                          "look like kN m read as N m; --no-unit-check takes the units of "
                          "--columns as given."),
    ]
    return _stack(options)


def effect_file_option() -> Callable:
    """``--effect-file FILE`` (repeatable): Python files that register user effects."""
    return click.option("--effect-file", "effect_files", multiple=True,
                        type=click.Path(dir_okay=False, path_type=Path),
                        help="Python file defining and registering a user effect (repeatable).")


def quick_option(help: str = "Short runs (for tests); numbers are indicative only."
                 ) -> Callable:
    """``--quick``: a smaller, faster version of a long command (for tests and a first look)."""
    # An explicit False: click's own flag default is a sentinel that docs/cli.md would print.
    return click.option("--quick", is_flag=True, default=False, help=help)


def lab_data_option() -> Callable:
    """``--data-dir``: the folder of the real lab record (see :func:`lab_data_folder`)."""
    return click.option(
        "--data-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
        help=f"Folder of the real lab record (default: ${LAB_DATA_VARIABLE}, else "
             f"{LAB_DATA_BESIDE_CHECKOUT.as_posix()} beside the drillid checkout).")


def _stack(options: Sequence[Callable]) -> Callable:
    def decorator(function: Callable) -> Callable:
        for option in reversed(options):
            function = option(function)
        return function

    return decorator


# --------------------------------------------------------------------------- values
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


def parse_assignments(text: str | None, option: str) -> dict[str, float] | None:
    """``'b2=1.5,b3=1.0'`` -> ``{"b2": 1.5, "b3": 1.0}``: the NAME=VALUE list of an option.

    Empty items (a trailing comma) are skipped. Whether the names exist is left to the caller,
    which knows the parameters they must belong to.

    Parameters
    ----------
    text
        The option's value as typed, or None when the option was not given.
    option
        The option's flag (e.g. ``"--law-values"``), named in the error messages.

    Returns
    -------
    dict of str to float, or None
        The values by name (a repeated name keeps its last value); None when ``text`` is None.

    Raises
    ------
    ConfigError
        For an item without ``=``, without a name, or whose value is not a number; the message
        names the option and the item.
    """
    if text is None:
        return None
    values: dict[str, float] = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        if "=" not in item:
            raise ConfigError(f"{option} item {item!r} must look like NAME=VALUE (e.g. b2=1.5)")
        name, value = (part.strip() for part in item.split("=", 1))
        if not name:
            raise ConfigError(f"{option} item {item!r} has no name; it must look like "
                              "NAME=VALUE (e.g. b2=1.5)")
        try:
            values[name] = float(value)
        except ValueError:
            raise ConfigError(f"{option} {name}: {value!r} is not a number") from None
    return values


def parse_range(text: str, name: str = "range", *, single: bool = True
                ) -> tuple[float, float, float | None]:
    """``"6:27:1"`` -> (6, 27, 1); ``"6:27"`` -> (6, 27, None); ``"10:10:1"`` -> one value.

    Parameters
    ----------
    single
        Allow STOP = START (a range of one value); a search interval needs STOP > START.
    """
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise click.BadParameter(f"must look like START:STOP[:STEP], got {text!r}",
                                 param_hint=name) from None
    if len(values) not in (2, 3):
        raise click.BadParameter(f"must look like START:STOP[:STEP], got {text!r}",
                                 param_hint=name)
    start, stop = values[0], values[1]
    step = values[2] if len(values) == 3 else None
    if not (stop > start or (single and stop == start)):
        rule = "STOP must not be below START" if single else "STOP must exceed START"
        raise click.BadParameter(f"{text!r} is empty or reversed: {rule}", param_hint=name)
    if step is not None and not step > 0:
        raise click.BadParameter(f"the step must be positive, got {step:g}", param_hint=name)
    return start, stop, step
