"""The report of ``drillid diagnose --report``: figures, diagnosis.md, bad input, CLI.

A twin experiment: a short synthetic record with stiction hidden in it, diagnosed from the
paper's law with two candidates (the hidden stiction and viscous, which is not there). The
verdict must be the hidden effect (independent truth: the generator), and the report must draw
and name it.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.diagnose.auto import AutoDiagnosis
from drillid.diagnose.candidates import Diagnosis
from drillid.errors import ConfigError, DataError
from drillid.plots.diagnose import torque_speed_figure
from drillid.reports.diagnosis import (
    FIGURE_FILES,
    model_torques,
    write_auto_report,
    write_diagnosis_report,
)
from drillid.synth import generate

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EFFECTS = ["stiction", "viscous"]


@pytest.fixture(scope="module")
def frame():
    return generate(hidden="stiction", duration=120.0, seed=3).frame


@pytest.fixture(scope="module")
def diagnosis(frame) -> Diagnosis:
    return Diagnosis("paper", effects=EFFECTS, n_folds=3).fit(frame)


def _links(page: Path) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text())


def _assert_real_png(path: Path) -> None:
    assert path.is_file(), f"{path.name} was not written"
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    # A figure with points, lines and text compresses to tens of kB; an empty canvas to ~5 kB.
    assert path.stat().st_size > 20_000, f"{path.name} is only {path.stat().st_size} bytes"
    pixels = matplotlib.image.imread(path)
    height, width = pixels.shape[:2]
    assert width >= 500 and height >= 300, f"{path.name} is {width}x{height} pixels"
    assert float(np.std(pixels[..., :3])) > 0.05, f"{path.name} is (nearly) blank"


def test_the_hidden_effect_is_the_verdict(diagnosis: Diagnosis) -> None:
    # Precondition of the report tests below: they check that the verdict is drawn and named.
    assert diagnosis.verdict_ == "stiction"


def test_figures_are_real_pngs_and_the_page_links_them(diagnosis: Diagnosis,
                                                       tmp_path: Path) -> None:
    page = write_diagnosis_report(diagnosis, "synthetic record", tmp_path / "report")
    assert page == tmp_path / "report" / "diagnosis.md"
    for name in FIGURE_FILES.values():
        _assert_real_png(page.parent / name)
    links = _links(page)
    assert sorted(links) == sorted(FIGURE_FILES.values())
    assert sorted(p.name for p in page.parent.glob("*.png")) == sorted(links)
    text = page.read_text()
    assert "**Verdict: stiction**" in text
    assert "Verdict: stiction." in text  # the candidates figure's caption
    assert "--effects stiction" in text  # the command that adds it


def test_drawn_models_are_the_scored_fits(diagnosis: Diagnosis) -> None:
    # The report evaluates each model through its compiled fitting problem; an independent
    # evaluation of the same law and values with numpy must give the same torque.
    torques, fold_rmse = model_torques(diagnosis)
    baseline = diagnosis.problems_["baseline"]
    prepared, positions = baseline.prepared, baseline.positions
    laws = {"baseline": diagnosis.law_, "stiction": diagnosis.law_.with_effects("stiction")}
    assert len(torques) == 2
    for (label, torque), (name, law) in zip(torques.items(), laws.items(), strict=True):
        assert law.label in label
        values = diagnosis.scores_[name].full.values
        expected = law.evaluate(prepared.speed[positions], prepared.acceleration[positions],
                                values, prepared.time[positions],
                                {c: prepared.channels[c][positions] for c in law.channels})
        np.testing.assert_allclose(torque, expected, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(fold_rmse[label], diagnosis.scores_[name].fold_rmse_Nm)
    # The model with the verdict fits the record better than the baseline (the hidden effect).
    measured = baseline.measured
    rmse = [float(np.sqrt(np.mean((measured - t) ** 2))) for t in torques.values()]
    assert rmse[1] < 0.9 * rmse[0]


def test_bad_inputs_give_clear_errors(diagnosis: Diagnosis, tmp_path: Path) -> None:
    occupied = tmp_path / "a_file"
    occupied.write_text("not a folder")
    with pytest.raises(ConfigError, match="is a file, not a folder"):
        write_diagnosis_report(diagnosis, "record", occupied)
    with pytest.raises(ConfigError, match="not fitted yet"):
        write_diagnosis_report(Diagnosis("paper"), "record", tmp_path / "r1")
    with pytest.raises(ConfigError, match="expected a fitted .*Diagnosis"):
        write_diagnosis_report(diagnosis.to_dict(), "record", tmp_path / "r2")
    with pytest.raises(ConfigError, match="not fitted yet"):
        write_auto_report(AutoDiagnosis("paper"), "record", tmp_path / "r3")
    with pytest.raises(ConfigError, match="expected a fitted .*AutoDiagnosis"):
        write_auto_report(diagnosis, "record", tmp_path / "r4")
    with pytest.raises(DataError, match="same samples"):
        torque_speed_figure(np.ones(10), np.ones(10), np.ones(10), {"model": np.ones(9)},
                            tmp_path / "never.png")
    assert not (tmp_path / "never.png").exists()


@pytest.mark.slow
def test_auto_report_has_steps_and_final_figures(frame, tmp_path: Path) -> None:
    auto = AutoDiagnosis("paper", effects=EFFECTS, n_folds=3).fit(frame)
    assert auto.added_ == ["stiction"]
    page = write_auto_report(auto, "synthetic record", tmp_path / "auto")
    # Every step's diagnosis is on the page with its own figures, not only the last.
    expected = ["error_by_version.png"] + [f"step{k}_{name}" for k in range(len(auto.steps_))
                                           for name in FIGURE_FILES.values()]
    assert sorted(_links(page)) == sorted(expected)
    for name in expected:
        _assert_real_png(page.parent / name)
    text = page.read_text()
    assert "| 1 | base+hysteresis+stiction |" in text  # the steps table
    assert "added: stiction" in text
    assert "## Step 0" in text and "## Step 1" in text
    assert "Diagnosis of base+hysteresis on" in text  # the first step's section
    assert "Diagnosis of base+hysteresis+stiction" in text  # the final step's section
    # The final section is the last step's own diagnosis, not a refit.
    assert auto.diagnoses_[-1].baseline_["cv_rmse_Nm"] == auto.steps_[-1].cv_rmse_Nm


@pytest.mark.slow
def test_cli_diagnose_writes_the_report(frame, tmp_path: Path) -> None:
    record = tmp_path / "record.csv"
    frame.to_csv(record, index=False)
    report = tmp_path / "report"
    result = CliRunner().invoke(cli, [
        "diagnose", str(record), "--law", "paper", "--effects", ",".join(EFFECTS),
        "--folds", "3", "--json", str(tmp_path / "d.json"), "--report", str(report)])
    assert result.exit_code == 0, result.output
    assert f"report: {report / 'diagnosis.md'}" in result.output
    for name in FIGURE_FILES.values():
        _assert_real_png(report / name)
    text = (report / "diagnosis.md").read_text()
    assert sorted(_links(report / "diagnosis.md")) == sorted(FIGURE_FILES.values())
    assert "**Verdict: stiction**" in text
    # --report naming an existing file is refused before any work.
    occupied = tmp_path / "occupied"
    occupied.write_text("x")
    refused = CliRunner().invoke(cli, [
        "diagnose", str(record), "--law", "paper", "--json", str(tmp_path / "e.json"),
        "--report", str(occupied)])
    assert refused.exit_code == 2 and "is a file" in refused.output
