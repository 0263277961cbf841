"""Same seeds, same results, bit for bit, whatever the executor; physics of a small sweep."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from drillid.errors import SweepError
from drillid.model.psd import PaperPSD
from drillid.sweep.executors import DaskExecutor, LocalExecutor, SerialExecutor
from drillid.sweep.run import run_sweep


def test_local_pool_and_dask_cluster_equal_the_serial_result(tmp_path, small_config):
    from dask.distributed import LocalCluster

    config = small_config()
    serial = run_sweep(config, tmp_path / "serial", SerialExecutor(), progress=False)
    local = run_sweep(config, tmp_path / "local", LocalExecutor(2), chunk=1, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                      processes=True) as cluster:
        dask = run_sweep(config, tmp_path / "dask", DaskExecutor(cluster.scheduler_address),
                         chunk=2, progress=False)
    assert len(serial.table) == 9 and serial.n_failed == 0
    pd.testing.assert_frame_equal(serial.table, local.table, check_exact=True)
    pd.testing.assert_frame_equal(serial.table, dask.table, check_exact=True)
    pd.testing.assert_frame_equal(serial.summary, dask.summary, check_exact=True)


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
