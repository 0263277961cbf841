"""Open-world discovery: the budget, where the residual lives, its form, the effect written.

The twins come from the independent generator (tests/twins) with hidden effects that are not
effects of drillid's registry (:mod:`tests.diagnose.open_world`): the discovery must find where
each lives, write a term that removes most of the error it adds, stay quiet on records with
nothing hidden, and leave the verdict to a library effect when the library holds it.
"""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from drillid.channels import bit_angle
from drillid.cli.main import cli
from drillid.data.prepared import prepare_data
from drillid.diagnose.candidates import Diagnosis
from drillid.diagnose.crossval import block_folds
from drillid.diagnose.discovery import (
    DependenceSearch,
    NoiseModel,
    discover_diagnosis,
    residual_budget,
    write_effect,
)
from drillid.diagnose.discovery.form import fit_form
from drillid.diagnose.discovery.variables import RecordVariables, record_variables
from drillid.errors import ConfigError
from drillid.model.effects import get_effect, load_effect_file
from drillid.model.psd import PaperPSD
from tests.cli.helpers import assert_clean_error
from tests.diagnose.open_world import HIDDEN, hidden_record, null_record, register_oracles

RATE = 10.0


# ---------------------------------------------------------------------------------- pieces
def test_the_bit_angle_is_the_integrated_speed() -> None:
    time = np.linspace(0.0, 60.0, 3001)
    speed = 2.0 + np.sin(time)
    exact = 2.0 * time + 1.0 - np.cos(time)
    assert np.max(np.abs(bit_angle(time, speed) - exact)) < 1e-4


def test_a_prepared_record_derives_the_angle_it_does_not_have() -> None:
    time = np.arange(0.0, 60.0, 0.02)
    speed = 8.0 + 4.0 * np.sin(0.7 * time)
    frame = pd.DataFrame({"time_s": time, "bit_speed_rad_s": speed,
                          "torque_on_bit_Nm": 9000.0 + 0.0 * time})
    prepared = prepare_data(frame, ["bit_angle_rad"])
    np.testing.assert_allclose(prepared.channels["bit_angle_rad"], bit_angle(time, speed))


def _variables(residual: np.ndarray, time: np.ndarray, angle: np.ndarray,
               extra: dict[str, np.ndarray] | None = None) -> RecordVariables:
    """Hand-made variables of a record of 10-Hz judged samples (no law needed)."""
    n = time.size
    speed = 12.6 + 10.0 * np.sin(2 * np.pi * time / 9.0)
    acceleration = np.gradient(speed, time)
    model = 10000.0 + 1500.0 * np.cos(2 * np.pi * time / 9.0)
    values = {"bit_speed_rad_s": speed, "bit_acceleration_rad_s2": acceleration,
              "branch": np.sign(acceleration), "torque_model_Nm": model, "time_s": time,
              "bit_angle_rad": angle, **(extra or {})}
    return RecordVariables(residual=residual, model_torque=model, values=values,
                           positions=np.arange(n), time=time,
                           skipped={"wob_N": "the record has no wob_N column"},
                           full_residual=residual, full_model=model,
                           full_used=np.ones(n, dtype=bool), sample_rate_hz=RATE,
                           law_slope=np.full(n, -118.0))


def _correlated_noise(n: int, seed: int, std: float = 150.0) -> np.ndarray:
    """eta-like noise: AR(1) with a correlation time of about a second at 10 Hz."""
    rng = np.random.default_rng(seed)
    phi = math.exp(-1.0 / RATE)
    e = rng.standard_normal(n) * std * math.sqrt(1 - phi**2)
    out = np.empty(n)
    out[0] = e[0]
    for k in range(1, n):
        out[k] = phi * out[k - 1] + e[k]
    return out


def _search(variables: RecordVariables, seed: int = 0) -> DependenceSearch:
    folds = block_folds(variables.time, 5, 5.0)
    return DependenceSearch(n_null=99, seed=seed).fit(variables, folds)


