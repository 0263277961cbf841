"""Benchmark case B2: throughput and scaling of the stochastic Monte Carlo sweep.

Rows: 2000-s stochastic realizations per second per core (CPU time of a serial loop in one
process, so other load on the machine does not distort it), a measured sub-sweep with the local
pool on 1 and 2 workers (wall time; their ratio is the scaling), the paper's full study
(22 speeds x 500 samples x 2000 s) projected from the 2-worker sub-sweep (its work rate plus
its measured start-up and summary time), the same sub-sweep on a Dask LocalCluster of 2 worker
processes (1 thread each; its passes alternate with the 2-worker pool's, both warm, so the two
see the same load, the faster of two passes of each kept; realizations per second per worker
beside the local pool's, and their ratio, target >= 0.9: the cost of sending tasks through a
scheduler, as on a cluster of several machines; and whether its rows equal the local pool's bit
for bit), and the peak resident memory of the benchmark
process plus its workers. The load average is reported because wall-time ratios are only
meaningful on an otherwise idle machine, and the scaling of a pure-Python burn on two
processes beside the sweep's: the hardware's own ceiling at that moment (two vCPUs are not
always two free cores); neither has a target. Quick: shorter runs, the timing rows not judged.
"""

from __future__ import annotations

import logging
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

from drillid.bench import judge_timing
from drillid.model.gaussian import realization_seed
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.sweep.executors import DaskExecutor, Executor, LocalExecutor, available_cores
from drillid.sweep.plan import (
    SimulationSpec,
    SweepConfig,
    Task,
    default_chunk,
    make_tasks,
    omega_grid,
)
from drillid.sweep.run import run_sweep

logger = logging.getLogger(__name__)

FULL_STUDY_REALIZATIONS = 22 * 500
FULL_STUDY_TARGET_S = 300.0
SCALING_TARGET = 1.85
MEMORY_TARGET_MB = 1024.0
#: Dask LocalCluster / local pool, realizations per second per worker (issue 26).
DASK_RATIO_TARGET = 0.9


def _model() -> tuple[ModelParameters, StringDescription]:
    model = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    return model, string


def _peak_memory_mb(workers: int) -> float:
    """Peak RSS of this process plus ``workers`` times the largest finished child [MB].

    ``ru_maxrss`` of RUSAGE_CHILDREN is the largest single descendant, so the sum is an upper
    bound of the memory the sweep held at once.
    """
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (own + workers * child) / 1024.0


def _cpu_s(pids: list[int]) -> float:
    """CPU time (user + system) the processes ``pids`` have used so far [s].

    Over a pass, the difference is the CPU time the workers spent on it, which other load on
    the machine does not inflate the way it inflates wall time.
    """
    import psutil  # a dependency of dask.distributed

    total = 0.0
    for pid in pids:
        try:
            times = psutil.Process(pid).cpu_times()
        except psutil.Error:  # exited meanwhile
            continue
        total += times.user + times.system
    return total


def _children() -> list[int]:
    """Process ids of this process's living descendants."""
    import psutil

    return [child.pid for child in psutil.Process().children(recursive=True)]


def _timed_pass(executor: Executor, spec: SimulationSpec, tasks: list[Task], pids: list[int]
                ) -> tuple[float, float, list[dict]]:
    """One pass of ``tasks``: its wall time [s], the CPU time of ``pids`` [s] and the rows."""
    cpu, started = _cpu_s(pids), time.perf_counter()
    rows = [row for _, batch in executor.map_unordered(spec, tasks) for row in batch]
    return time.perf_counter() - started, _cpu_s(pids) - cpu, rows


