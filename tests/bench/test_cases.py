"""Every benchmark case runs at its quick size and reports what it promises.

Timings depend on the machine, so only what does not is asserted: the table's shape, and the
accuracy rows each case exists to show (a benchmark that is fast because it computed the wrong
thing must fail here). No timing row is judged at the quick size (its verdict is None, never a
pass because the run was small), and no row without a target carries a verdict.
"""

from __future__ import annotations

import importlib
import math
import statistics

import pytest

from drillid.bench import CASES, NOT_JUDGED_QUICK, ON_REQUEST, judge_timing

ROW_KEYS = {"metric", "value", "unit", "target", "ok"}


def run_case(name: str) -> dict:
    module, function = {**CASES, **ON_REQUEST}[name].split(":")
    result = getattr(importlib.import_module(module), function)(quick=True)
    assert result["rows"], f"{name} reports no rows"
    for row in result["rows"]:
        assert ROW_KEYS <= set(row), f"{name}: row {row} lacks {ROW_KEYS - set(row)}"
        assert row["ok"] in (True, False, None), f"{name}: verdict {row['ok']!r} of {row}"
        if str(row["target"]).strip() in ("", "-"):
            assert row["ok"] is None, f"{name}: a row without a target has a verdict: {row}"
        if NOT_JUDGED_QUICK in str(row["target"]):
            assert row["ok"] is None, f"{name}: {row}"
    return result


def test_a_timing_row_is_judged_in_a_full_run_and_not_in_a_quick_one() -> None:
    missed = {"metric": "wall", "value": 9.0, "unit": "s", "target": "<= 5", "ok": False}
    assert judge_timing(missed, quick=False) is missed
    quick = judge_timing(missed, quick=True)
    assert quick["ok"] is None and quick["target"] == f"<= 5 ({NOT_JUDGED_QUICK})"
    assert missed["ok"] is False  # the full run's row is not changed
    # A quick run withholds a met verdict just as a missed one.
    assert judge_timing({**missed, "ok": True}, quick=True)["ok"] is None


def row(result: dict, starts: str) -> dict:
    matches = [r for r in result["rows"] if r["metric"].startswith(starts)]
    assert len(matches) == 1, f"no single row starting {starts!r}"
    return matches[0]


def test_lawfit_case_fits_the_law_within_its_target() -> None:
    result = run_case("LAWFIT")
    assert row(result, "Ipopt status")["value"] == "Solve_Succeeded"
    curve = row(result, "law curve error")
    assert curve["ok"] and 0 < curve["value"] <= 1.0
    # The wall time at 6000 samples says nothing about the 30 000-sample target.
    assert row(result, "law fit wall time")["ok"] is None


def test_sweep_case_measures_positive_costs_in_one_run() -> None:
    result = run_case("B2")
    for starts in ("throughput", "sub-sweep 12 x 500 s, 1 worker", "scaling 1 -> 2 workers",
                   "local pool, 2 workers: 2000-s realizations / s / worker",
                   "Dask LocalCluster, 2 workers: 2000-s realizations / s / worker",
                   "Dask / local pool throughput per worker", "peak memory"):
        value = float(row(result, starts)["value"])
        assert math.isfinite(value) and value > 0, starts
    # Same seeds on Dask and on the local pool: the same rows, bit for bit.
    same = row(result, "Dask rows identical to the local pool's")
    assert same["ok"] is True and same["value"] == "yes"
    ratio = row(result, "Dask / local pool throughput per worker")
    assert ratio["target"].startswith(">= 0.9") and ratio["ok"] is None
    assert ratio["value"] == pytest.approx(result["dask_ratio"])
    for starts in ("hardware ceiling", "load average", "scaling / hardware ceiling"):
        assert row(result, starts)["ok"] is None, starts


def test_diagnose_case_names_the_hidden_stiction() -> None:
    result = run_case("DIAGNOSE")
    assert result["verdict"] == "stiction"
    assert row(result, "verdict is the hidden effect")["ok"] is True
    ratio = row(result, "diagnose / B1's reference run")
    assert ratio["target"].startswith("<= 20") and ratio["ok"] is None
    assert ratio["value"] == pytest.approx(result["wall_s"] / result["reference_s"])
    assert 0 < result["reference_s"] < result["wall_s"]


@pytest.mark.slow
def test_defaults_case_default_fit_within_one_percent_on_every_twin() -> None:
    result = run_case("DEFAULTS")
    defaults = [r for r in result["rows"] if "default fit" in r["metric"]]
    assert len(defaults) == 6
    assert all(r["ok"] and r["value"] <= 1.0 for r in defaults), defaults


