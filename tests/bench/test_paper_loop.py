"""The hand-written C reference of benchmark B1 against drillid's compiled integrator.

The reference (drillid/bench/paper_loop.c) shares no code with drillid's kernels or driver, so
agreement here checks both: the paper scheme must match it to the solver tolerance, and the
default scheme must reproduce its gamma and period within the benchmark's accuracy target.
"""

from __future__ import annotations

import numpy as np
import pytest

from drillid.bench import paper_loop
from drillid.bench.paper_loop import PaperReferenceResult, run_paper_reference
from drillid.errors import CompileError, ConfigError
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate.result import SimulationResult
from drillid.simulate.runner import Simulator
from drillid.simulate.schemes import DEFAULT_SCHEME

OMEGA = 12.6
DURATION = 300.0


@pytest.fixture(scope="module")
def string() -> StringDescription:
    return StringDescription.from_toml(resource_path(FIELD_STRING))


@pytest.fixture(scope="module")
def parameters() -> ModelParameters:
    return ModelParameters.read(resource_path(PAPER_PARAMETERS))


@pytest.fixture(scope="module")
def reference(string: StringDescription, parameters: ModelParameters) -> PaperReferenceResult:
    return run_paper_reference(string, parameters.values, OMEGA, DURATION)


@pytest.fixture(scope="module")
def drillid_paper(string: StringDescription, parameters: ModelParameters) -> SimulationResult:
    return Simulator(string, parameters.law, scheme="paper").run(
        OMEGA, DURATION, parameters.values
    )


@pytest.fixture(scope="module")
def drillid_default(string: StringDescription, parameters: ModelParameters) -> SimulationResult:
    return Simulator(string, parameters.law, scheme=DEFAULT_SCHEME).run(
        OMEGA, DURATION, parameters.values
    )


def relative(value: float, target: float) -> float:
    return abs(value / target - 1.0)


def test_reference_output_grid_and_statistics(reference: PaperReferenceResult) -> None:
    rows = int(DURATION / 0.02) + 1
    assert reference.time.shape == reference.speed.shape == (rows,)
    assert reference.time[-1] == pytest.approx(DURATION)
    assert reference.steps == int(np.ceil(DURATION / 0.512e-3 - 1e-9))
    assert np.all(np.isfinite(reference.speed))
    assert reference.wall_s > 0
    # Warm-started Newton needs a couple of evaluations per step; a count near the cap would
    # mean the safeguard is doing the work.
    assert 1.0 <= reference.evaluations_per_step < 4.0
    assert reference.max_evaluations_in_step < 40


def test_reference_matches_drillid_paper_scheme(
    reference: PaperReferenceResult, drillid_paper: SimulationResult
) -> None:
    ours, theirs = reference.metrics(), drillid_paper.metrics()
    assert relative(reference.gamma, theirs.gamma) <= 1e-3
    assert relative(reference.period_s, theirs.period_s) <= 1e-3
    assert ours.regime == theirs.regime
    # Same scheme, step and tolerance: the trajectories agree to far better than the metrics.
    np.testing.assert_allclose(reference.time, drillid_paper.time, atol=1e-9)
    assert np.max(np.abs(reference.speed - drillid_paper.bit_speed)) < 1e-5


def test_reference_matches_drillid_default_scheme(
    reference: PaperReferenceResult, drillid_default: SimulationResult
) -> None:
    theirs = drillid_default.metrics()
    assert relative(reference.gamma, theirs.gamma) <= 5e-3
    assert relative(reference.period_s, theirs.period_s) <= 5e-3


def test_reference_is_near_the_converged_values(reference: PaperReferenceResult) -> None:
    # Converged 2000-s values (gamma 1.00691, period 9.0585 s); 300 s is already on the cycle.
    assert relative(reference.gamma, 1.00691) <= 1e-3
    assert relative(reference.period_s, 9.0585) <= 1e-3


def test_reference_follows_a_sticking_bit(
    string: StringDescription, parameters: ModelParameters
) -> None:
    # Stronger velocity weakening makes the bit stick, so the torque solve meets the kink of
    # the law at w = 0 in every cycle.
    values = dict(parameters.values, b3=1.0, b5=1.5)
    ours = run_paper_reference(string, values, OMEGA, 60.0, dt=2e-3)
    theirs = Simulator(string, parameters.law, scheme="paper", dt=2e-3).run(OMEGA, 60.0, values)
    assert ours.metrics().sticks and theirs.metrics().sticks
    assert np.max(np.abs(ours.speed - theirs.bit_speed)) < 1e-5


def test_missing_compiler_is_a_compile_error(
    string: StringDescription, parameters: ModelParameters, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(paper_loop, "_loaded", {})
    with pytest.raises(CompileError, match="no C compiler"):
        run_paper_reference(string, parameters.values, OMEGA, 1.0)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"dt": 0.15, "output_dt": 0.2}, "unstable"),
        ({"dt": 0.05}, "output spacing"),
        ({"dt": -1.0}, "positive"),
    ],
)
def test_bad_steps_are_config_errors(
    string: StringDescription, parameters: ModelParameters, options: dict, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        run_paper_reference(string, parameters.values, OMEGA, 1.0, **options)