def _pool_beside_dask(spec: SimulationSpec, tasks: list[Task], warm: list[Task], workers: int,
                      passes: int) -> dict[str, Any]:
    """The local pool and a Dask LocalCluster of ``workers`` each, passes alternating.

    Both are started and warmed (kernels loaded in every worker) before any clock starts; then
    ``tasks`` run on the pool, on the cluster, on the pool, ... ``passes`` times each, so the
    two see the same load on the machine; the faster pass of each is kept. The cluster has
    ``workers`` worker processes of 1 thread (its scheduler runs in this process).

    Returns
    -------
    dict
        ``local`` and ``dask``: (wall [s], workers' CPU [s]) of the faster pass; ``local_rows``
        and ``dask_rows`` of the last passes; ``tuned``, how many Dask workers had their malloc
        thresholds restored by the warm-up (:func:`drillid.sweep.executors.tune_allocator`).
    """
    from dask.distributed import LocalCluster

    pool = LocalExecutor(workers)
    pool.start(spec)
    try:
        for _ in pool.map_unordered(spec, warm):
            pass
        pool_pids = _children()
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            dask = DaskExecutor(cluster.scheduler_address).connect()
            try:
                dask.start(spec)  # every worker loads its kernels before the clock starts
                for _ in dask.map_unordered(spec, warm):
                    pass
                dask_pids = [entry["pid"] for entry in dask.build_info or []]
                local, remote = [], []
                for _ in range(passes):
                    wall, cpu, local_rows = _timed_pass(pool, spec, tasks, pool_pids)
                    local.append((wall, cpu))
                    wall, cpu, dask_rows = _timed_pass(dask, spec, tasks, dask_pids)
                    remote.append((wall, cpu))
                tuned = sum(bool(entry.get("allocator_tuned"))
                            for entry in dask.build_info or [])
            finally:
                dask.close()
    finally:
        pool.close()
    return {"local": min(local), "dask": min(remote), "local_rows": local_rows,
            "dask_rows": dask_rows, "tuned": tuned}


def _by_position(rows: list[dict]) -> dict[tuple[int, int], str]:
    """Rows keyed by (omega index, sample), each as the repr of its sorted items."""
    return {(row["omega_index"], row["sample"]): repr(sorted(row.items())) for row in rows}


def _burn(count: int) -> float:
    """CPU-bound pure-Python work (no memory traffic, no drillid): its wall time [s]."""
    started = time.perf_counter()
    total = 0
    for k in range(count):
        total += k * k
    return time.perf_counter() - started


def hardware_scaling(count: int = 5_000_000) -> float:
    """How much faster two processes finish two equal burns than one process does both.

    The ceiling of any 1 -> 2 worker scaling on this machine at this moment: on two
    independent cores it is 2; on two hyperthreads of one core, or a host that gives the
    second vCPU only part of a core, it is less.
    """
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_burn, [1000, 1000]))  # start both processes before the clock
        one = _burn(count) + _burn(count)
        started = time.perf_counter()
        list(pool.map(_burn, [count, count]))
        two = time.perf_counter() - started
    return one / two


