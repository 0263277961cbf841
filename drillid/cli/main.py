"""The ``drillid`` command line.

Each command lives in its own module of :mod:`drillid.cli` and is imported only when used, so
``drillid --help`` stays fast. Library errors (:class:`drillid.errors.DrillidError`) are shown
as one clear message and exit code 2, never as a traceback.
"""

from __future__ import annotations

import importlib
import logging

import click

from drillid import __version__

#: command name -> "module:attribute" (one line per command; keep sorted).
COMMANDS: dict[str, str] = {
    "bench": "drillid.cli.bench:bench",
    "calibrate": "drillid.cli.calibrate:calibrate",
    "calibrate-lab-report": "drillid.cli.calibrate:calibrate_lab_report",
    "compare": "drillid.cli.compare:compare",
    "control-report": "drillid.cli.robust_speed:control_report",
    "demo": "drillid.cli.demo:demo",
    "diagnose": "drillid.cli.diagnose:diagnose",
    "diagnose-lab-report": "drillid.cli.diagnose:diagnose_lab_report",
    "discovery-report": "drillid.cli.diagnose:discovery_report",
    "identification-report": "drillid.cli.calibrate:identification_report",
    "design-report": "drillid.cli.robust_speed:design_report",
    "robust-design": "drillid.cli.robust_speed:robust_design",
    "robust-speed": "drillid.cli.robust_speed:robust_speed",
    "simulate": "drillid.cli.simulate:simulate",
    "stochastic": "drillid.cli.stochastic:stochastic",
    "sweep": "drillid.cli.sweep:sweep",
    "synth": "drillid.cli.synth:synth",
    "validate": "drillid.cli.validate:validate",
}


class LazyGroup(click.Group):
    """A click group that imports a command's module when the command is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        target = COMMANDS.get(name)
        if target is None:
            return None
        module_name, attribute = target.split(":")
        return getattr(importlib.import_module(module_name), attribute)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="drillid")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def cli(verbose: int) -> None:
    """drillid: torsional stick-slip of drill strings.

    Calibrate a hysteretic stochastic bit-rock law against measurements, see where it fails,
    simulate the string with a compiled integrator, estimate the risk of stick-slip over the
    top-drive speed and choose the lowest safe speed.
    """
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
