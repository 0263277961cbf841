"""``drillid validate``: write docs/validation.md, the paper's numbers next to ours."""

from __future__ import annotations

from pathlib import Path

import click

from drillid.cli.common import (
    REPOSITORY_ROOT,
    params_option,
    reports_errors,
    string_option,
)


@click.command()
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              default=REPOSITORY_ROOT / "docs" / "validation.md", show_default=True,
              help="Report to write (figures go to figures/ beside it).")
@string_option()
@params_option(help="Parameter file.")
@click.option("--quick", is_flag=True, help="Short runs (for tests); numbers are indicative.")
@reports_errors
def validate(out: Path, string_path: Path, params: Path, quick: bool) -> None:
    """Run the validation cases and write the report (about a minute, more with the sweep)."""
    from drillid.reports.validation import write_validation

    path = write_validation(out, string_path, params, quick=quick,
                            extra_sections=_extra_sections(),
                            progress=lambda message: click.echo(f"validate: {message}"))
    click.echo(f"wrote {path}")


def _extra_sections():
    """Sections contributed by other capabilities (the stochastic model and its sweep)."""
    from drillid.reports.stochastic_validation import stochastic_section

    return [stochastic_section]
