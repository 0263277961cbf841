"""Page writers and the lab record outside a checkout of the repository.

Inside a drillid checkout (found from the working folder, never from the package's own path)
the generated pages default to its ``docs/``, the lab record to ``../shared/data/...`` beside
it. Elsewhere, as after a plain ``pip install``, the output and the record must be named.
"""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from drillid.cli.common import (
    LAB_DATA_VARIABLE,
    find_checkout,
    lab_data_folder,
    page_default,
)
from drillid.cli.main import cli
from tests.cli.helpers import assert_clean_error


def _project(folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pyproject.toml").write_text(f'[project]\nname = "{name}"\nversion = "1"\n')
    return folder


def _lab_folder(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "lab_rig_175.csv").write_text("time_s\n")
    return folder


@pytest.fixture()
def outside(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder in no checkout, without the lab-record variable."""
    assert find_checkout(tmp_path) is None, "the temporary folder lies inside a checkout"
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(LAB_DATA_VARIABLE, raising=False)
    return tmp_path


def test_the_checkout_is_found_from_the_working_folder(tmp_path: Path, monkeypatch) -> None:
    checkout = _project(tmp_path / "clone", "drillid")
    deep = checkout / "docs" / "notebooks"
    deep.mkdir(parents=True)
    monkeypatch.chdir(deep)
    assert find_checkout() == checkout
    assert page_default(None, "--out", "docs/validation.md") == checkout / "docs/validation.md"
    # An explicit output always wins.
    assert page_default(tmp_path / "x.md", "--out", "docs/validation.md") == tmp_path / "x.md"


def test_another_project_is_not_a_checkout(tmp_path: Path) -> None:
    other = _project(tmp_path / "other", "not-drillid")
    assert find_checkout(other) is None
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "pyproject.toml").write_text("[project\n")
    assert find_checkout(tmp_path / "broken") is None


def test_outside_a_checkout_nothing_is_found_although_drillid_is_imported_from_one(
        outside: Path) -> None:
    # The package these tests import does live in a checkout: finding it from __file__ would
    # succeed here, finding it from the working folder must not.
    assert find_checkout() is None
    with pytest.raises(click.UsageError, match="--out"):
        page_default(None, "--out", "docs/validation.md")


@pytest.mark.parametrize(("arguments", "option"), [
    (["validate", "--quick"], "--out"),
    (["design-report", "--quick", "--workers", "1"], "--out"),
    (["control-report", "--quick", "--workers", "1"], "--out"),
    (["calibrate-lab-report"], "--report"),
    (["diagnose-lab-report", "--quick"], "--report"),
    (["identification-report", "--quick"], "--report"),
    (["discovery-report", "--quick"], "--report"),
])
def test_page_writers_outside_a_checkout_need_their_output(arguments: list[str], option: str,
                                                           outside: Path) -> None:
    lab = _lab_folder(outside / "lab")  # the lab reports get past their record first
    extra = ["--data-dir", str(lab)] if "lab" in arguments[0] else []
    before = sorted(outside.rglob("*"))
    result = CliRunner().invoke(cli, [*arguments, *extra])
    assert_clean_error(result, f"Missing option '{option}'", "outside a drillid checkout")
    assert sorted(outside.rglob("*")) == before  # nothing written


def test_the_lab_record_comes_from_the_option_then_the_variable(outside: Path,
                                                                monkeypatch) -> None:
    given, variable = _lab_folder(outside / "given"), _lab_folder(outside / "variable")
    monkeypatch.setenv(LAB_DATA_VARIABLE, str(variable))
    assert lab_data_folder(given) == given
    assert lab_data_folder(None) == variable
    monkeypatch.setenv(LAB_DATA_VARIABLE, str(outside / "nowhere"))
    with pytest.raises(click.UsageError, match=f"not found in .*nowhere.*{LAB_DATA_VARIABLE}"):
        lab_data_folder(None)


def test_inside_a_checkout_the_lab_record_defaults_to_the_shared_folder_beside_it(
        tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(LAB_DATA_VARIABLE, raising=False)
    checkout = _project(tmp_path / "clone", "drillid")
    monkeypatch.chdir(checkout)
    with pytest.raises(click.UsageError, match="lab_rig_175.csv not found"):
        lab_data_folder(None)
    shared = _lab_folder(tmp_path / "shared" / "data" / "lab_rig_real2018")
    assert lab_data_folder(None) == shared.resolve()


@pytest.mark.parametrize("command", ["calibrate-lab-report", "diagnose-lab-report"])
def test_without_a_record_the_lab_reports_name_the_option_and_the_variable(
        command: str, outside: Path) -> None:
    result = CliRunner().invoke(cli, [command, "--report", str(outside / "docs")])
    assert_clean_error(result, "--data-dir", LAB_DATA_VARIABLE)
    assert not (outside / "docs").exists()
