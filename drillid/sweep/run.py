"""Run a Monte Carlo stability sweep: plan, execute, store as results arrive, summarize.

>>> from drillid.model.params_io import ModelParameters
>>> from drillid.model.string import StringDescription
>>> from drillid.sweep.plan import SweepConfig, omega_grid
>>> config = SweepConfig.from_parameters(
...     ModelParameters.read("calibration/paper.toml"),
...     StringDescription.from_toml("calibration/field_string.toml"),
...     omega_grid(6, 27, 1), samples=500, duration=2000.0)
>>> outcome = run_sweep(config, "out/sweep")                      # doctest: +SKIP

The order of work: the configuration is checked against an existing folder (read only), the
executor is started (a Dask scheduler is contacted) and only then is anything written, so bad
input and unreachable schedulers leave no trace. Each finished task is appended to the Parquet
dataset at once; an interrupted sweep resumes from what is stored. Plots are made by the
callers (:mod:`drillid.plots.stochastic`), which sit above this layer.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from drillid.errors import SweepError
from drillid.serialize import write_json
from drillid.sweep import stats
from drillid.sweep.executors import Executor, LocalExecutor
from drillid.sweep.plan import SweepConfig, default_chunk, make_tasks
from drillid.sweep.store import ResultStore

logger = logging.getLogger(__name__)

__all__ = ["SweepOutcome", "run_sweep", "summarize_sweep"]

SUMMARY_FILE = "summary.json"
DETERMINISTIC_FILE = "deterministic.json"
#: Exceedance probability whose speed the paper quotes (5 % at about 20.5 rad/s).
REFERENCE_PROBABILITY = 0.05


@dataclass
class SweepOutcome:
    """What a sweep produced (also written to ``DIR/summary.json``)."""

    directory: Path
    config: SweepConfig
    table: pd.DataFrame
    summary: pd.DataFrame
    convergence: np.ndarray
    deterministic: pd.DataFrame
    threshold: float
    computed: int = 0
    already_stored: int = 0
    wall_s: float = 0.0
    executor: str = ""
    workers: int = 0
    document: dict[str, Any] = field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        return int((self.table["status"] != "ok").sum())


def run_sweep(
    config: SweepConfig,
    directory: str | Path,
    executor: Executor | None = None,
    *,
    threshold: float = 0.5,
    confidence: float = 0.95,
    chunk: int | None = None,
    progress: bool = True,
) -> SweepOutcome:
    """Run (or resume) the sweep ``config`` into ``directory``.

    Parameters
    ----------
    config
        The sweep (model, grid, samples, duration, seeds, window).
    directory
        Results folder: ``config.json``, ``results/*.parquet``, ``summary.json``.
    executor
        Where the realizations run; default a local process pool on every core.
    threshold
        Severity threshold of ``p_exceed`` (the paper: 0.5).
    confidence
        Level of the Wilson intervals.
    chunk
        Realizations per task; default :func:`~drillid.sweep.plan.default_chunk`.
    progress
        Show a tqdm bar with the ETA.
    """
    if not math.isfinite(threshold):
        raise SweepError(f"--threshold must be a finite severity, got {threshold}")
    directory = Path(directory)
    store = ResultStore(directory)
    executor = executor if executor is not None else LocalExecutor()
    spec = config.simulation_spec()
    started = time.perf_counter()
    done_before = 0
    computed = 0
    try:
        existing = store.read_config()
        if existing is not None:
            store.check_config(existing, config)  # read only: refuse before touching anything
        elif directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
            store.open(config)  # raises the "not a sweep folder" error
        executor.start(spec)
        with store.open(config):
            done = store.done()
            wanted = list(config.items())
            pending = [item for item in wanted if item not in done]
            done_before = len(wanted) - len(pending)
            workers = max(int(getattr(executor, "workers", 1)), 1)
            size = chunk if chunk is not None else default_chunk(len(pending), workers)
            tasks = make_tasks(config, pending, size)
            logger.info("sweep %s: %d realizations stored, %d to run in %d tasks on %s",
                        config.config_hash(), done_before, len(pending), len(tasks),
                        executor.name)
            bar = tqdm(total=len(wanted), initial=done_before, unit="run", desc="sweep",
                       disable=not progress, smoothing=0.1)
            try:
                for _, rows in executor.map_unordered(spec, tasks):
                    store.append(rows)
                    computed += len(rows)
                    bar.update(len(rows))
            except KeyboardInterrupt:
                logger.warning("sweep interrupted after %d new realizations; the same command "
                               "resumes it", computed)
                raise
            finally:
                bar.close()
            deterministic = _deterministic(config, directory, spec)
    finally:
        executor.close()
    wall = time.perf_counter() - started
    outcome = summarize_sweep(directory, config, threshold=threshold, confidence=confidence,
                              deterministic=deterministic)
    outcome.computed, outcome.already_stored, outcome.wall_s = computed, done_before, wall
    outcome.executor, outcome.workers = executor.name, int(getattr(executor, "workers", 0))
    outcome.document.update(computed=computed, already_stored=done_before, wall_s=wall,
                            executor=executor.name, workers=outcome.workers)
    build_info = getattr(executor, "build_info", None)
    if build_info is not None:
        # How each cluster worker got its kernels (compiled or loaded from its cache): the
        # check of a multi-machine setup, kept beside the results it produced.
        outcome.document["workers_build"] = build_info
    write_json(directory / SUMMARY_FILE, outcome.document)
    return outcome


def _deterministic(config: SweepConfig, directory: Path, spec) -> pd.DataFrame:
    """Deterministic severity at every speed (eta = 0), cached in ``DIR/deterministic.json``."""
    path = directory / DETERMINISTIC_FILE
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored.get("config_hash") == config.config_hash():
            return pd.DataFrame(stored["rows"])
    simulator = spec.build()
    rows = []
    for omega in config.omegas:
        outcome = simulator.realization(omega, config.duration, None)
        rows.append({"omega": omega, "gamma": outcome.gamma, "status": outcome.status,
                     "reason": outcome.reason, "n_stick": outcome.n_stick,
                     "stick_mean_s": outcome.stick_mean_s, "slip_mean_s": outcome.slip_mean_s})
    write_json(path, {"config_hash": config.config_hash(), "rows": rows})
    return pd.DataFrame(rows)


def summarize_sweep(directory: str | Path, config: SweepConfig, *, threshold: float = 0.5,
                    confidence: float = 0.95, deterministic: pd.DataFrame | None = None
                    ) -> SweepOutcome:
    """Statistics of the rows stored in ``directory`` for ``config`` (no simulation)."""
    directory = Path(directory)
    store = ResultStore(directory)
    existing = store.read_config()
    if existing is None:
        raise SweepError(f"{directory} holds no sweep (no config.json); run `drillid sweep`")
    store.check_config(existing, config)
    table = store.table()
    table = table[table["sample"] < config.samples].reset_index(drop=True)
    duplicated = table.duplicated(["omega_index", "sample"])
    if duplicated.any():
        raise SweepError(f"{int(duplicated.sum())} realization(s) are stored twice in "
                         f"{store.results}; the folder was edited by hand")
    summary = stats.summarize(table, config.omegas, threshold, confidence)
    if deterministic is None:
        path = directory / DETERMINISTIC_FILE
        deterministic = (pd.DataFrame(json.loads(path.read_text())["rows"]) if path.is_file()
                         else pd.DataFrame({"omega": config.omegas,
                                            "gamma": [math.nan] * len(config.omegas)}))
    summary["gamma_deterministic"] = deterministic["gamma"].to_numpy(dtype=float)
    matrix = stats.gamma_matrix(table, len(config.omegas))
    convergence = (stats.convergence_function(matrix, config.omegas)
                   if len(config.omegas) >= 2 and matrix.size else np.empty(0))
    speed, speed_note = stats.crossing_speed(config.omegas, summary["p_exceed"],
                                             REFERENCE_PROBABILITY)
    det_speed, det_note = stats.crossing_speed(config.omegas, summary["gamma_deterministic"],
                                               threshold)
    failures = table[table["status"] != "ok"]
    document = {
        "config_hash": config.config_hash(),
        "threshold": threshold,
        "confidence": confidence,
        "samples": config.samples,
        "duration_s": config.duration,
        "steady_from_s": config.window_start,
        "root_seed": config.root_seed,
        "stored_rows": int(len(table)),
        "complete": bool(len(table) == config.samples * len(config.omegas)),
        "per_omega": summary.to_dict(orient="records"),
        "speed_p_exceed": {"level": REFERENCE_PROBABILITY, "speed": speed, "note": speed_note},
        "deterministic_threshold": {"level": threshold, "speed": det_speed, "note": det_note},
        "convergence": {"ns": list(range(1, convergence.size + 1)),
                        "cv": convergence.tolist()},
        "n_failed": int(len(failures)),
        "failures": failures[["omega", "sample", "status", "reason"]].head(50)
        .to_dict(orient="records"),
    }
    return SweepOutcome(directory=directory, config=config, table=table, summary=summary,
                        convergence=convergence, deterministic=deterministic,
                        threshold=threshold, document=document)
