"""Where the realizations run: in this process, a local process pool, or a Dask cluster.

Every executor runs :func:`run_task` on :class:`~drillid.sweep.plan.Task` batches (many
realizations per call, so the per-call overhead of a pool or a cluster is paid rarely) and
yields finished batches as they complete, in any order. A worker builds one
:class:`~drillid.simulate.stochastic.StochasticSimulator` (one compiled kernel, loaded from
the on-disk cache) the first time it sees a configuration and reuses it for every later task.
Since each realization's seed is fixed by its (Omega, sample) position, the rows do not depend
on the executor, the number of workers or the task size, bit for bit.

On a Dask cluster the executor first warms every connected worker (:func:`warm_worker`, run
through ``Client.run``): the worker compiles the kernels, or loads them from its machine's cache,
before any task arrives, and reports how (:attr:`DaskExecutor.build_info`). The compiler holds a
lock per library, so the workers of one machine compile it once between them.

A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``. Any such variable turns
off glibc's dynamic mmap threshold, so every array of a realization over 128 kB was mapped and
unmapped again: some 360 000 page faults per 80 realizations, a third more CPU time per
realization than in the local pool (Dask / local throughput per worker 0.59 in benchmark B2).
A worker whose environment fixed the thresholds therefore sets them to the values glibc's own
adjustment reaches (:func:`tune_allocator`); nothing computed changes, only where the memory
comes from.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Protocol

from drillid.errors import DrillidError, SweepError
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
    "tune_allocator",
    "warm_worker",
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


#: Environment variables that fix glibc's malloc thresholds (and so turn off its dynamic mmap
#: threshold); Dask's nanny sets the first for its workers.
MALLOC_ENVIRONMENT = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                      "MALLOC_MMAP_MAX_")
#: glibc's ceiling of its dynamic mmap threshold on 64-bit systems (DEFAULT_MMAP_THRESHOLD_MAX)
#: and the trim threshold it pairs with it (twice that) [bytes].
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters of <malloc.h>
_ALLOCATOR: dict[str, bool] = {}


def tune_allocator() -> bool:
    """Give a worker whose environment fixed glibc's malloc thresholds the dynamic values back.

    Under ``MALLOC_TRIM_THRESHOLD_`` (set by Dask's nanny) glibc maps every allocation over
    128 kB with ``mmap`` and unmaps it on free, so the arrays a realization allocates cost a page
    fault per page each time. This sets the mmap threshold to 32 MB and the trim threshold to
    64 MB, where glibc's dynamic adjustment ends without the variable (the local pool's
    workers). Done once per process; a no-op without such a variable or without glibc.

    Returns
    -------
    bool
        True when the thresholds were set (now or by an earlier call in this process).
    """
    if "done" in _ALLOCATOR:
        return _ALLOCATOR["done"]
    tuned = False
    if any(name in os.environ for name in MALLOC_ENVIRONMENT):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            mallopt = libc.mallopt
        except (OSError, AttributeError):  # not glibc (macOS, musl without mallopt)
            mallopt = None
        if mallopt is not None:
            tuned = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
                mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
            logger.debug("malloc thresholds %s: mmap %d, trim %d bytes",
                         "set" if tuned else "not set", MMAP_THRESHOLD_BYTES,
                         TRIM_THRESHOLD_BYTES)
    _ALLOCATOR["done"] = tuned
    return tuned


def worker_simulator(spec: SimulationSpec) -> StochasticSimulator:
    """The calling thread's simulator for ``spec`` (built once, then reused)."""
    cache = getattr(_SIMULATORS, "cache", None)
    if cache is None:
        tune_allocator()  # first use in this thread: a Dask worker that joined after the warm-up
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
        outcome = spec.realize(simulator, omega, sample, seed)
        row = outcome.to_dict()
        row.update(omega_index=omega_index, omega=float(omega), sample=sample,
                   seed=seed_label(spec.root_seed, omega_index, sample))
        rows.append(row)
    return task.task_id, rows


