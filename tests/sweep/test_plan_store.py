"""Sweep plan (grid, seeds, config hash) and the results store (append, resume, refusal)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drillid.errors import SweepError
from drillid.model.gaussian import realization_seed
from drillid.sweep.executors import run_task
from drillid.sweep.plan import make_tasks, omega_grid
from drillid.sweep.store import ResultStore


def test_omega_grid_includes_the_stop_without_round_off():
    grid = omega_grid(6, 27, 1)
    assert len(grid) == 22 and grid[0] == 6 and grid[-1] == 27
    fine = omega_grid(6, 7, 0.1)
    assert len(fine) == 11 and fine[3] == 6.3


@pytest.mark.parametrize(("start", "stop", "step", "match"), [
    (27, 6, 1, "reversed or empty"),
    (6, 27, 0, "step must be positive"),
    (0, 27, 1, "positive top speed"),
])
def test_omega_grid_refuses_bad_ranges(start, stop, step, match):
    with pytest.raises(SweepError, match=match):
        omega_grid(start, stop, step)


def test_config_refuses_zero_samples_and_empty_grid(small_config):
    with pytest.raises(SweepError, match="at least 1"):
        small_config(samples=0)
    with pytest.raises(SweepError, match="empty"):
        small_config(omegas=[])
    with pytest.raises(SweepError, match="increasing"):
        small_config(omegas=[9.0, 6.0])


def test_config_refuses_parameters_without_psd(paper_model, field_string):
    from drillid.sweep.plan import SweepConfig

    deterministic = paper_model.with_values({})
    deterministic.psd = None
    with pytest.raises(SweepError, match=r"\[psd\]"):
        SweepConfig.from_parameters(deterministic, field_string, [6.0], 2)


def test_config_hash_tracks_physics_not_sample_count(small_config, paper_model):
    base = small_config()
    assert small_config(samples=50).config_hash() == base.config_hash()
    assert small_config(duration=200.0).config_hash() != base.config_hash()
    assert small_config(root_seed=1).config_hash() != base.config_hash()
    changed = small_config()
    changed.values = {**changed.values, "b3": 0.4}
    assert changed.config_hash() != base.config_hash()


def test_tasks_cover_every_realization_once_whatever_the_chunk(small_config):
    config = small_config(samples=5)
    items = list(config.items())
    assert len(set(items)) == 15
    for chunk in (1, 4, 100):
        tasks = make_tasks(config, items, chunk)
        flat = [(i, j) for task in tasks for i, _, j in task.items]
        assert sorted(flat) == sorted(items)


def test_rows_do_not_depend_on_task_grouping(small_config):
    """A realization's row depends on its (omega_index, sample) alone."""
    config = small_config(samples=2)
    spec = config.simulation_spec()
    items = list(config.items())
    together = run_task(spec, make_tasks(config, items, 6)[0])[1]
    alone = [run_task(spec, t)[1][0] for t in make_tasks(config, items[::-1], 1)]
    key = {(r["omega_index"], r["sample"]): r for r in alone}
    for row in together:
        other = key[(row["omega_index"], row["sample"])]
        assert json.dumps(row, default=str) == json.dumps(other, default=str)
        root, i, j = (int(v) for v in row["seed"].split("/"))
        assert (root, i, j) == (config.root_seed, row["omega_index"], row["sample"])
    # The seed label reproduces the realization's eta stream.
    simulator = spec.build()
    first = together[0]
    eta = simulator.eta(spec.duration, realization_seed(*map(int, first["seed"].split("/"))))
    assert np.std(eta) == pytest.approx(first["eta_std"], rel=1e-2)


def _rows(config, pairs):
    spec = config.simulation_spec()
    return run_task(spec, make_tasks(config, pairs, len(pairs))[0])[1]


def test_store_appends_and_reports_what_is_done(tmp_path, small_config):
    config = small_config()
    with ResultStore(tmp_path / "out").open(config) as store:
        store.append(_rows(config, [(0, 0), (1, 0)]))
        store.append(_rows(config, [(2, 0)]))
        assert store.done() == {(0, 0), (1, 0), (2, 0)}
        table = store.table()
    assert list(table["omega_index"]) == [0, 1, 2]
    assert set(table["status"]) == {"ok"}


def test_store_refuses_a_different_configuration_with_the_reason(tmp_path, small_config):
    folder = tmp_path / "out"
    config = small_config()
    with ResultStore(folder).open(config) as store:
        store.append(_rows(config, [(0, 0)]))
    before = sorted(p.name for p in (folder / "results").iterdir())
    config_text = (folder / "config.json").read_text()
    with pytest.raises(SweepError, match="different configuration.*duration_s"):
        ResultStore(folder).open(small_config(duration=200.0))
    assert sorted(p.name for p in (folder / "results").iterdir()) == before
    assert (folder / "config.json").read_text() == config_text


def test_store_refuses_a_foreign_folder_and_a_second_writer(tmp_path, small_config):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not empty"):
        ResultStore(foreign).open(small_config())
    with ResultStore(tmp_path / "out").open(small_config()):
        with pytest.raises(SweepError, match="another sweep"):
            ResultStore(tmp_path / "out").open(small_config())


def test_store_ignores_and_removes_a_half_written_part(tmp_path, small_config):
    config = small_config()
    folder = tmp_path / "out"
    with ResultStore(folder).open(config) as store:
        store.append(_rows(config, [(0, 0)]))
    leftover = folder / "results" / ".part-dead.parquet.tmp"
    leftover.write_bytes(b"truncated")
    with ResultStore(folder).open(config) as store:
        assert not leftover.exists()
        assert store.done() == {(0, 0)}
