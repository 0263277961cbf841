"""Files shipped inside the package (the paper's string and parameters, the shipped records),
and the source checkout when there is one.

``calibration/`` and ``field_data/`` in the repository are the human-readable copies; these are
what an installed drillid reads (``pip install .`` puts no repository beside it), so every
command runs on its defaults from any folder. A test asserts that both copies are equal.
"""

from __future__ import annotations

import tomllib
from importlib.resources import files
from pathlib import Path

from drillid.errors import ConfigError

__all__ = ["FIELD_RECORD", "FIELD_STRING", "OPEN_WORLD_RECORD", "PAPER_FIELD_CYCLES",
           "PAPER_PARAMETERS", "PAPER_RECONSTRUCTED", "SHIPPED", "find_checkout",
           "resource_path"]

#: The paper's field string (Table 1), as ``calibration/field_string.toml``.
FIELD_STRING = "field_string.toml"
#: The paper's printed law and PSD, as ``calibration/paper.toml``.
PAPER_PARAMETERS = "paper.toml"
#: The paper's field cycles as targets of a string-level fit, as
#: ``calibration/paper_field_cycles.toml`` (never a default).
PAPER_FIELD_CYCLES = "paper_field_cycles.toml"
#: The paper's law refitted to those cycles by ``drillid calibrate --level cycles``, as
#: ``calibration/paper_reconstructed.toml`` (labelled, never a default).
PAPER_RECONSTRUCTED = "paper_reconstructed.toml"
#: The shipped synthetic field record's data card (its CSV sits beside it).
FIELD_RECORD = "synthetic_field_record.toml"
#: The shipped open-world record's data card: a record of the independent twin generator of the
#: tests with an effect no library effect holds (docs/discovery.md).
OPEN_WORLD_RECORD = "open_world_record.toml"
#: Every shipped file and its human-readable copy in the repository.
SHIPPED = {
    FIELD_STRING: "calibration/field_string.toml",
    PAPER_PARAMETERS: "calibration/paper.toml",
    PAPER_FIELD_CYCLES: "calibration/paper_field_cycles.toml",
    PAPER_RECONSTRUCTED: "calibration/paper_reconstructed.toml",
    FIELD_RECORD: "field_data/synthetic_field_record.toml",
    "synthetic_field_record.csv": "field_data/synthetic_field_record.csv",
    OPEN_WORLD_RECORD: "field_data/open_world_record.toml",
    "open_world_record.csv": "field_data/open_world_record.csv",
}


def resource_path(name: str) -> Path:
    """Path of the shipped file ``name`` (one of :data:`SHIPPED`)."""
    if name not in SHIPPED:
        raise ConfigError(f"no shipped file {name!r}; shipped: {', '.join(sorted(SHIPPED))}")
    entry = files(__name__) / name
    if not entry.is_file():
        raise ConfigError(f"the shipped file {name} is missing from the installed package "
                          f"({entry}); reinstall drillid")
    # setuptools installs package data as plain files, so the resource has a real path.
    return Path(str(entry))


def _is_drillid_project(folder: Path) -> bool:
    try:
        project = tomllib.loads((folder / "pyproject.toml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    return project.get("project", {}).get("name") == "drillid"


def find_checkout(start: Path | None = None) -> Path | None:
    """The drillid source checkout holding ``start`` (default: the working folder), or None.

    A checkout is a folder whose ``pyproject.toml`` names the project ``drillid``; ``start``
    itself and each of its ancestors are tried, nearest first.
    """
    folder = Path(start if start is not None else Path.cwd()).absolute()
    for candidate in (folder, *folder.parents):
        if (candidate / "pyproject.toml").is_file() and _is_drillid_project(candidate):
            return candidate
    return None
