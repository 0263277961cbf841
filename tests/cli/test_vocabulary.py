"""One option vocabulary across the commands; old spellings still work and say what replaced them.

``--string`` string file, ``--params`` parameters, ``--out`` main output, ``--report DIR``
figures and pages, ``--json`` summaries, ``--omega 12.6`` a speed and ``--omega 6:27:1`` a
range (one speed allowed). Every printed error names the model it belongs to.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from drillid.cli.main import COMMANDS, cli
from drillid.model.law import BitRockLaw
from drillid.resources import FIELD_STRING, resource_path
from drillid.synth import law_record
from tests.cli.helpers import assert_clean_error

REPOSITORY = Path(__file__).resolve().parents[2]

#: (command, old spelling, new spelling).
RENAMED = [
    ("simulate", "--config", "--string"),
    ("simulate", "--figures", "--report"),
    ("demo", "--out-dir", "--report"),
    ("stochastic", "--out", "--report"),
    ("robust-speed", "--omega-range", "--omega"),
    ("robust-speed", "--grid-step", "--omega"),
    ("robust-design", "--omega-range", "--omega"),
    ("robust-design", "--wob-scale-range", "--wob-scale"),
    ("bench", "--markdown", "--out"),
    ("calibrate-lab-report", "--docs", "--report"),
    ("diagnose-lab-report", "--docs", "--report"),
]
#: Options every command that has the thing spells the same way.
VOCABULARY = {
    "simulate": ["--string", "--params", "--omega", "--start", "--out", "--json", "--report"],
    "calibrate": ["--string", "--out", "--json", "--report"],
    "compare": ["--string", "--params", "--json", "--report"],
    "diagnose": ["--string", "--params", "--json", "--report"],
    "demo": ["--omega", "--report"],
    "stochastic": ["--string", "--params", "--omega", "--report"],
    "sweep": ["--string", "--params", "--omega", "--start", "--out"],
    "robust-speed": ["--string", "--params", "--omega", "--start", "--json", "--report"],
    "robust-design": ["--string", "--params", "--omega", "--json", "--report"],
    "synth": ["--omega", "--out"],
    "validate": ["--string", "--params", "--out"],
    "design-report": ["--string", "--params", "--out"],
    "control-report": ["--out"],
    "bench": ["--json", "--out"],
    "calibrate-lab-report": ["--report"],
    "diagnose-lab-report": ["--report"],
    "discovery-report": ["--report"],
    "identification-report": ["--report"],
}
#: Spellings the vocabulary replaced; no command offers them any more (hidden aliases aside).
RETIRED = ["--config", "--figures", "--out-dir", "--omega-range", "--markdown", "--docs",
           "--wob-scale-range", "--grid-step"]


def _flags(text: str) -> set[str]:
    return set(re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", text))


def _help(command: str) -> str:
    result = CliRunner().invoke(cli, [command, "--help"])
    assert result.exit_code == 0, result.output
    return result.output


def test_every_command_is_covered_here() -> None:
    assert set(VOCABULARY) == set(COMMANDS)


@pytest.mark.parametrize("command", sorted(VOCABULARY))
def test_help_shows_the_vocabulary_and_no_old_spelling(command: str) -> None:
    flags = _flags(_help(command))
    assert set(VOCABULARY[command]) <= flags, sorted(set(VOCABULARY[command]) - flags)
    # The old spelling of one command may be another's current name (stochastic's --out was a
    # folder of figures, sweep's --out is its results store): --out is checked only here.
    old = set(RETIRED) | {old for name, old, _ in RENAMED if name == command}
    assert not flags & old, sorted(flags & old)


def test_simulate_old_spellings_still_work_and_say_what_replaced_them(tmp_path: Path) -> None:
    figures = tmp_path / "figures"
    result = CliRunner().invoke(cli, [
        "simulate", "--omega", "12.6", "--duration", "20",
        "--config", str(resource_path(FIELD_STRING)), "--figures", str(figures)])
    assert result.exit_code == 0, result.output
    assert "--config is deprecated, use --string" in result.stderr
    assert "--figures is deprecated, use --report" in result.stderr
    assert "deprecated" not in result.stdout
    assert (figures / "bit_speed.png").stat().st_size > 10_000


def test_old_and_new_spelling_together_is_a_usage_error() -> None:
    shipped = str(resource_path(FIELD_STRING))
    result = CliRunner().invoke(cli, ["simulate", "--omega", "12.6", "--duration", "20",
                                      "--config", shipped, "--string", shipped])
    assert_clean_error(result, "--config is the old spelling of --string", "--string only")


def test_demo_out_dir_is_the_report_folder(tmp_path: Path) -> None:
    # The story fails on the missing record, after the response summary went where --out-dir
    # said: the old spelling's value reached the command.
    result = CliRunner().invoke(cli, ["demo", "--out-dir", str(tmp_path), "--duration", "5",
                                      "--record", str(tmp_path / "missing.toml")])
    assert_clean_error(result, "missing.toml")
    assert "--out-dir is deprecated, use --report" in result.stderr
    assert json.loads((tmp_path / "response_summary.json").read_text())["omega_rad_s"] == 12.6


@pytest.mark.parametrize(("arguments", "warning"), [
    (["stochastic", "--out", "x"], "--out is deprecated, use --report"),
    (["robust-speed", "--grid-step", "2", "--workers", "1"],
     "--grid-step is deprecated, use --omega LOW:HIGH:STEP"),
    (["robust-speed", "--omega-range", "6:9", "--workers", "1"],
     "--omega-range is deprecated, use --omega"),
    (["robust-design", "--omega-range", "4:9", "--workers", "1"],
     "--omega-range is deprecated, use --omega"),
    (["robust-design", "--wob-scale-range", "0.6:1.2", "--workers", "1"],
     "--wob-scale-range is deprecated, use --wob-scale"),
])
def test_old_spellings_of_the_stochastic_commands_still_work(arguments: list[str], warning: str,
                                                              tmp_path: Path,
                                                              monkeypatch) -> None:
    # A missing parameter file stops the command right after its options are resolved.
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, [*arguments, "--params", "missing.toml"])
    assert_clean_error(result, "missing.toml")
    assert warning in result.stderr


def test_stochastic_needs_its_report_folder_in_one_spelling() -> None:
    result = CliRunner().invoke(cli, ["stochastic"])
    assert_clean_error(result, "Missing option '--report'")


def test_grid_step_and_a_step_in_omega_together_is_a_usage_error() -> None:
    result = CliRunner().invoke(cli, ["robust-speed", "--omega", "6:27:2", "--grid-step", "1"])
    assert_clean_error(result, "give --omega only")


def test_a_bad_range_in_an_old_spelling_names_that_spelling() -> None:
    result = CliRunner().invoke(cli, ["robust-speed", "--omega-range", "9:6"])
    assert_clean_error(result, "--omega-range", "empty or reversed")


def test_bench_markdown_is_out(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["bench", "--cases", "B9", "--markdown",
                                      str(tmp_path / "b.md")])
    assert_clean_error(result, "unknown case")
    assert "--markdown is deprecated, use --out" in result.stderr


@pytest.mark.parametrize("command", ["calibrate-lab-report", "diagnose-lab-report"])
def test_lab_reports_docs_is_report(command: str, tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    result = CliRunner().invoke(cli, [command, "--docs", str(tmp_path), "--data-dir",
                                      str(empty)])
    assert_clean_error(result, "lab_rig_175.csv not found", "--data-dir")
    assert "--docs is deprecated, use --report" in result.stderr


def test_a_range_of_one_speed_is_a_sweep_of_one_speed(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    result = CliRunner().invoke(cli, ["sweep", "--omega", "10:10:1", "--samples", "1",
                                      "--duration", "20", "--workers", "1", "--no-progress",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert [row["omega"] for row in summary["per_omega"]] == [10.0]


@pytest.mark.parametrize(("value", "message"), [
    ("10:9:1", "empty or reversed"),
    ("6:27", "needs a step"),
    ("6:27:0", "step must be positive"),
    ("six:27:1", "START:STOP[:STEP]"),
])
def test_a_bad_sweep_range_is_refused(value: str, message: str, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    result = CliRunner().invoke(cli, ["sweep", "--omega", value, "--out", str(out)])
    assert_clean_error(result, message)
    assert not out.exists()


def test_every_error_compare_prints_names_its_model(tmp_path: Path) -> None:
    law = BitRockLaw.named("paper")
    record = tmp_path / "record.csv"
    law_record(law, law.parameters.defaults(), duration=60.0, seed=1).to_csv(record, index=False)
    summary = tmp_path / "compare.json"
    result = CliRunner().invoke(cli, ["compare", str(record), "--no-dynamic", "--json",
                                      str(summary)])
    assert result.exit_code == 0, result.output
    metrics = json.loads(summary.read_text())["law_level"]
    error_lines = [line for line in result.output.splitlines() if "RMSE" in line]
    assert len(error_lines) == 2, result.output
    label = law.label
    assert all(f"model {label}" in line for line in error_lines), error_lines
    # The file's values and the refitted structure are different models: each has its line,
    # and each number sits on the line of the model it belongs to.
    as_given, refitted = error_lines
    assert "values as given" in as_given and f"{metrics['rmse_Nm']:.4g} N m" in as_given
    assert "cross-validated" not in as_given
    assert "refitted" in refitted and f"{metrics['cv_rmse_Nm']:.4g} N m" in refitted
    assert f"{metrics['refit_rmse_Nm']:.4g} N m" in refitted


def test_the_cli_reference_is_generated_from_the_commands() -> None:
    # docs/cli.md is rendered by mkdocs-click from the click commands at every docs build, so
    # it cannot fall behind them; this checks the page asks for that and what it then shows.
    page = (REPOSITORY / "docs" / "cli.md").read_text()
    assert ":::" in page and ":module: drillid.cli.main" in page and ":command: cli" in page
    docs = pytest.importorskip("mkdocs_click._docs")
    text = "\n".join(docs.make_command_docs("drillid", cli, depth=1, style="table",
                                            list_subcommands=True))
    for command, options in VOCABULARY.items():
        assert f"### {command}" in text
        section = text.split(f"### {command}\n", 1)[1].split("\n### ", 1)[0]
        assert set(options) <= _flags(section), command
    assert not _flags(text) & set(RETIRED)
