"""``drillid validate``: write docs/validation.md, the paper's numbers next to ours."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click

from drillid.cli.common import (
    out_file_option,
    page_default,
    params_option,
    quick_option,
    reports_errors,
    string_option,
)


@click.command()
@out_file_option("Page to write; its figures go to figures/ beside it (default: "
                 "docs/validation.md of the drillid checkout holding the working folder; "
                 "required elsewhere).")
@string_option()
@params_option(help="Parameter file.")
@quick_option()
@reports_errors
def validate(out: Path | None, string_path: Path, params: Path, quick: bool) -> None:
    """Run the validation cases and write the report (about a minute, more with the sweep)."""
    from drillid.reports.validation import write_validation

    out = page_default(out, "--out", "docs/validation.md")

    path = write_validation(out, string_path, params, quick=quick,
                            extra_sections=_extra_sections(),
                            progress=lambda message: click.echo(f"validate: {message}"))
    click.echo(f"wrote {path}")


def _extra_sections() -> list[Callable]:
    """Sections contributed by other capabilities (the stochastic model and its sweep)."""
    from drillid.reports.reconstruction_validation import reconstruction_section
    from drillid.reports.stochastic_validation import stochastic_section

    return [stochastic_section, reconstruction_section]
