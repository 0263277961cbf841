"""The shipped package files equal their human-readable copies in the repository."""

from __future__ import annotations

from pathlib import Path

import pytest

from drillid.cli.common import DEFAULT_PARAMS, DEFAULT_STRING
from drillid.errors import ConfigError
from drillid.resources import SHIPPED, resource_path

REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_packaged_copy_equals_the_repository_copy(name: str) -> None:
    packaged = resource_path(name)
    assert packaged.is_file()
    assert packaged.read_bytes() == (REPOSITORY / SHIPPED[name]).read_bytes(), (
        f"drillid/resources/{name} differs from {SHIPPED[name]}: copy the edited one over the "
        "other")


def test_defaults_are_package_resources_not_repository_paths() -> None:
    package = Path(resource_path("paper.toml")).parent
    assert DEFAULT_PARAMS.parent == package and DEFAULT_STRING.parent == package
    with pytest.raises(ConfigError, match="no shipped file"):
        resource_path("nothing.toml")