def test_a_once_per_revolution_modulation_is_found_as_order_one() -> None:
    time = np.arange(0.0, 600.0, 1.0 / RATE)
    angle = np.cumsum(np.full(time.size, 12.6 / RATE))
    noise = _correlated_noise(time.size, 1)
    variables = _variables(noise, time, angle)
    variables.residual = noise + 0.03 * variables.model_torque * np.sin(angle + 0.4)
    search = _search(variables)
    first = search.findings_[0]
    assert (first.variable, first.kind) == ("bit_angle_rad", "order 1")
    assert first.variance_explained > 0.5
    # The fitted modulation is the one hidden (3 % at phase 0.4).
    assert first.detail["relative_amplitude"] == pytest.approx(0.03, rel=0.05)


def test_correlated_noise_alone_gives_no_finding() -> None:
    time = np.arange(0.0, 600.0, 1.0 / RATE)
    angle = np.cumsum(np.full(time.size, 12.6 / RATE))
    found = [len(_search(_variables(_correlated_noise(time.size, seed), time, angle),
                         seed).findings_) for seed in range(5)]
    assert sum(found) == 0


def test_the_form_of_a_modulation_is_its_sine_and_cosine() -> None:
    time = np.arange(0.0, 600.0, 1.0 / RATE)
    angle = np.cumsum(np.full(time.size, 12.6 / RATE))
    variables = _variables(np.zeros(time.size), time, angle)
    variables.residual = (_correlated_noise(time.size, 2)
                          + 0.03 * variables.model_torque * np.sin(angle + 0.4))
    folds = block_folds(variables.time, 5, 5.0)
    search = DependenceSearch(n_null=99).fit(variables, folds)
    form = fit_form(search.findings_, variables, folds)
    values = dict(zip([t.key for t in form.terms], form.coefficients, strict=True))
    # 0.03 sin(theta + 0.4) = 0.03 cos(0.4) sin(theta) + 0.03 sin(0.4) cos(theta)
    assert values["order1_sin"] == pytest.approx(0.03 * math.cos(0.4), abs=0.003)
    assert values["order1_cos"] == pytest.approx(0.03 * math.sin(0.4), abs=0.003)
    assert "sin(1 theta)" in form.formula()


def test_the_budget_flags_a_band_the_noise_model_lacks_and_not_the_noise_itself() -> None:
    rate, n = 50.0, 30000
    time = np.arange(n) / rate
    model = 10000.0 + 1500.0 * np.cos(2 * np.pi * time / 9.0)
    noise = NoiseModel(PaperPSD(), 60.0, "the paper's PSD")
    used = np.ones(n, dtype=bool)

    def budget(residual):
        variables = _variables(residual, time, np.zeros(n))
        variables.full_model, variables.full_used, variables.sample_rate_hz = model, used, rate
        variables.full_residual = residual
        return residual_budget(variables, noise, n_surrogates=99, seed=1)

    # Records the noise model itself makes: the budget calls at most 5 % of them excess (its
    # level); 20 records, so more than 2 would be a false-alarm rate the design excludes.
    quiet = [budget(noise.surrogates(model, rate, 1, seed=1000 + k)[0]) for k in range(20)]
    assert sum(b.excess for b in quiet) <= 2
    covered = sum(b.interval[0] <= 0.0 <= b.interval[1] for b in quiet)
    assert covered >= 17  # the 95 % interval holds the true unexplained fraction, zero
    assert sum(b.overstated for b in quiet) <= 2
    assert all("explains the residual" in b.sentence() for b in quiet
               if not (b.excess or b.overstated))
    # A noise model with twice the record's eta and sensor noise (a poor fit) overstates the
    # noise: the budget says so instead of "explains the residual".
    doubled = NoiseModel(PaperPSD(scale=2.0), 120.0, "twice the eta and the sensor noise")
    quiet_record = noise.surrogates(model, rate, 1, seed=1000)[0]
    variables = _variables(quiet_record, time, np.zeros(n))
    variables.full_model, variables.full_used, variables.sample_rate_hz = model, used, rate
    variables.full_residual = quiet_record
    overstated = residual_budget(variables, doubled, n_surrogates=99, seed=1)
    assert overstated.overstated and not overstated.excess
    assert "overstates the noise" in overstated.sentence()
    assert overstated.to_dict()["overstated"] is True
    loud = budget(noise.surrogates(model, rate, 1, seed=1000)[0]
                  + 200.0 * np.sin(2 * np.pi * 3.3 * time))
    assert loud.excess
    assert [b.low_hz <= 3.3 < b.high_hz for b in loud.bands if b.exceeds] == [True]
    # The line lies above the total's band (to 2.5 Hz): the total is within chance, and the
    # sentence says the spectrum, not the total, is what the noise model misses.
    assert loud.interval[0] <= 0.0
    assert "accounts for the residual's total variance" in loud.sentence()
    assert "but not for its spectrum" in loud.sentence()


