"""The ``drillid`` command line.

Each command lives in its own module of :mod:`drillid.cli` and is imported only when used, so
``drillid --help`` stays fast. Library errors (:class:`drillid.errors.DrillidError`) are shown
as one clear message and exit code 2, never as a traceback.
"""

from __future__ import annotations

import importlib
import logging
from typing import NamedTuple

import click
from click.utils import make_default_short_help

from drillid import __version__


class Command(NamedTuple):
    """Where a command lives, and the first paragraph of its help (what ``drillid --help``
    lists without importing the command's module; a test keeps it equal to the command's)."""

    target: str  #: "module:attribute"
    summary: str


#: command name -> its module and summary (one entry per command; keep sorted).
COMMANDS: dict[str, Command] = {
    "bench": Command(
        "drillid.cli.bench:bench",
        "Run the benchmark cases and print a table of measured numbers against targets."),
    "calibrate": Command(
        "drillid.cli.calibrate:calibrate",
        "Calibrate the bit-rock law (and the PSD of eta) on the measurement file DATA."),
    "calibrate-lab-report": Command(
        "drillid.cli.calibrate:calibrate_lab_report",
        "Calibrate the real lab-rig record and write docs/calibration-lab.md."),
    "compare": Command(
        "drillid.cli.compare:compare",
        "Compare a calibrated model with DATA at the law and dynamic levels."),
    "control-report": Command(
        "drillid.cli.robust_speed:control_report",
        "Run every top drive on the paper's case and write docs/control.md (resumable)."),
    "demo": Command(
        "drillid.cli.demo:demo",
        "Simulate the paper's string, then compare, diagnose and fix the law on a shipped "
        "record."),
    "design-report": Command(
        "drillid.cli.robust_speed:design_report",
        "Answer the paper's robust-speed question and write docs/design.md."),
    "diagnose": Command(
        "drillid.cli.diagnose:diagnose",
        "Score every applicable effect missing from the model by blocked cross-validation."),
    "diagnose-lab-report": Command(
        "drillid.cli.diagnose:diagnose_lab_report",
        "Run the whole diagnosis loop on the real lab record and write docs/diagnosis-lab.md."),
    "discovery-report": Command(
        "drillid.cli.diagnose:discovery_report",
        "Run the open-world loop on the shipped record and write docs/discovery.md."),
    "identification-report": Command(
        "drillid.cli.calibrate:identification_report",
        "Run the default calibration on the independent generator's conventions matrix and "
        "write docs/identification.md (inside a drillid checkout: the generator is test code)."),
    "robust-design": Command(
        "drillid.cli.robust_speed:robust_design",
        "Optimise Omega with other design variables (a WOB scale, the top drive's gains) on a "
        "surrogate with Ipopt, under risk and mean-gamma bounds, and verify the answer."),
    "robust-speed": Command(
        "drillid.cli.robust_speed:robust_speed",
        "The lowest top speed whose upper confidence bound on P(gamma > THRESHOLD) <= RISK."),
    "simulate": Command(
        "drillid.cli.simulate:simulate",
        "Simulate the string at top speed OMEGA and report the steady-state response."),
    "stochastic": Command(
        "drillid.cli.stochastic:stochastic",
        "Make the paper's Figs 7-10 for one top speed of the stochastic model."),
    "sweep": Command(
        "drillid.cli.sweep:sweep",
        "Estimate the statistics of the stick-slip severity over a range of top speeds."),
    "synth": Command(
        "drillid.cli.synth:synth",
        "Simulate the paper's field string and write what a downhole sub would record."),
    "validate": Command(
        "drillid.cli.validate:validate",
        "Run the validation cases and write the report (about a minute, more with the sweep)."),
}


class LazyGroup(click.Group):
    """A click group that imports a command's module when the command is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        entry = COMMANDS.get(name)
        if entry is None:
            return None
        module_name, attribute = entry.target.split(":")
        return getattr(importlib.import_module(module_name), attribute)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list of ``drillid --help`` from the table: click's own layout, without
        importing every command's module (which took 3 s against 0.2 s)."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = [(name, make_default_short_help(COMMANDS[name].summary, limit))
                for name in names]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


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
