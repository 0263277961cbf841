"""``drillid bench``: benchmarks, printed as a table and written as JSON."""

from __future__ import annotations

import importlib
import platform
from pathlib import Path

import click

from drillid import __version__
from drillid.bench import CASES, ON_REQUEST
from drillid.cli.common import (
    json_option,
    out_file_option,
    quick_option,
    reports_errors,
    write_json,
)
from drillid.serialize import write_text_atomic


@click.command()
@click.option("--cases", default=",".join(CASES), show_default=True,
              help="Comma-separated case names; also on request: "
                   + ", ".join(f"{name} ({ON_REQUEST[name].split(':')[0]})"
                               for name in ON_REQUEST) + ".")
@json_option("Write all results to this JSON file.")
@out_file_option("Write the tables as a Markdown page (e.g. docs/benchmarks.md).",
                 aliases=("--markdown",))
@quick_option("Shorter runs (numbers are indicative only).")
@reports_errors
def bench(cases: str, json_path: Path | None, out: Path | None, quick: bool) -> None:
    """Run the benchmark cases and print a table of measured numbers against targets."""
    names = [c.strip() for c in cases.split(",") if c.strip()]
    known = {**CASES, **ON_REQUEST}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise click.BadParameter(f"unknown case(s) {', '.join(unknown)}; known: "
                                 f"{', '.join(known)}", param_hint="--cases")
    results = {"drillid": __version__, "machine": platform.machine(),
               "python": platform.python_version(), "quick": quick, "cases": {}}
    for name in names:
        module_name, attribute = known[name].split(":")
        click.echo(f"running {name} ...", err=True)
        result = getattr(importlib.import_module(module_name), attribute)(quick=quick)
        results["cases"][name] = result
        click.echo(format_table(name, result["rows"]))
    if json_path is not None:
        write_json(json_path, results)
        click.echo(f"wrote {json_path}")
    if out is not None:
        write_text_atomic(out, format_markdown(results, names))
        click.echo(f"wrote {out}")


def _met(ok: bool | None, no: str) -> str:
    """A row's "met" cell: yes, ``no``, or "-" for a row without a target (``ok`` None)."""
    return "-" if ok is None else "yes" if ok else no


def format_table(name: str, rows: list[dict]) -> str:
    """One case's rows as a fixed-width text table."""
    width = max(len(r["metric"]) for r in rows)
    lines = [f"{name}", f"  {'metric':<{width}}  {'value':>12}  {'unit':<5}  target       ok"]
    for row in rows:
        value = row["value"]
        text = f"{value:12.4g}" if isinstance(value, int | float) else f"{value!s:>12}"
        lines.append(f"  {row['metric']:<{width}}  {text}  {row['unit']:<5}  "
                     f"{row['target']!s:<11}  {_met(row['ok'], 'NO')}")
    return "\n".join(lines)


def format_markdown(results: dict, names: list[str]) -> str:
    """The benchmark page (docs/benchmarks.md) of the cases ``names``."""
    command = "drillid bench" + (" --quick" if results["quick"] else "")
    if list(names) != list(CASES):
        command += f" --cases {','.join(names)}"  # the page says which cases it holds
    lines = [
        "# Benchmarks",
        "",
        f"Written by `{command} --out docs/benchmarks.md` (drillid {results['drillid']}, "
        f"{results['machine']}, Python {results['python']}); do not edit by hand. Every ratio "
        "compares numbers measured in the same run.",
        "",
    ]
    for name in names:
        result = results["cases"][name]
        lines += [f"## {name}", "", result.get("description", ""), "",
                  "| metric | value | unit | target | met |", "|---|---:|---|---|---|"]
        for row in result["rows"]:
            value = row["value"]
            text = f"{value:.4g}" if isinstance(value, int | float) else str(value)
            cells = [row["metric"], text, row["unit"], row["target"], _met(row["ok"], "no")]
            lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
        lines.append("")
    return "\n".join(lines)