def run(quick: bool = False) -> dict:
    """Measure case B2 (``quick``: shorter runs and a smaller sub-sweep; indicative only)."""
    model, string = _model()
    duration = 500.0 if quick else 2000.0
    load_start = os.getloadavg()[0]

    # Throughput: a serial loop in this process (one simulator, compiled kernels loaded once).
    config = SweepConfig.from_parameters(model, string, [6.0, 12.0, 20.0, 27.0], samples=1,
                                         duration=duration)
    simulator = config.simulation_spec().build()
    simulator.run(12.0, duration, realization_seed(0, 0, 0))  # load kernels, warm the caches
    count = 4 if quick else 12
    cpu_start, wall_start = time.process_time(), time.perf_counter()
    for k in range(count):
        omega = config.omegas[k % len(config.omegas)]
        simulator.realization(omega, duration, realization_seed(99, k % 4, k))
    cpu = time.process_time() - cpu_start
    wall = time.perf_counter() - wall_start
    # Express in 2000-s realizations: the cost is proportional to the simulated time.
    per_core = count * duration / 2000.0 / cpu

    # Sub-sweep on 1 and 2 workers, the same plan. The scaling compares the work phase only:
    # each pool is started and warmed (every worker spawned, kernels loaded) before the clock
    # starts, since the start-up (about 1-2 s) would otherwise dominate a short sub-sweep.
    # 80 realizations (some 2 s of work on two workers), each pool timed twice and the
    # faster pass kept, for both pool sizes alike: on this shared VM a single 1-s pass moved
    # the scaling between 1.6 and 1.9 from one run to the next.
    samples = 3 if quick else 20
    grid = omega_grid(6, 27, 7)  # 6, 13, 20, 27: cheap and costly speeds alike
    sub = SweepConfig.from_parameters(model, string, grid, samples=samples, duration=duration)
    spec = sub.simulation_spec()
    items = list(sub.items())

    def sweep_tasks(workers: int) -> list[Task]:
        # Tasks as run_sweep makes them for this many workers (default_chunk: about 8 per
        # worker), so the scaling and the Dask ratio are the sweep's, with its task traffic.
        return make_tasks(sub, items, default_chunk(len(items), workers))

    work, work_cpu = {}, {}
    passes = 1 if quick else 2
    # One worker alone; two workers beside a Dask LocalCluster of two, their passes alternating.
    pool = LocalExecutor(1)
    pool.start(spec)
    for _ in pool.map_unordered(spec, make_tasks(sub, [(0, 0)] * 2, 1)):
        pass
    pool_pids = _children()
    timed = []
    for _ in range(passes):
        wall_pass, cpu_pass, rows = _timed_pass(pool, spec, sweep_tasks(1), pool_pids)
        timed.append((wall_pass, cpu_pass))
    work[1], work_cpu[1] = min(timed)
    pool.close()
    both = _pool_beside_dask(spec, sweep_tasks(2), make_tasks(sub, [(0, 0)] * 4, 1), 2, passes)
    (work[2], work_cpu[2]), (dask_work, dask_cpu) = both["local"], both["dask"]
    rows, dask_rows, tuned = both["local_rows"], both["dask_rows"], both["tuned"]
    for label, measured in (("", rows), (" Dask", dask_rows)):
        failed = sum(row["status"] != "ok" for row in measured)
        if failed:
            logger.warning("%d realizations failed in the B2%s sub-sweep", failed, label)
    # Same seeds, same numbers: the Dask rows against the local pool's, bit for bit (repr of
    # every value, so NaN equals NaN).
    identical = _by_position(dask_rows) == _by_position(rows)
    # The same sub-sweep end to end through `run_sweep` (pool start, store, summary).
    with tempfile.TemporaryDirectory(prefix="drillid-b2-") as folder:
        started = time.perf_counter()
        run_sweep(sub, Path(folder) / "sweep", LocalExecutor(2), progress=False)
        end_to_end = time.perf_counter() - started
    realizations = len(grid) * samples
    scaling = work[1] / work[2]
    rate_two = realizations * duration / 2000.0 / work[2]
    overhead = max(end_to_end - work[2], 0.0)
    projected = FULL_STUDY_REALIZATIONS / rate_two + overhead
    local_per_worker = rate_two / 2
    dask_per_worker = realizations * duration / 2000.0 / dask_work / 2
    dask_ratio = dask_per_worker / local_per_worker
    # Workers' CPU time per 2000-s realization [ms], in the fastest pass of each.
    local_cpu_ms = 1e3 * work_cpu[2] / (realizations * duration / 2000.0)
    dask_cpu_ms = 1e3 * dask_cpu / (realizations * duration / 2000.0)
    memory = _peak_memory_mb(2)
    ceiling = hardware_scaling(2_000_000 if quick else 10_000_000)
    load_end = os.getloadavg()[0]
    rows = [
        judge_timing({"metric": "throughput (2000-s realizations / s / core, CPU time)",
                      "value": per_core, "unit": "1/s",
                      "target": f">= {FULL_STUDY_REALIZATIONS / FULL_STUDY_TARGET_S / 2:.3g}",
                      "ok": per_core >= FULL_STUDY_REALIZATIONS / FULL_STUDY_TARGET_S / 2},
                     quick),
        {"metric": "serial loop wall / CPU time (~1 when idle)", "value": wall / cpu,
         "unit": "-", "target": "-", "ok": None},
        {"metric": f"sub-sweep {realizations} x {duration:g} s, 1 worker (work)",
         "value": work[1], "unit": "s", "target": "-", "ok": None},
        {"metric": f"sub-sweep {realizations} x {duration:g} s, 2 workers (work)",
         "value": work[2], "unit": "s", "target": "-", "ok": None},
        {"metric": "sub-sweep, 2 workers, end to end (drillid.sweep.run_sweep)",
         "value": end_to_end, "unit": "s", "target": "-", "ok": None},
        judge_timing({"metric": "scaling 1 -> 2 workers", "value": scaling, "unit": "x",
                      "target": f">= {SCALING_TARGET}", "ok": scaling >= SCALING_TARGET},
                     quick),
        {"metric": "hardware ceiling: the same pure-Python burn, 2 processes vs 1 "
                   "(2 on two free cores)", "value": ceiling, "unit": "x", "target": "-",
         "ok": None},
        {"metric": "scaling / hardware ceiling", "value": scaling / ceiling, "unit": "-",
         "target": "-", "ok": None},
        {"metric": "local pool, 2 workers: 2000-s realizations / s / worker",
         "value": local_per_worker, "unit": "1/s", "target": "-", "ok": None},
        {"metric": "Dask LocalCluster, 2 workers: 2000-s realizations / s / worker",
         "value": dask_per_worker, "unit": "1/s", "target": "-", "ok": None},
        judge_timing({"metric": "Dask / local pool throughput per worker", "value": dask_ratio,
                      "unit": "x", "target": f">= {DASK_RATIO_TARGET:g}",
                      "ok": dask_ratio >= DASK_RATIO_TARGET}, quick),
        {"metric": "local pool, 2 workers: workers' CPU time per 2000-s realization",
         "value": local_cpu_ms, "unit": "ms", "target": "-", "ok": None},
        {"metric": "Dask LocalCluster, 2 workers: workers' CPU time per 2000-s realization",
         "value": dask_cpu_ms, "unit": "ms", "target": "-", "ok": None},
        {"metric": "Dask / local pool workers' CPU time per realization (hardly moved by load)",
         "value": dask_cpu_ms / local_cpu_ms, "unit": "x", "target": "-", "ok": None},
        {"metric": "Dask workers with glibc's malloc thresholds restored "
                   "(drillid.sweep.executors.tune_allocator)", "value": tuned, "unit": "workers",
         "target": "-", "ok": None},
        {"metric": "Dask rows identical to the local pool's (same seeds, every column)",
         "value": "yes" if identical else "no", "unit": "", "target": "yes",
         "ok": identical},
        judge_timing({"metric": "full study projected (22 x 500 x 2000 s, 2 workers)",
                      "value": projected, "unit": "s", "target": f"<= {FULL_STUDY_TARGET_S:g}",
                      "ok": projected <= FULL_STUDY_TARGET_S}, quick),
        {"metric": "peak memory (process + 2 workers)", "value": memory, "unit": "MB",
         "target": f"<= {MEMORY_TARGET_MB:g}", "ok": memory <= MEMORY_TARGET_MB},
        {"metric": f"load average (start, end; timings meaningful below {available_cores()})",
         "value": f"{load_start:.1f},{load_end:.1f}", "unit": "-", "target": "-", "ok": None},
    ]
    return {"rows": rows, "quick": quick, "duration_s": duration, "sub_sweep_speeds": grid,
            "sub_sweep_samples": samples, "work_s": work, "dask_work_s": dask_work,
            "dask_ratio": dask_ratio, "local_cpu_ms": local_cpu_ms, "dask_cpu_ms": dask_cpu_ms,
            "dask_identical": identical, "dask_tuned_workers": tuned,
            "end_to_end_s": end_to_end, "start_up_s": overhead, "cores": available_cores(),
            "hardware_scaling": ceiling}
