"""Top-drive models (one module per drive, registered by name); see :mod:`.base`."""

from drillid.model.drives import constant, pi, softtorque, ztorque  # noqa: F401 (registers)
from drillid.model.drives.base import (
    CONTROLLER_INPUTS,
    TOP_DRIVES,
    DriveParameter,
    LinearController,
    StringProperties,
    TopDrive,
    TopDriveSpec,
    get_top_drive,
    register_top_drive,
)

__all__ = [
    "CONTROLLER_INPUTS", "TOP_DRIVES", "DriveParameter", "LinearController", "StringProperties",
    "TopDrive", "TopDriveSpec", "get_top_drive", "register_top_drive",
]