def warm_worker(spec: SimulationSpec) -> dict[str, Any]:
    """Build the calling process's simulator for ``spec`` and load its compiled kernels.

    Returns
    -------
    dict
        ``host``, ``pid``, ``compiled`` (True when this process ran the C compiler, False when
        it loaded the library from its machine's cache), ``seconds`` (wall time of this call),
        ``library`` (file name, the same on every machine for one kernel structure) and
        ``cache_dir`` (the folder holding it, :func:`drillid.toolchain.kernel_cache_dir`) and
        ``allocator_tuned`` (:func:`tune_allocator`).
    """
    started = time.perf_counter()
    tuned = tune_allocator()
    compiled = worker_simulator(spec).simulator.compiled
    _settle_heap()
    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "compiled": not compiled.cached,
        "seconds": time.perf_counter() - started,
        "library": compiled.path.name,
        "cache_dir": str(compiled.path.parent),
        "allocator_tuned": tuned,
    }


def _settle_heap() -> None:
    """Exempt the objects built so far (modules, the simulator) from garbage collection.

    A worker allocates a few containers per realization, and each collection of the oldest
    generation walked the 110 000 objects of its imports (CasADi, pandas, the kernels): 5 % of
    a realization. They live as long as the process, so :func:`gc.freeze` moves them out of the
    collector's sight; later objects are collected as before.
    """
    gc.collect()
    gc.freeze()


