"""Ctrl-C stops a sweep cleanly: the workers ignore it, the pool stops at once, what is stored
is kept and the same command resumes (issue 27)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from drillid.sweep.executors import LocalExecutor
from drillid.sweep.plan import Task, make_tasks
from drillid.sweep.store import ResultStore
from tests.sweep.interrupt import REPOSITORY, run_sweep_command, sweep_command


def _short_then_long(config, long_items: int) -> list[Task]:
    """A task of one realization, then one of ``long_items`` (several seconds of work)."""
    items = list(config.items())
    first, rest = make_tasks(config, items[:1], 1), make_tasks(config, items[1:], long_items)
    return [first[0], Task(1, rest[0].items)]


def _ignores_sigint(pid: int) -> bool:
    """Whether the process ``pid`` ignores SIGINT (its SigIgn mask in /proc)."""
    status = Path(f"/proc/{pid}/status")
    if not status.is_file():
        pytest.skip("needs /proc (Linux)")
    mask = next(line for line in status.read_text().splitlines() if line.startswith("SigIgn:"))
    return bool(int(mask.split()[1], 16) >> (signal.SIGINT - 1) & 1)


@pytest.fixture
def ctrl_c_as_in_a_terminal():
    """Ctrl-C raises KeyboardInterrupt in this process, as in a terminal (a test runner started
    in the background ignores it, and its children would inherit that)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_a_worker_carries_on_through_ctrl_c(small_config, ctrl_c_as_in_a_terminal) -> None:
    """The terminal sends Ctrl-C to the workers too: they ignore it, the main process decides."""
    config = small_config(omegas=[10.0], samples=31, duration=2000.0, dt=None)
    executor = LocalExecutor(1)
    spec = config.simulation_spec()
    executor.start(spec)
    try:
        results = executor.map_unordered(spec, _short_then_long(config, 30))
        first_id, _ = next(results)
        assert first_id == 0
        workers = multiprocessing.active_children()
        assert workers, "the pool has a worker process"
        for worker in workers:
            assert _ignores_sigint(worker.pid), "a worker must ignore Ctrl-C"
            os.kill(worker.pid, signal.SIGINT)
        task_id, rows = next(results)  # before the fix: KeyboardInterrupt from the worker
        assert task_id == 1 and len(rows) == 30
        assert all(row["status"] == "ok" for row in rows)
    finally:
        executor.close()


def test_closing_with_work_in_flight_stops_the_workers_at_once(small_config) -> None:
    """An interrupted sweep does not wait for the tasks its workers are running."""
    config = small_config(omegas=[10.0], samples=301, duration=2000.0, dt=None)
    executor = LocalExecutor(1)
    spec = config.simulation_spec()
    executor.start(spec)
    results = executor.map_unordered(spec, _short_then_long(config, 300))  # about 20 s
    next(results)
    started = time.perf_counter()
    executor.close()
    assert time.perf_counter() - started < 5.0, "close waited for the task in flight"
    assert multiprocessing.active_children() == [], "no worker process is left"
    results.close()


def _interrupt_twice(out: Path, options: list[str]) -> subprocess.CompletedProcess:
    """Start the sweep as a terminal would (its own process group, Ctrl-C at its default),
    press Ctrl-C twice once a result is stored; the finished process."""
    process = subprocess.Popen(
        sweep_command(out, *options), cwd=REPOSITORY,
        env={**os.environ, "PYTHONPATH": str(REPOSITORY)}, start_new_session=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # The test runner may itself ignore SIGINT (a background job); a terminal does not.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    store = ResultStore(out)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and process.poll() is None and not store.parts():
        time.sleep(0.02)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(0.3)
    try:
        os.killpg(process.pid, signal.SIGINT)  # impatient: a second Ctrl-C
    except ProcessLookupError:
        pass
    try:
        stdout, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail("the interrupted sweep did not stop within 60 s")
    # No worker (nor resource tracker) of the sweep is left, once init has reaped them.
    for _ in range(100):
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.killpg(process.pid, signal.SIGKILL)
        pytest.fail("processes of the interrupted sweep were still running 10 s after it")
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_cleanly_and_the_same_command_resumes(tmp_path: Path) -> None:
    options = ["--omega", "10:10:1", "--samples", "400", "--duration", "1000", "--chunk", "10",
               "--workers", "2", "--no-progress"]
    out = tmp_path / "sweep"
    stopped = _interrupt_twice(out, options)
    # 130 from the first Ctrl-C; killed by the second one if it came during the exit.
    assert stopped.returncode in (130, -signal.SIGINT), stopped.stderr
    assert "run the same command again to resume" in stopped.stderr
    assert "Traceback" not in stopped.stderr and "leaked" not in stopped.stderr, stopped.stderr
    stored = len(ResultStore(out).table())
    assert 0 < stored < 400
    computed, already = run_sweep_command(out, options)
    assert (computed, already) == (400 - stored, stored)
