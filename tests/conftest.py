"""Shared pytest fixtures."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

# pytester runs an inner pytest session (the registry fixture is checked across a whole run).
pytest_plugins = ("pytester",)


@pytest.fixture(scope="session")
def lab_data_dir() -> Path:
    """Folder of the real UFRJ lab-rig record (``../shared/data/lab_rig_real2018``).

    ``DRILLID_LAB_DATA`` overrides the location. Tests using it are skipped when it is absent,
    because the data is not part of the repository.
    """
    override = os.environ.get("DRILLID_LAB_DATA")
    folder = (
        Path(override)
        if override
        else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "lab_rig_real2018"
    )
    if not (folder / "lab_rig_175.csv").is_file():
        pytest.skip(f"real lab-rig data not found at {folder} (set DRILLID_LAB_DATA)")
    return folder


@pytest.fixture
def effect_registry(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict]:
    """The effect registry, restored to its state before the test when the test ends.

    Tests that register effects (``register_effect``, ``load_effect_file``) must use this
    fixture: the registry is process-global, and an effect left behind becomes an extra
    candidate in every later diagnosis of the same pytest run, so results would depend on
    test order. The dict is restored in place because modules hold references to it.
    """
    from drillid.model.effects import base

    snapshot = dict(base.EFFECTS)
    # Plugins load lazily on first lookup; restoring the flag with the dict keeps them
    # consistent if the first lookup happens inside the test.
    monkeypatch.setattr(base, "_plugins_loaded", base._plugins_loaded)
    try:
        yield base.EFFECTS
    finally:
        base.EFFECTS.clear()
        base.EFFECTS.update(snapshot)