def test_a_record_without_wob_skips_the_variables_it_lacks() -> None:
    time = np.arange(0.0, 300.0, 0.02)
    speed = 12.6 + 10.0 * np.sin(2 * np.pi * time / 9.0)
    frame = pd.DataFrame({"time_s": time, "bit_speed_rad_s": speed,
                          "torque_on_bit_Nm": 10000.0 + 0.0 * time})
    prepared = prepare_data(frame)
    variables = record_variables(prepared, frame, np.full(time.size, 10000.0))
    for name in ("wob_N", "top_speed_rad_s", "depth_m"):
        assert name not in variables.values
        assert "no" in variables.skipped[name]
    assert "bit_angle_rad" in variables.values


# ---------------------------------------------------------------------------------- writing
def _form_with_wob() -> tuple:
    time = np.arange(0.0, 600.0, 1.0 / RATE)
    wob = 1e5 * (1.0 + 0.15 * np.sin(2 * np.pi * time / 120.0))
    variables = _variables(np.zeros(time.size), time, np.zeros(time.size), {"wob_N": wob})
    speed = variables.values["bit_speed_rad_s"]
    variables.residual = (_correlated_noise(time.size, 3)
                          + 800.0 * (wob - np.median(wob)) / np.median(wob) * speed)
    folds = block_folds(variables.time, 5, 5.0)
    search = DependenceSearch(n_null=99).fit(variables, folds)
    return search.findings_, fit_form(search.findings_, variables, folds)


def test_a_written_effect_imports_registers_and_holds_its_constants(tmp_path, effect_registry):
    findings, form = _form_with_wob()
    path = write_effect(form, findings, tmp_path / "found.py", name="found_wob",
                        command="drillid diagnose x.csv --discover", record="x.csv")
    text = path.read_text()
    assert "found by drillid diagnose --discover" in text.lower()
    assert "drillid diagnose x.csv --discover" in text
    assert load_effect_file(path) == ["found_wob"]
    effect = get_effect("found_wob")
    assert effect.discovered and "wob_N" in effect.requires
    assert effect.fixed == ("wob_reference",)
    # Every coefficient is a parameter with a unit, bounds around the value found and the
    # command as its citation.
    for parameter in effect.parameters:
        assert parameter.unit and parameter.citation.startswith("drillid diagnose --discover")
        assert parameter.lower < parameter.default < parameter.upper
    frame = pd.DataFrame({"wob_N": [9e4, 1e5, 1.2e5]})
    assert effect.guess(frame)["wob_reference"] == pytest.approx(1e5)
    speed_term = next(t for t in form.terms if t.key == "wob_speed")
    assert speed_term.hook == "extra_torque"


def test_writing_over_a_file_is_refused_without_force(tmp_path) -> None:
    findings, form = _form_with_wob()
    target = tmp_path / "found.py"
    target.write_text("# mine\n")
    with pytest.raises(ConfigError, match="--force"):
        write_effect(form, findings, target, name="found_wob2")
    assert target.read_text() == "# mine\n"
    with pytest.raises(ConfigError, match="identifier"):
        write_effect(form, findings, tmp_path / "other.py", name="not valid")
    with pytest.raises(ConfigError, match="library effect"):
        write_effect(form, findings, tmp_path / "other.py", name="stiction")


def test_an_edited_effect_file_that_fails_names_the_file_and_line(tmp_path) -> None:
    path = tmp_path / "edited.py"
    path.write_text(textwrap.dedent("""\
        from drillid.model.effects.base import Effect, register_effect


        @register_effect
        class Edited(Effect):
            name = "edited_by_hand"
            summary = 1 / 0
        """))
    with pytest.raises(ConfigError, match=r"edited\.py, line 7 failed to import: "
                                          r"ZeroDivisionError"):
        load_effect_file(path)
    path.write_text("def broken(:\n    pass\n")
    with pytest.raises(ConfigError, match=r"edited\.py, line 1 failed to import: SyntaxError"):
        load_effect_file(path)


