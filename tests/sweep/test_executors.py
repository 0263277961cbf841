"""Executors and the physics of a small sweep (the Dask cluster: test_dask_cluster.py)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pandas as pd
import pytest

from drillid.errors import SweepError
from drillid.model.psd import PaperPSD
from drillid.sweep.executors import DaskExecutor, SerialExecutor
from drillid.sweep.run import run_sweep


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1.0).connect()


def test_vanishing_noise_sweep_reproduces_the_deterministic_curve(tmp_path, small_config):
    """With std(eta) scaled down 1e4 times every realization is the deterministic run to
    1e-4, so the mean equals the deterministic severity and P(gamma > 0.5) is 0 or 1."""
    config = small_config(samples=2)
    config.psd = PaperPSD(scale=1e-4)
    outcome = run_sweep(config, tmp_path / "quiet", SerialExecutor(), progress=False)
    summary = outcome.summary
    for _, row in summary.iterrows():
        assert row["gamma_mean"] == pytest.approx(row["gamma_deterministic"], rel=1e-4)
        assert row["p_exceed"] == float(row["gamma_deterministic"] > 0.5)


def test_failed_realizations_are_recorded_not_dropped(tmp_path, small_config):
    config = small_config(samples=2, max_iter=1)  # the torque equation cannot converge
    outcome = run_sweep(config, tmp_path / "fail", SerialExecutor(), progress=False)
    assert len(outcome.table) == 6
    assert set(outcome.table["status"]) == {"failed"}
    assert outcome.table["reason"].str.contains("did not converge").all()
    assert list(outcome.summary["n_failed"]) == [2, 2, 2]
    assert list(outcome.summary["n"]) == [0, 0, 0]
    assert all(math.isnan(p) for p in outcome.summary["p_exceed"])
    assert outcome.document["n_failed"] == 6


def test_resume_with_more_samples_extends_the_sweep(tmp_path, small_config):
    folder = tmp_path / "grow"
    first = run_sweep(small_config(samples=2), folder, SerialExecutor(), progress=False)
    second = run_sweep(small_config(samples=3), folder, SerialExecutor(), progress=False)
    assert (first.computed, second.computed, second.already_stored) == (6, 3, 6)
    reference = run_sweep(small_config(samples=3), tmp_path / "ref", SerialExecutor(),
                          progress=False)
    pd.testing.assert_frame_equal(second.table, reference.table, check_exact=True)


@pytest.mark.parametrize("environment, tuned", [({}, False),
                                                ({"MALLOC_TRIM_THRESHOLD_": "65536"}, True)])
def test_allocator_is_tuned_only_where_the_environment_fixed_its_thresholds(environment, tuned):
    """A Dask nanny's MALLOC_TRIM_THRESHOLD_ gets glibc's dynamic values back; a process
    without such a variable (the local pool's workers) is left alone. In a fresh interpreter,
    so this test process's allocator is untouched."""
    if not sys.platform.startswith("linux"):
        pytest.skip("glibc's mallopt")
    script = ("import json\nfrom drillid.sweep.executors import tune_allocator\n"
              "print(json.dumps([tune_allocator(), tune_allocator()]))")
    env = {name: value for name, value in os.environ.items() if not name.startswith("MALLOC_")}
    output = subprocess.run([sys.executable, "-c", script], env={**env, **environment},
                            capture_output=True, text=True, check=True).stdout
    assert json.loads(output.splitlines()[-1]) == [tuned, tuned]
