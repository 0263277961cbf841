"""The sweep on a Dask cluster of several worker processes: kernels built once per machine before
any task, results equal to the serial executor, resumable after the client or a worker is lost.

One LocalCluster (2 worker processes, 1 thread each) serves the module; its workers start on an
empty kernel cache, so the warm-up done by the fixture is the cluster's first build.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from drillid.sweep.executors import DaskExecutor, LocalExecutor, SerialExecutor
from drillid.sweep.plan import SimulationSpec, SweepConfig, Task, omega_grid
from drillid.sweep.run import run_sweep
from drillid.sweep.store import ResultStore
from tests.sweep.interrupt import kill_once_stored, run_sweep_command

REPOSITORY = Path(__file__).resolve().parents[2]


@dataclass
class Cluster:
    address: str
    cache_dir: Path
    first_build: list[dict[str, Any]]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, paper_model, field_string) -> Iterator[Cluster]:
    from dask.distributed import LocalCluster

    cache_dir = tmp_path_factory.mktemp("worker-kernels")
    # The worker processes inherit the environment at start: an empty cache of their own.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DRILLID_CACHE_DIR", str(cache_dir))
        local = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                             dashboard_address=None)
    try:
        config = SweepConfig.from_parameters(paper_model, field_string, [6.0], 1,
                                             duration=150.0)
        executor = DaskExecutor(local.scheduler_address).connect()
        try:
            first_build = executor.warm(config.simulation_spec())
        finally:
            executor.close()
        yield Cluster(local.scheduler_address, cache_dir, first_build)
    finally:
        local.close()


def test_the_workers_of_one_machine_compile_the_kernels_once(cluster):
    build = cluster.first_build
    assert len(build) == 2 and len({entry["pid"] for entry in build}) == 2
    assert len({entry["host"] for entry in build}) == 1
    # The compiler's lock: one worker compiled, the other waited and loaded its library.
    assert sorted(entry["compiled"] for entry in build) == [False, True]
    assert {entry["cache_dir"] for entry in build} == {str(cluster.cache_dir)}
    [library] = {entry["library"] for entry in build}
    assert (cluster.cache_dir / library).is_file()
    # The nanny's MALLOC_TRIM_THRESHOLD_ turned glibc's dynamic mmap threshold off: every
    # worker set the thresholds back (a third of a realization's CPU time went to page faults).
    assert all(entry["allocator_tuned"] for entry in build), build


def test_local_pool_and_dask_cluster_equal_the_serial_result(tmp_path, small_config, cluster):
    config = small_config()
    serial = run_sweep(config, tmp_path / "serial", SerialExecutor(), progress=False)
    local = run_sweep(config, tmp_path / "local", LocalExecutor(2), chunk=1, progress=False)
    dask = run_sweep(config, tmp_path / "dask", DaskExecutor(cluster.address), chunk=2,
                     progress=False)
    assert len(serial.table) == 9 and serial.n_failed == 0
    pd.testing.assert_frame_equal(serial.table, local.table, check_exact=True)
    pd.testing.assert_frame_equal(serial.table, dask.table, check_exact=True)
    pd.testing.assert_frame_equal(serial.summary, dask.summary, check_exact=True)
    # The build report of the cluster's workers is kept with the results.
    assert dask.document["workers"] == 2
    workers = dask.document["workers_build"]
    assert {entry["pid"] for entry in workers} == {entry["pid"] for entry in cluster.first_build}


class InterruptedDask(DaskExecutor):
    """Ctrl-C on the client after ``after`` finished tasks."""

    def __init__(self, address: str, after: int) -> None:
        super().__init__(address)
        self.after = after

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        for count, result in enumerate(super().map_unordered(spec, tasks), start=1):
            yield result
            if count == self.after:
                raise KeyboardInterrupt


def test_interrupted_dask_sweep_resumes_to_the_uninterrupted_result(tmp_path, small_config,
                                                                    cluster):
    config = small_config(samples=4)
    folder = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, folder, InterruptedDask(cluster.address, after=3), chunk=1,
                  progress=False)
    stored = len(ResultStore(folder).table())
    assert stored == 3
    resumed = run_sweep(config, folder, DaskExecutor(cluster.address), chunk=1, progress=False)
    assert (resumed.already_stored, resumed.computed) == (3, 9)
    reference = run_sweep(config, tmp_path / "reference", SerialExecutor(), progress=False)
    pd.testing.assert_frame_equal(resumed.table, reference.table, check_exact=True)


@pytest.mark.slow
def test_killed_dask_client_resumes_from_the_store(tmp_path, paper_model, field_string,
                                                    cluster):
    """SIGKILL the `drillid sweep --scheduler` process once some parts are stored; the same
    command, against the same cluster, completes the table of an uninterrupted sweep."""
    options = ["--omega", "6:12:3", "--samples", "16", "--duration", "1000", "--chunk", "1",
               "--scheduler", cluster.address, "--no-progress"]
    folder = tmp_path / "killed"
    stored = kill_once_stored(folder, options)
    assert 0 < stored < 48
    computed, already = run_sweep_command(folder, options)
    assert already == stored and computed == 48 - stored

    config = SweepConfig.from_parameters(paper_model, field_string, omega_grid(6, 12, 3), 16,
                                         duration=1000.0)
    assert ResultStore(folder).read_config()["config_hash"] == config.config_hash()
    reference = run_sweep(config, tmp_path / "reference", DaskExecutor(cluster.address),
                          progress=False)
    resumed = ResultStore(folder).table()
    assert not resumed.duplicated(["omega_index", "sample"]).any()
    pd.testing.assert_frame_equal(resumed, reference.table, check_exact=True)


class LosesAWorker(DaskExecutor):
    """Kill one worker process (SIGKILL) once the first task has come back."""

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        pids = self.client.run(os.getpid)
        for count, result in enumerate(super().map_unordered(spec, tasks), start=1):
            if count == 1:
                os.kill(pids[min(pids)], signal.SIGKILL)
            yield result


def test_tasks_of_a_lost_worker_are_run_again(tmp_path, small_config, cluster):
    """Last in the module: the cluster's nanny replaces the killed worker."""
    config = small_config(samples=4)
    lossy = run_sweep(config, tmp_path / "lossy", LosesAWorker(cluster.address), chunk=1,
                      progress=False)
    reference = run_sweep(config, tmp_path / "reference", SerialExecutor(), progress=False)
    assert lossy.computed == 12
    pd.testing.assert_frame_equal(lossy.table, reference.table, check_exact=True)