def test_cli_refuses_an_existing_effect_file_before_any_work(tmp_path) -> None:
    target = tmp_path / "found.py"
    target.write_text("# mine\n")
    result = CliRunner().invoke(cli, ["diagnose", str(tmp_path / "missing.csv"), "--law",
                                      "paper", "--write-effect", str(target), "--json",
                                      str(tmp_path / "out.json")])
    assert_clean_error(result, "exists", "--force")
    result = CliRunner().invoke(cli, ["diagnose", str(tmp_path / "missing.csv"), "--law",
                                      "paper", "--write-effect", str(tmp_path / "x.py"),
                                      "--effect-name", "wob_coupling", "--json",
                                      str(tmp_path / "out.json")])
    assert_clean_error(result, "library effect")
    assert target.read_text() == "# mine\n"


# ---------------------------------------------------------------------------------- twins
def null_cv_mse() -> float:
    """The baseline's cross-validated MSE on the hidden records' twin without an effect (the
    same seed, eta and noise): the reference of a measurement artefact, which leaves the
    dynamics alone, so that this record is the one its exact correction would give."""
    frame, _ = null_record(seed=3)
    return Diagnosis("paper", effects=[]).fit(frame).baseline_["cv_rmse_Nm"] ** 2


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(HIDDEN))
def test_a_hidden_effect_the_library_lacks_is_found_written_and_removed(name, tmp_path,
                                                                        effect_registry):
    frame, _, expected = hidden_record(name)
    diagnosis = Diagnosis("paper", effects=[]).fit(frame)
    found = discover_diagnosis(diagnosis, frame)
    assert found.budget_.excess, found.budget_.sentence()
    first = found.findings_[0]
    assert (first.variable, first.kind) in expected, [f.to_dict() for f in found.findings_]
    path = write_effect(found.form_, found.findings_, tmp_path / f"{name}.py",
                        name=f"found_{name}")
    load_effect_file(path)
    candidate = diagnosis.add_candidate(f"found_{name}", frame)
    assert diagnosis.verdict_ == f"found_{name}", candidate["explanation"]
    # The error the effect adds to a model that lacks it: the baseline's CV MSE minus that of
    # the model holding the effect's exact form (its value fitted, from zero) on the same
    # record. An effect on the physics changes the stick-slip cycle too, so the same record
    # without it is not that reference: on the WOB x speed twin the turning points are 34 % of
    # the judged samples against 25 % without the term, and their error no term of the law
    # removes (the exact form removes 31 % of the MSE above the record without the effect;
    # python tests/diagnose/probe_open_world.py). A measurement artefact leaves the dynamics
    # alone: its reference is that record.
    baseline = diagnosis.baseline_["cv_rmse_Nm"] ** 2
    oracles = register_oracles()
    if name in oracles:
        oracle = diagnosis.add_candidate(oracles[name], frame)
        assert oracle["significant"], oracle["explanation"]
        reference = oracle["cv_rmse_Nm"] ** 2
    else:
        reference = null_cv_mse()
    added = baseline - reference
    removed = baseline - candidate["cv_rmse_Nm"] ** 2
    assert added > 0
    assert removed >= 0.6 * added, (removed, added)


@pytest.mark.slow
def test_records_with_nothing_hidden_rarely_give_a_finding() -> None:
    # Twenty records of the paper's law with eta and the sensor noise only, 300 s each, run
    # as `drillid diagnose --discover` runs them (the diagnosis's baseline on its judged
    # samples): the search's family-wise level is 5 %, so at most one of them may show a
    # finding; the budget's level is 5 % too, so more than two records in excess would be a
    # false-alarm rate the design excludes.
    with_findings, in_excess = [], []
    for seed in range(20):
        frame, _ = null_record(seed=100 + seed, duration_s=300.0)
        diagnosis = Diagnosis("paper", effects=[]).fit(frame)
        found = discover_diagnosis(diagnosis, frame, seed=seed)
        if found.findings_:
            with_findings.append((seed, [f.to_dict() for f in found.findings_]))
        if found.budget_.excess:
            in_excess.append((seed, found.budget_.sentence()))
    assert len(with_findings) <= 1, with_findings
    assert len(in_excess) <= 2, in_excess


