"""Figures of the stochastic analysis are written; the validation section computes its numbers."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.model.gaussian import realization_seed
from drillid.plots import stochastic as plots
from drillid.simulate.stochastic import StickSlipStatistics
from drillid.sweep.executors import SerialExecutor
from drillid.sweep.run import run_sweep


def test_figures_are_written(tmp_path, small_config):
    outcome = run_sweep(small_config(), tmp_path / "sweep", SerialExecutor(), progress=False)
    simulator = outcome.config.simulation_spec().build()
    stochastic = simulator.run(9.0, 150.0, realization_seed(0, 0, 0))
    deterministic = simulator.run(9.0, 150.0, None)
    empty = StickSlipStatistics(omega=9.0, stick_durations_s=np.empty(0),
                                slip_durations_s=np.empty(0), n_cycles=0, n_realizations=3,
                                n_failed=0, duration_s=150.0, window_s=75.0)
    paths = [
        plots.plot_eta_realizations(stochastic.time, np.vstack([stochastic.eta] * 2),
                                    tmp_path / "f7.png"),
        plots.plot_torque_speed(stochastic, tmp_path / "f8.png"),
        plots.plot_steady_state(deterministic, stochastic, tmp_path / "f9.png", (80.0, 120.0)),
        plots.plot_stick_slip_densities(empty, tmp_path / "f10.png"),
        plots.plot_convergence(outcome.convergence, tmp_path / "f12.png"),
        plots.plot_envelope(outcome.summary, tmp_path / "f13.png"),
    ]
    for path in paths:
        assert path.is_file() and path.stat().st_size > 5000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_quick_validation_section_reports_computed_numbers():
    from drillid.reports.stochastic_validation import stochastic_section

    text = stochastic_section(quick=True)
    assert text.startswith("## Stochastic stability (issue 3)")
    assert "**Quick run**" in text
    assert "P(gamma > 0.5) at 20.5 rad/s" in text and "| 20.5 |" in text
    assert "1.42 %" in text  # std(eta) of the printed PSD, analytic: sqrt(2.0e-4)
