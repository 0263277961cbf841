"""Where the realizations run: in this process, a local process pool, or a Dask cluster.

Every executor runs :func:`run_task` on :class:`~drillid.sweep.plan.Task` batches (many
realizations per call, so the per-call overhead of a pool or a cluster is paid rarely) and
yields finished batches as they complete, in any order. A worker builds one
:class:`~drillid.simulate.stochastic.StochasticSimulator` (one compiled kernel, loaded from
the on-disk cache) the first time it sees a configuration and reuses it for every later task.
Since each realization's seed is fixed by its (Omega, sample) position, the rows do not depend
on the executor, the number of workers or the task size, bit for bit.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from drillid.errors import SweepError
from drillid.model.gaussian import realization_seed
from drillid.simulate.stochastic import StochasticSimulator
from drillid.sweep.plan import SimulationSpec, Task, seed_label

logger = logging.getLogger(__name__)

__all__ = [
    "DaskExecutor",
    "Executor",
    "LocalExecutor",
    "SerialExecutor",
    "available_cores",
    "run_task",
]

# One simulator per (thread, configuration): Dask runs several tasks at once in threads of one
# process, and a Simulator's lazily built kernels are not meant to be shared between threads.
_SIMULATORS = threading.local()


def available_cores() -> int:
    """Cores this process may use (the affinity mask when there is one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def worker_simulator(spec: SimulationSpec) -> StochasticSimulator:
    """The calling thread's simulator for ``spec`` (built once, then reused)."""
    cache = getattr(_SIMULATORS, "cache", None)
    if cache is None:
        cache = _SIMULATORS.cache = {}
    if spec.key not in cache:
        cache[spec.key] = spec.build()
    return cache[spec.key]


def run_task(spec: SimulationSpec, task: Task) -> tuple[int, list[dict[str, Any]]]:
    """Run every realization of ``task``; returns ``(task_id, rows)`` (one row per item)."""
    simulator = worker_simulator(spec)
    rows = []
    for omega_index, omega, sample in task.items:
        seed = realization_seed(spec.root_seed, omega_index, sample)
        outcome = simulator.realization(omega, spec.duration, seed)
        row = outcome.to_dict()
        row.update(omega_index=omega_index, omega=float(omega), sample=sample,
                   seed=seed_label(spec.root_seed, omega_index, sample))
        rows.append(row)
    return task.task_id, rows


def _initialize_worker(spec: SimulationSpec) -> None:
    """Pool initializer: build the simulator (and load its compiled kernels) up front."""
    worker_simulator(spec).simulator.compiled  # noqa: B018 - loads the shared library


class Executor(Protocol):
    """What :func:`drillid.sweep.run.run_sweep` needs from an executor."""

    workers: int
    name: str

    def start(self, spec: SimulationSpec) -> None: ...

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """Run every task in this process, one after the other (debugging, small reports)."""

    name = "serial"
    workers = 1

    def start(self, spec: SimulationSpec) -> None:
        worker_simulator(spec)

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        for task in tasks:
            yield run_task(spec, task)

    def close(self) -> None:
        return None


class LocalExecutor:
    """A local process pool (:class:`concurrent.futures.ProcessPoolExecutor`).

    Parameters
    ----------
    workers
        Worker processes; default every available core.
    start_method
        ``"spawn"`` (default: fresh interpreters, safe with the threads of tqdm and of the
        compiled-kernel loader) or ``"forkserver"``/``"fork"``.
    """

    name = "local"

    def __init__(self, workers: int | None = None, start_method: str = "spawn") -> None:
        workers = available_cores() if workers is None else workers
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise SweepError(f"--workers must be a positive integer, got {workers!r}")
        self.workers = int(workers)
        self.start_method = start_method
        self._pool: ProcessPoolExecutor | None = None

    def start(self, spec: SimulationSpec) -> None:
        context = multiprocessing.get_context(self.start_method)
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                         initializer=_initialize_worker, initargs=(spec,))

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        if self._pool is None:
            self.start(spec)
        assert self._pool is not None
        # Keep a bounded number of tasks in flight, so an interrupted sweep loses little and
        # the queue does not hold the whole plan.
        queue = list(tasks)[::-1]
        running: set[Future] = set()
        limit = 2 * self.workers
        while queue or running:
            while queue and len(running) < limit:
                running.add(self._pool.submit(run_task, spec, queue.pop()))
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                try:
                    result = future.result()
                except BrokenProcessPool as error:
                    raise SweepError(
                        f"a worker process of the local pool died ({error}); results stored so "
                        "far are kept: rerun the same command to resume"
                    ) from None
                yield result

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """Send tasks to a Dask distributed scheduler (``dask.distributed.Client(address)``).

    Parameters
    ----------
    address
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    timeout
        Seconds to wait for the connection before giving up with a :class:`SweepError`.
    """

    name = "dask"

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        if not isinstance(address, str) or not address.strip():
            raise SweepError("--scheduler needs an address such as tcp://host:8786")
        self.address = address.strip()
        self.timeout = float(timeout)
        self.client: Any = None
        self.workers = 0

    def connect(self) -> DaskExecutor:
        """Connect now (a sweep connects before it writes anything)."""
        try:
            from dask.distributed import Client
        except ImportError as error:  # pragma: no cover - dask is a dependency
            raise SweepError(f"--scheduler needs dask.distributed ({error}); "
                             "pip install 'dask[distributed]'") from None
        try:
            self.client = Client(self.address, timeout=f"{self.timeout}s")
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(
                f"cannot reach the Dask scheduler at {self.address} within {self.timeout:g} s "
                f"({type(error).__name__}: {error}); check the address and that "
                "`dask scheduler` is running, or drop --scheduler to use the local pool"
            ) from None
        threads = self.client.nthreads()
        self.workers = max(sum(threads.values()), 1)
        logger.info("connected to %s: %d worker threads", self.address, self.workers)
        return self

    def start(self, spec: SimulationSpec) -> None:
        if self.client is None:
            self.connect()

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        from dask.distributed import as_completed

        if self.client is None:
            self.connect()
        # Ship the configuration once; tasks refer to it.
        [spec_future] = self.client.scatter([spec], broadcast=True, hash=False)
        futures = [self.client.submit(run_task, spec_future, task, pure=False) for task in tasks]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            for future in futures:
                future.cancel()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The local pool, or Dask when ``scheduler`` is given (connected before returning)."""
    if scheduler:
        return DaskExecutor(scheduler).connect()
    return LocalExecutor(workers)

