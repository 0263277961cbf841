"""Benchmark case B3: where one stochastic realization of the sweep spends its time.

For the paper's field string and parameters, at two top speeds (12.6 and 20.5 rad/s), a task of
several realizations is run by :func:`drillid.sweep.executors.run_task`, as a sweep's worker runs
it, and each stage of its realizations is timed from inside that call (:class:`_StageClock`):

* **eta generation**: the Gaussian-process realization (:meth:`StochasticSimulator.eta`, the
  generator's FFT set-up cached as in a sweep);
* **input table**: :func:`drillid.simulate.inputs.input_table` on that eta (rebuilt and timed
  in an identical separate call: it runs inside ``Simulator.run``);
* **compiled kernel**: the call of the C driver (the loop with the Newton solve of the algebraic
  torque equation), with the driver's residual-evaluation counts;
* **metrics**: gamma and the stick-slip statistics of the steady-state window;
* **Parquet**: :meth:`drillid.sweep.store.ResultStore.append` of the task's rows (one part file,
  as the sweep writes one per task).

The **Python overhead** is the rest of the end-to-end time of ``run_task`` once the four compute
stages are taken out (seeds, the simulator's plan and result wrappers, eta's standard deviation,
the outcome rows). The total is ``run_task`` plus Parquet. Every number is the median over a few
repeats, scaled to one 2000-s realization (the cost is proportional to the simulated time); the
shares are of the median total, so they add up to one only when the medians agree (the sanity
check). The cost of a process pool or a cluster (sending tasks and rows) is not here: case B2
measures it.

The **floor** rows put the kernel beside the issue's estimate: 10 modes x 100 000 steps of
straight-line code in a few milliseconds per 2000-s run, about :data:`FLOOR_NS_PER_MODE_STEP`
per mode-step. Wall times are used throughout (the Parquet write waits on the disk), so the load
average is reported: on a loaded machine every stage is inflated alike and the shares still hold.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from drillid.errors import DrillidError
from drillid.model.gaussian import realization_seed
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate.inputs import input_table
from drillid.simulate.result import SimulationResult
from drillid.simulate.runner import LoopOutput, StepPlan
from drillid.simulate.stochastic import StochasticSimulator
from drillid.sweep.executors import available_cores, run_task, worker_simulator
from drillid.sweep.plan import SimulationSpec, SweepConfig, make_tasks
from drillid.sweep.store import ResultStore

SPEEDS = (12.6, 20.5)
REFERENCE_DURATION_S = 2000.0
#: The issue's floor: 10 modes x 100 000 steps in "a few" (here 3) milliseconds per run.
FLOOR_NS_PER_MODE_STEP = 3.0e-3 / (10 * 100_000) * 1e9
#: Tolerance on the sum of the shares. Each stage is a median over repeats, and medians do not
#: add up exactly: on an idle machine they do within 2 %; beside other work (a CI run) they
#: drifted by 4 % of a 70-ms realization. The row is a sanity check of an idle measurement.
SHARE_TOLERANCE = 0.02
#: The compute stages timed one by one, in the order a realization runs them.
COMPUTE_STAGES = ("eta", "inputs", "kernel", "metrics")
STAGE_LABELS = {
    "eta": "eta generation",
    "inputs": "input table",
    "kernel": "compiled kernel (C loop + Newton)",
    "metrics": "metrics (gamma, stick-slip)",
    "parquet": "Parquet write",
    "overhead": "Python overhead (rest of run_task)",
}


def _model() -> tuple[ModelParameters, StringDescription]:
    model = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    return model, string


class _StageClock:
    """Times the stages of the realizations ``run_task`` runs, from inside that very call.

    While active, the simulator's eta draw, compiled-driver call and metrics are wrapped (as
    instance attributes, removed on exit; no code of the package changes) by timers whose own
    cost is a microsecond. The stages are thus measured in the same pass as the end-to-end
    time, so the overhead left over is not a difference of two noisy runs of the kernel. The
    input table is built inside ``Simulator.run``, out of reach of an instance wrapper: it is
    rebuilt afterwards from each recorded eta, an identical call, and timed on its own.
    """

    def __init__(self, stochastic: StochasticSimulator, omega: float) -> None:
        self.stochastic = stochastic
        self.omega = float(omega)
        self.seconds = dict.fromkeys(COMPUTE_STAGES, 0.0)
        self.kernel_calls: list[float] = []
        self.evaluations_per_step: list[float] = []
        self.largest_in_step = 0.0
        self.steps = 0
        self.etas: list[tuple[float, np.ndarray]] = []

    def __enter__(self) -> _StageClock:
        stochastic, simulator = self.stochastic, self.stochastic.simulator
        eta_of, integrate, metrics_of = stochastic.eta, simulator._integrate, stochastic.metrics

        def eta(duration: float, seed: Any) -> np.ndarray:
            started = time.perf_counter()
            values = eta_of(duration, seed)
            self.seconds["eta"] += time.perf_counter() - started
            self.etas.append((duration, values))
            return values

        def kernel(plan: StepPlan) -> LoopOutput:
            started = time.perf_counter()
            output = integrate(plan)
            elapsed = time.perf_counter() - started
            self.seconds["kernel"] += elapsed
            self.kernel_calls.append(elapsed)
            # Driver statistics: [0] residual evaluations in all steps, [1] most in one step.
            self.evaluations_per_step.append(float(output.raw_stats[0]) / max(plan.steps, 1))
            self.largest_in_step = max(self.largest_in_step, float(output.raw_stats[1]))
            self.steps = plan.steps
            return output

        def metrics(result: SimulationResult, *args: Any) -> Any:
            started = time.perf_counter()
            values = metrics_of(result, *args)
            self.seconds["metrics"] += time.perf_counter() - started
            return values

        stochastic.eta, stochastic.metrics = eta, metrics
        simulator._integrate = kernel
        return self

    def __exit__(self, *exc_info: object) -> None:
        del self.stochastic.eta, self.stochastic.metrics
        del self.stochastic.simulator._integrate
        # The input tables of the realizations just run, rebuilt from their recorded etas.
        for duration, eta in self.etas:
            started = time.perf_counter()
            input_table(self.stochastic.law, self.omega, duration, eta, None, None,
                        self.stochastic.input_dt)
            self.seconds["inputs"] += time.perf_counter() - started


def _measure_speed(spec: SimulationSpec, config: SweepConfig, omega_index: int,
                   batch: int, repeats: int, folder: Path) -> dict[str, Any]:
    """Median stage times of one speed [s per realization of ``spec.duration``]."""
    stochastic = worker_simulator(spec)  # the very simulator run_task uses
    task = make_tasks(config, [(omega_index, sample) for sample in range(batch)], batch)[0]
    stage_runs: dict[str, list[float]] = {name: [] for name in COMPUTE_STAGES}
    kernel_calls: list[float] = []
    evaluations: list[float] = []
    end_to_end: list[float] = []
    overhead: list[float] = []
    parquet: list[float] = []
    largest_in_step = 0.0
    steps = 0
    for repeat in range(repeats):
        with _StageClock(stochastic, config.omegas[omega_index]) as clock:
            started = time.perf_counter()
            _, rows = run_task(spec, task)
            seconds = time.perf_counter() - started
        if len(clock.kernel_calls) != batch:
            raise DrillidError(f"B3 timed {len(clock.kernel_calls)} kernel calls in a task of "
                                 f"{batch} realizations")
        for name in COMPUTE_STAGES:
            stage_runs[name].append(clock.seconds[name] / batch)
        end_to_end.append(seconds / batch)
        # The input table is timed in a separate call, but run_task built it too: its time is
        # inside the end-to-end time, so it is taken out with the other stages.
        overhead.append((seconds - sum(clock.seconds.values())) / batch)
        kernel_calls += clock.kernel_calls
        evaluations += clock.evaluations_per_step
        largest_in_step = max(largest_in_step, clock.largest_in_step)
        steps = clock.steps
        # A fresh folder per repeat: the sweep writes each task's rows as one new part file.
        store = ResultStore(folder / f"omega-{omega_index}-repeat-{repeat}").open(config)
        try:
            started = time.perf_counter()
            store.append(rows)
            parquet.append((time.perf_counter() - started) / batch)
        finally:
            store.close()
    stages = {name: statistics.median(values) for name, values in stage_runs.items()}
    stages["parquet"] = statistics.median(parquet)
    # Measured as a difference within each repeat; noise can still make it negative, which the
    # sanity check then reports instead of hiding.
    stages["overhead"] = statistics.median(overhead)
    run_task_s = statistics.median(end_to_end)
    return {
        "omega": float(config.omegas[omega_index]),
        "stages_s": stages,
        "run_task_s": run_task_s,
        "total_s": run_task_s + stages["parquet"],
        "kernel_calls_s": kernel_calls,
        "evaluations_per_step": statistics.median(evaluations),
        "max_evaluations_in_step": largest_in_step,
        "steps": steps,
        "stage_runs_s": stage_runs,
        "end_to_end_s": end_to_end,
        "overhead_s": overhead,
        "parquet_s": parquet,
    }


def _rows_of_speed(measured: dict[str, Any], scale: float, modes: int) -> list[dict]:
    """Table rows of one speed; ``scale`` turns a realization's seconds into a 2000-s one's."""
    label = f"{measured['omega']:g} rad/s"
    stages, total = measured["stages_s"], measured["total_s"]
    shares = {name: value / total for name, value in stages.items()}
    rows = []
    for name, value in stages.items():
        rows.append({"metric": f"{label}: {STAGE_LABELS[name]}", "value": value * scale,
                     "unit": "s / 2000-s run", "target": "> 0", "ok": value > 0})
        rows.append({"metric": f"{label}: {STAGE_LABELS[name]}, share", "value": shares[name],
                     "unit": "-", "target": "-", "ok": None})
    share_sum = sum(shares.values())
    kernel_per_step = stages["kernel"] / measured["steps"]
    per_mode_step_ns = kernel_per_step / modes * 1e9
    rows += [
        {"metric": f"{label}: total (run_task + Parquet)", "value": total * scale,
         "unit": "s / 2000-s run", "target": "> 0", "ok": total > 0},
        {"metric": f"{label}: sum of shares", "value": share_sum, "unit": "-",
         "target": f"1 +- {SHARE_TOLERANCE:g}", "ok": abs(share_sum - 1.0) <= SHARE_TOLERANCE},
        {"metric": f"{label}: residual evaluations per step (Newton, median)",
         "value": measured["evaluations_per_step"], "unit": "-", "target": "-", "ok": None},
        {"metric": f"{label}: residual evaluations, largest in one step",
         "value": measured["max_evaluations_in_step"], "unit": "-", "target": "-", "ok": None},
        {"metric": f"{label}: kernel per step", "value": kernel_per_step * 1e6, "unit": "us",
         "target": "-", "ok": None},
        {"metric": f"{label}: floor, kernel per mode-step (floor ~"
                   f"{FLOOR_NS_PER_MODE_STEP:g} ns)", "value": per_mode_step_ns,
         "unit": "ns", "target": "-", "ok": None},
        {"metric": f"{label}: floor, kernel / floor", "value": per_mode_step_ns
         / FLOOR_NS_PER_MODE_STEP, "unit": "x", "target": "-", "ok": None},
    ]
    return rows


def run(quick: bool = False) -> dict:
    """Measure case B3 (``quick``: 200-s realizations and fewer repeats; indicative only).

    Returns
    -------
    dict
        ``rows`` for the table, and the raw numbers: per speed the median stage times
        (``stages_s``, seconds per realization of ``duration_s``), every kernel call, the
        per-repeat stage, end-to-end and Parquet times, and the driver's evaluation counts.
    """
    model, string = _model()
    duration = 200.0 if quick else REFERENCE_DURATION_S
    # Realizations per task: the sweep's for the full study (default_chunk caps it at 25).
    batch = 3 if quick else 25
    repeats = 3
    load_start = os.getloadavg()[0]
    config = SweepConfig.from_parameters(model, string, list(SPEEDS), samples=batch,
                                         duration=duration)
    spec = config.simulation_spec()
    stochastic = worker_simulator(spec)
    # Load the kernels and build the eta generator (FFT plan) before any clock starts: a sweep
    # pays both once per worker, not per realization.
    stochastic.realization(SPEEDS[0], duration, realization_seed(spec.root_seed, 0, 0))
    modes = string.reduced.modes
    scale = REFERENCE_DURATION_S / duration
    speeds = []
    with tempfile.TemporaryDirectory(prefix="drillid-b3-") as folder:
        for omega_index in range(len(SPEEDS)):
            speeds.append(_measure_speed(spec, config, omega_index, batch, repeats,
                                         Path(folder)))
    load_end = os.getloadavg()[0]
    rows = [row for measured in speeds for row in _rows_of_speed(measured, scale, modes)]
    rows.append({"metric": f"load average (start, end; timings meaningful below "
                           f"{available_cores()})", "value": f"{load_start:.1f},{load_end:.1f}",
                 "unit": "-", "target": "-", "ok": None})
    return {"rows": rows, "quick": quick, "duration_s": duration, "batch": batch,
            "repeats": repeats, "modes": modes, "dt_s": stochastic.simulator.dt,
            "scale_to_2000_s": scale, "speeds": speeds, "load_average": [load_start, load_end]}