@contextmanager
def _interrupts_ignored() -> Iterator[None]:
    """Ignore Ctrl-C (SIGINT) while worker processes are started, so that they inherit it.

    The terminal sends Ctrl-C to every process of the foreground group, the pool's workers
    included: a worker interrupted in its imports printed a traceback, one interrupted between
    tasks broke the pool, and the shutdown then hung on the next Ctrl-C (and left the pool's
    semaphores leaked). The main process alone handles the interrupt; it stops the workers in
    :meth:`LocalExecutor.close`. Outside the main thread signals cannot be set: a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _initialize_worker(spec: SimulationSpec) -> None:
    """Pool initializer: ignore Ctrl-C (the main process handles it), build the simulator (and
    load its compiled kernels) up front."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    worker_simulator(spec).simulator.compiled  # noqa: B018 - loads the shared library
    _settle_heap()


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
        self._running: set[Future] = set()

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
        running = self._running
        limit = 2 * self.workers
        while queue or running:
            while queue and len(running) < limit:
                # Workers are spawned by submit: they inherit Ctrl-C ignored.
                with _interrupts_ignored():
                    running.add(self._pool.submit(run_task, spec, queue.pop()))
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            running -= finished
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
        """Shut the pool down; work still in flight (an interrupt, an error) is abandoned at
        once: its workers are stopped rather than waited for."""
        if self._pool is not None:
            if any(not future.done() for future in self._running):
                self._stop_workers()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._running = set()

    def _stop_workers(self) -> None:
        """Terminate the pool's worker processes (their results would not be read)."""
        assert self._pool is not None
        terminate = getattr(self._pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
            return
        # Before 3.14 the pool keeps its processes in a private mapping.
        for process in list(getattr(self._pool, "_processes", {}).values()):
            if process.is_alive():
                process.terminate()


class DaskExecutor:
    """Send tasks to a Dask distributed scheduler (``dask.distributed.Client(address)``).

    The client (this process) writes the results: each finished task comes back here and is
    stored at once, so only the machine running ``drillid sweep`` needs the results folder. A
    worker lost mid-sweep is replaced by Dask and its tasks are run again elsewhere; a task that
    kills workers repeatedly, or a lost scheduler, stops the sweep with a :class:`SweepError`
    saying that the same command resumes it.

    Parameters
    ----------
    address
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    timeout
        Seconds to wait for the connection before giving up with a :class:`SweepError`.

    Attributes
    ----------
    build_info
        One entry per worker warmed by :meth:`warm` (see :func:`warm_worker`, plus ``worker``,
        its address); ``None`` before the first warm-up.
    """

    name = "dask"

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        if not isinstance(address, str) or not address.strip():
            raise SweepError("--scheduler needs an address such as tcp://host:8786")
        self.address = address.strip()
        self.timeout = float(timeout)
        self.client: Any = None
        self.workers = 0
        self.build_info: list[dict[str, Any]] | None = None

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
        self._count_workers()
        logger.info("connected to %s: %d worker threads", self.address, self.workers)
        return self

    def _count_workers(self) -> None:
        threads = self.client.nthreads()
        if not threads:
            logger.warning("no Dask worker is connected to %s yet; tasks wait until one joins "
                           "(start `dask worker %s --nthreads 1` on the compute machines)",
                           self.address, self.address)
        self.workers = max(sum(threads.values()), 1)

    def start(self, spec: SimulationSpec) -> None:
        if self.client is None:
            self.connect()
        self.warm(spec)

    def warm(self, spec: SimulationSpec) -> list[dict[str, Any]]:
        """Compile or load the kernels of ``spec`` on every connected worker, before any task.

        Returns (and keeps in :attr:`build_info`) one entry per worker. Workers that join later
        build theirs with their first task.

        Raises
        ------
        SweepError
            When a worker cannot build the kernels (no C compiler there, a different drillid):
            every task sent to it would fail the same way, so nothing is started.
        """
        if self.client is None:
            self.connect()
        # Client.run reaches each worker process once, whatever its number of threads; the
        # library it loads is shared by the process's threads (each builds its own light
        # simulator around it on its first task).
        replies = self.client.run(warm_worker, spec, on_error="return")
        info, problems = [], []
        for address, reply in sorted(replies.items()):
            if isinstance(reply, DrillidError):
                problems.append(f"{address}: {reply}")
            elif isinstance(reply, BaseException):
                # Typically a worker leaving during the warm-up; Dask reschedules around it.
                logger.warning("warm-up of worker %s failed (%s: %s); it builds its kernels "
                               "with its first task instead", address, type(reply).__name__,
                               reply)
            else:
                info.append({"worker": address, **reply})
        if problems:
            raise SweepError("the kernels could not be built on every Dask worker (each needs "
                             "the same drillid version and a C compiler, or a populated "
                             "DRILLID_CACHE_DIR): " + "; ".join(problems))
        self._count_workers()
        self.build_info = info
        hosts = {entry["host"] for entry in info}
        compiled_on = sorted({entry["host"] for entry in info if entry["compiled"]})
        logger.info("kernels %s ready on %d workers on %d machines: compiled by %d (on %s), "
                    "loaded from the cache by %d", info[0]["library"] if info else "-",
                    len(info), len(hosts), sum(entry["compiled"] for entry in info),
                    ", ".join(compiled_on) or "none",
                    sum(not entry["compiled"] for entry in info))
        return info

    def map_unordered(self, spec: SimulationSpec, tasks: Sequence[Task]
                      ) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        from dask.distributed import KilledWorker, as_completed

        if self.client is None:
            self.connect()
        if self.build_info is None:
            self.warm(spec)
        # Ship the configuration once; tasks refer to it. Every task is submitted at once so
        # that workers joining later get work; each result is released as soon as it is read.
        [spec_future] = self.client.scatter([spec], broadcast=True, hash=False)
        futures = {self.client.submit(run_task, spec_future, task, pure=False): task
                   for task in tasks}
        try:
            for future in as_completed(list(futures)):
                task = futures.pop(future)
                try:
                    result = future.result()
                except KilledWorker as error:
                    raise SweepError(
                        f"task {task.task_id} was running on Dask workers that died each time "
                        f"({error}): a crash or out of memory; the results stored so far are "
                        "kept: fix the workers and rerun the same command to resume"
                    ) from None
                except (CancelledError, OSError) as error:
                    raise SweepError(
                        f"lost the Dask scheduler at {self.address} ({type(error).__name__}: "
                        f"{error}); the results stored so far are kept: rerun the same command "
                        "to resume"
                    ) from None
                yield result
        finally:
            for future in futures:
                future.cancel()
            spec_future.release()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The local pool, or Dask when ``scheduler`` is given (connected before returning)."""
    if scheduler:
        return DaskExecutor(scheduler).connect()
    return LocalExecutor(workers)