def test_realization_case_splits_the_time_into_measured_stages() -> None:
    result = run_case("B3")
    assert len(result["speeds"]) == 2
    for measured in result["speeds"]:
        stages, total = measured["stages_s"], measured["total_s"]
        assert set(stages) == {"eta", "inputs", "kernel", "metrics", "parquet", "overhead"}
        for name, value in stages.items():
            assert math.isfinite(value) and value > 0, name
        # Bookkeeping: within each repeat the overhead is the end-to-end time minus the timed
        # stages, so over the repeats the mean stages add up to the mean total exactly; the
        # medians the table reports only do so up to timing noise (a loaded machine moves them
        # by a few percent, so that row is reported, not asserted).
        runs = measured["stage_runs_s"]
        mean = statistics.fmean
        parts = (sum(mean(runs[name]) for name in runs) + mean(measured["overhead_s"])
                 + mean(measured["parquet_s"]))
        assert parts == pytest.approx(mean(measured["end_to_end_s"])
                                      + mean(measured["parquet_s"]), rel=1e-9)
        assert sum(stages.values()) / total == pytest.approx(1.0, abs=0.25)
        # The kernel's time is its own measurement: one timed call per realization, whose
        # per-repeat means give the stage, never the remainder of the end-to-end time.
        calls = measured["kernel_calls_s"]
        assert len(calls) == result["batch"] * result["repeats"]
        per_repeat = [sum(calls[k:k + result["batch"]]) / result["batch"]
                      for k in range(0, len(calls), result["batch"])]
        assert stages["kernel"] == pytest.approx(sorted(per_repeat)[len(per_repeat) // 2])
        assert stages["kernel"] < measured["run_task_s"]
        label = f"{measured['omega']:g} rad/s"
        share = row(result, f"{label}: compiled kernel (C loop + Newton), share")
        assert share["value"] == pytest.approx(stages["kernel"] / total)
        assert row(result, f"{label}: sum of shares")["value"] > 0
        # The Newton loop evaluates the residual at least once per step.
        assert measured["evaluations_per_step"] >= 1.0
        assert measured["steps"] > 0


@pytest.mark.slow
def test_study_case_runs_the_command_and_compares_with_the_former_step() -> None:
    result = run_case("STUDY")
    assert result["realizations"] == 3 * 20
    assert result["dt_s"] > 0.005  # the step chosen by accuracy is larger than the former one
    # Same seeds at both steps: every stored pair compared, and the study's answer unchanged
    # within its Monte Carlo error.
    assert sum(speed["pairs"] for speed in result["per_speed"]) == 3 * 20
    assert row(result, "largest change of mean gamma")["ok"]
    assert 0 < result["peak_memory_mb"] < 4096
    assert len(result["per_speed"]) == 3


@pytest.mark.slow
def test_cycles_case_recovers_the_twin_from_a_start_that_is_not_the_answer() -> None:
    """The field-cycles issue's twin test: a record made by the synthetic generator from a
    sticking law (50 Hz, noise, eta, smoothing); the cycle fit, started away from the truth,
    brings the cycle statistics and the torque curve (numpy reference, both branches) within
    3 %."""
    from drillid.bench.cycles import WRONG_START

    result = run_case("CYCLES")
    assert row(result, "largest cycle statistic error")["ok"], result["cycle_errors"]
    assert row(result, "law curve error against the truth")["ok"], result["curve_error"]
    # The start was not the answer: ten times the final misfit, its curve more than 3 % off.
    assert {name: result["start"][name] for name in WRONG_START} == WRONG_START
    assert result["start_objective"] > 10 * result["objective"]
    assert result["start_curve_error"] > 0.03
    summary = result["summary"]
    assert {"period_s", "stick_s", "slip_s", "gamma"} <= set(summary["cycles"]["measured"])
    assert set(summary["cycles"]["measured"]) == set(summary["cycles"]["model"]) - {"n_cycles"}
    assert set(summary["determined_by"]) == set(summary["free"])
    assert result["simulations"] > 0
    ratio = row(result, "calibrate --level cycles / B1's reference run")
    assert ratio["target"].startswith("<= 60") and ratio["ok"] is None
    assert ratio["value"] == pytest.approx(result["wall_s"] / result["reference_s"])


@pytest.mark.slow
def test_discover_case_finds_the_hidden_modulation_and_times_it_against_the_reference() -> None:
    result = run_case("DISCOVER")
    assert row(result, "first finding")["ok"], result["findings"]
    ratio = row(result, "ratio to the hand-written reference")
    assert ratio["value"] == pytest.approx(result["discover_s"] / result["reference_s"])
    # A row without a target says so: no "met" for it.
    assert row(result, "--discover wall time")["ok"] is None


@pytest.mark.slow
def test_startup_case_times_the_commands_against_numpy_and_lists_no_deferred_import() -> None:
    result = run_case("STARTUP")
    assert 0 < result["numpy_s"] and 0 < result["help_s"] and 0 < result["simulate_s"]
    assert row(result, "drillid --help")["target"] == f"<= 4 ({NOT_JUDGED_QUICK})"
    assert row(result, "drillid simulate")["target"] == f"<= 8 ({NOT_JUDGED_QUICK})"
    # Not a timing: what each command's module imports before it is used.
    assert result["deferred_imports"] and not any(result["deferred_imports"].values())
