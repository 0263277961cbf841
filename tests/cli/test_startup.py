"""Start-up: ``drillid --help`` lists the commands from the command table, without importing
their modules, and lists them as click would from the commands themselves."""

from __future__ import annotations

import json
import subprocess
import sys

import click
import pytest

from drillid.bench.startup import DEFERRED
from drillid.cli.main import COMMANDS, LazyGroup, cli

#: What the command list must not import (each takes tenths of a second to seconds).
HEAVY = ("drillid.cli.simulate", "drillid.data", "drillid.model", "casadi", "scipy", "pandas",
         "matplotlib", "dask")


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_table_holds_each_commands_own_summary(name: str) -> None:
    command = cli.get_command(click.Context(cli), name)
    assert command is not None and not command.short_help
    first_paragraph = " ".join(command.help.split("\n\n")[0].split())
    assert COMMANDS[name].summary == first_paragraph
    for limit in (30, 45, 80, 1000):
        assert (click.utils.make_default_short_help(COMMANDS[name].summary, limit)
                == command.get_short_help_str(limit))


def test_the_listing_is_clicks_own() -> None:
    context = click.Context(cli)
    ours, clicks = click.HelpFormatter(), click.HelpFormatter()
    cli.format_commands(context, ours)
    super(LazyGroup, cli).format_commands(context, clicks)  # imports every command
    assert ours.getvalue() == clicks.getvalue() and "simulate" in ours.getvalue()


def test_help_imports_no_command_module() -> None:
    script = ("import sys, json\n"
              "from drillid.cli.main import cli\n"
              "try:\n"
              "    cli(['--help'])\n"
              "except SystemExit:\n"
              "    pass\n"
              "print(json.dumps(sorted(sys.modules)))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True)
    modules = json.loads(result.stdout.splitlines()[-1])
    assert "Commands:" in result.stdout
    loaded = [m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY)]
    assert not loaded, loaded




def _loaded_by(script: str) -> list[str]:
    result = subprocess.run([sys.executable, "-c", script + "\nimport sys, json\n"
                             "print(json.dumps(sorted(sys.modules)))"],
                            capture_output=True, text=True, check=True)
    modules = json.loads(result.stdout.splitlines()[-1])
    return [m for m in modules if any(m == d or m.startswith(d + ".") for d in DEFERRED)]


def test_no_command_module_imports_plotting_statistics_signal_processing_or_dask() -> None:
    modules = sorted({entry.target.split(":")[0] for entry in COMMANDS.values()})
    script = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n"
                                             for m in modules)
    assert not _loaded_by(script)


def test_a_short_simulation_imports_none_of_them_either(tmp_path) -> None:
    script = ("from drillid.cli.main import cli\n"
              "try:\n"
              f"    cli(['simulate', '--omega', '12.6', '--duration', '20', '--json', "
              f"{str(tmp_path / 's.json')!r}])\n"
              "except SystemExit as stop:\n"
              "    assert not stop.code, stop.code\n")
    assert not _loaded_by(script)
    assert json.loads((tmp_path / "s.json").read_text())["top_drive"]["name"] == "constant"


def test_drillid_data_names_resolve_when_used() -> None:
    import drillid.data

    for name in drillid.data.__all__:
        assert getattr(drillid.data, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'missing'"):
        drillid.data.missing  # noqa: B018