@pytest.mark.slow
def test_a_library_effect_wins_over_its_discovered_look_alike(tmp_path, effect_registry):
    from drillid.synth import generate

    frame = generate("wob_coupling", duration=600.0, seed=2).frame
    diagnosis = Diagnosis("paper", effects=["wob_coupling"]).fit(frame)
    assert diagnosis.verdict_ == "wob_coupling"
    found = discover_diagnosis(diagnosis, frame)
    assert found.findings_ and found.findings_[0].variable.startswith("wob_N")
    path = write_effect(found.form_, found.findings_, tmp_path / "alike.py", name="alike")
    load_effect_file(path)
    candidate = diagnosis.add_candidate("alike", frame)
    assert candidate["significant"]
    assert diagnosis.verdict_ == "wob_coupling", candidate["explanation"]


@pytest.mark.slow
def test_the_open_world_loop_runs_through_the_commands(tmp_path, effect_registry) -> None:
    # 300 s: the commands and their files are under test here; the numbers are the twins'.
    frame, _, _ = hidden_record("revolution", duration_s=300.0)
    data = tmp_path / "record.csv"
    frame.to_csv(data, index=False)
    effect = tmp_path / "found.py"
    runner = CliRunner()
    result = runner.invoke(cli, ["diagnose", str(data), "--law", "paper", "--effects",
                                 "viscous", "--discover", "--write-effect", str(effect),
                                 "--json", str(tmp_path / "d.json"), "--report",
                                 str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    payload = json.loads((tmp_path / "d.json").read_text())
    discovery = payload["discovery"]
    assert discovery["unexplained_fraction"] > 0.2
    first = discovery["findings"][0]
    assert set(first) >= {"variable", "kind", "variance_explained", "p_value", "detail"}
    assert (first["variable"], first["kind"]) == ("bit_angle_rad", "order 1")
    assert payload["verdict"] == "discovered"
    report = (tmp_path / "report" / "diagnosis.md").read_text()
    for figure in ("discovery_finding_1.png", "discovery_budget.png", "discovery_search.png"):
        assert figure in report and (tmp_path / "report" / figure).stat().st_size > 5000
    assert "| discovered |" in report  # the written effect in the candidate table
    # The written effect loads in calibrate, compare and simulate.
    params = tmp_path / "p.toml"
    result = runner.invoke(cli, ["calibrate", str(data), "--effect-file", str(effect),
                                 "--effects", "discovered", "--min-cycles", "0", "--out",
                                 str(params)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(cli, ["compare", str(data), "--params", str(params),
                                 "--effect-file", str(effect), "--no-dynamic"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(cli, ["simulate", "--params", str(params), "--effect-file",
                                 str(effect), "--omega", "12.6", "--duration", "30"])
    assert result.exit_code == 0, result.output
    assert "gamma" in result.output


@pytest.mark.slow
def test_the_discovery_page_finds_the_shipped_records_modulation(tmp_path,
                                                                  effect_registry) -> None:
    result = CliRunner().invoke(cli, ["discovery-report", "--quick", "--report", str(tmp_path)])
    assert result.exit_code == 0, result.output
    page = (tmp_path / "discovery.md").read_text()
    assert "verdict: **discovered**" in page
    assert "| **bit_angle_rad** | order 1 |" in page
    for figure in ("discovery_finding_1.png", "discovery_budget.png", "discovery_search.png"):
        assert (tmp_path / "figures" / "discovery" / figure).stat().st_size > 5000
    # The calibrated amplitude against the data card's 0.04, within 10 % on the first 300 s
    # (the full record's page: 0.0395).
    row = next(line for line in page.splitlines()
               if line.startswith("| calibrated with the written effect |"))
    assert float(row.split("|")[2]) == pytest.approx(0.04, rel=0.1)
    assert (tmp_path / "examples" / "discovered_revolution.py").exists()
