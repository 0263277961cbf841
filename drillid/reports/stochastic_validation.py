"""Section of ``docs/validation.md`` on the stochastic stability analysis (paper, Sec. 4.2).

:func:`stochastic_section` runs a Monte Carlo sweep and returns Markdown comparing ours with the
paper: P(gamma > 0.5) at 20.5 rad/s (paper: about 5 %), the speed where that probability is
5 %, the deterministic threshold (paper: 16 rad/s) and std(eta) of the printed PSD against the
"plus or minus 20 %" of the text. Every number is computed in the call.
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from drillid.model.params_io import ModelParameters
from drillid.model.psd import PaperPSD
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.sweep.executors import LocalExecutor, available_cores
from drillid.sweep.plan import SweepConfig, omega_grid
from drillid.sweep.run import run_sweep
from drillid.sweep.stats import crossing_speed, wilson_interval

logger = logging.getLogger(__name__)

PAPER_OMEGA_5PCT = 20.5
PAPER_P_AT_20_5 = 0.05
PAPER_DETERMINISTIC_THRESHOLD = 16.0
PAPER_SAMPLES = 500
THRESHOLD = 0.5
#: "+/- 20 %" read as a two-standard-deviation band of a Gaussian eta.
TEXT_ETA_STD = 0.10


def _first_up_crossing(omegas: np.ndarray, values: np.ndarray, level: float) -> float | None:
    """Lowest speed where ``values`` rises through ``level`` (linear interpolation)."""
    above = np.flatnonzero(values > level)
    if above.size == 0 or above[0] == 0:
        return None
    k = int(above[0])
    w0, w1, v0, v1 = omegas[k - 1], omegas[k], values[k - 1], values[k]
    return float(w0 + (level - v0) / (v1 - v0) * (w1 - w0))


def _fmt(value: float | None, digits: int = 2, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}f}{unit}"


def stochastic_section(quick: bool = False, figures: Path | None = None) -> str:
    """Markdown section "Stochastic stability (issue 3)" for ``docs/validation.md``.

    ``quick=True``: 8 speeds x 20 samples x 1000 s and a 10-sample noise check (about a
    minute on 2 cores), clearly labelled. ``quick=False``: the paper's grid 6:27:1 plus
    20.5 rad/s, 200 samples x 2000 s, and a 100-sample noise check (about 5 minutes on 2
    idle cores).
    """
    model = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    if quick:
        omegas = [6.0, 9.0, 12.0, 15.0, 18.0, PAPER_OMEGA_5PCT, 24.0, 27.0]
        samples, duration, noise_samples = 20, 1000.0, 10
    else:
        omegas = sorted(set(omega_grid(6, 27, 1)) | {PAPER_OMEGA_5PCT})
        samples, duration, noise_samples = 200, 2000.0, 100
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="drillid-validate-") as folder:
        config = SweepConfig.from_parameters(model, string, omegas, samples, duration=duration)
        outcome = run_sweep(config, Path(folder) / "sweep", LocalExecutor(), progress=False,
                            threshold=THRESHOLD)
        # The text's +/-20 %: the same model with eta scaled to std 10 %, at 20.5 rad/s only.
        assert model.psd is not None
        scale = TEXT_ETA_STD / model.psd.std()
        loud = SweepConfig.from_parameters(model, string, [PAPER_OMEGA_5PCT], noise_samples,
                                           duration=duration)
        loud.psd = PaperPSD(**{**model.psd.values, "scale": scale})
        loud_outcome = run_sweep(loud, Path(folder) / "loud", LocalExecutor(), progress=False,
                                 threshold=THRESHOLD)
    wall = time.perf_counter() - started

    summary = outcome.summary
    grid = summary["omega"].to_numpy(dtype=float)
    at = summary[np.isclose(grid, PAPER_OMEGA_5PCT)].iloc[0]
    speed_5, note_5 = crossing_speed(grid, summary["p_exceed"].to_numpy(), 0.05)
    deterministic = summary["gamma_deterministic"].to_numpy(dtype=float)
    det_speed, det_note = crossing_speed(grid, deterministic, THRESHOLD)
    det_rise = _first_up_crossing(grid, deterministic, THRESHOLD)
    loud_row = loud_outcome.summary.iloc[0]
    # What the paper's 5 % with 500 samples allows: its Wilson interval.
    paper_low, paper_high = wilson_interval(round(PAPER_P_AT_20_5 * PAPER_SAMPLES), PAPER_SAMPLES)
    rise = summary["gamma_mean"].to_numpy(dtype=float) - deterministic
    raised = int(np.count_nonzero(rise > 0))
    monotone = "rises" if deterministic[-1] > deterministic[0] else "falls"
    label = (f"**Quick run** ({samples} samples x {duration:g} s on {len(omegas)} speeds; "
             "indicative only, `drillid validate` without `--quick` runs the full check)"
             if quick else
             f"{samples} samples x {duration:g} s per speed on {len(omegas)} speeds "
             f"(the paper: {PAPER_SAMPLES})")

    rows = [
        "| quantity | paper | ours | note |",
        "|---|---|---|---|",
        f"| P(gamma > 0.5) at 20.5 rad/s | about 5 % (500 samples: Wilson 95 % "
        f"{100 * paper_low:.1f}-{100 * paper_high:.1f} %) | {100 * at['p_exceed']:.1f} % "
        f"(95 % CI {100 * at['p_exceed_low']:.1f}-{100 * at['p_exceed_high']:.1f} %, "
        f"n = {int(at['n'])}) | mean gamma {at['gamma_mean']:.3f}, 5-95 % "
        f"{at['gamma_q05']:.3f}-{at['gamma_q95']:.3f} |",
        f"| speed where P(gamma > 0.5) = 5 % | about 20.5 rad/s | "
        f"{_fmt(speed_5, unit=' rad/s')} | {note_5} |",
        f"| deterministic threshold (gamma < 0.5 above it) | 16 rad/s | "
        f"{_fmt(det_speed, unit=' rad/s')} | {det_note}; our deterministic gamma {monotone} "
        f"with Omega: {deterministic[0]:.3f} at {grid[0]:g} rad/s, {deterministic[-1]:.3f} at "
        f"{grid[-1]:g} rad/s, crossing 0.5 upwards at {_fmt(det_rise, unit=' rad/s')} |",
        f"| std(eta) | text: 'plus or minus 20 %' | printed PSD: {100 * model.psd.std():.2f} % "
        f"(analytic integral of Eq. 15) | realizations: mean sample std "
        f"{100 * outcome.table['eta_std'].mean():.2f} % |",
        f"| P(gamma > 0.5) at 20.5 rad/s with std(eta) = {100 * TEXT_ETA_STD:.0f} % | — | "
        f"{100 * loud_row['p_exceed']:.1f} % (n = {int(loud_row['n'])}, "
        f"{int(loud_row['n_failed'])} failed) | mean gamma {loud_row['gamma_mean']:.3f}; PSD "
        f"scaled by {scale:.2f} |",
        f"| failed realizations | — | {outcome.n_failed} of {len(outcome.table)} | "
        "recorded with their reason in the results table |",
    ]
    p_lo = summary["p_exceed"].min()
    reasons = [
        "Reasons for the differences:",
        "",
        f"* With the printed law (Eq. 11-12, `calibration/paper.toml`) the deterministic "
        f"severity {monotone} with the top speed instead of falling as in the paper's Fig. 11 "
        f"(here {deterministic.min():.2f}-{deterministic.max():.2f} over the grid, above 0.5 "
        f"from {_fmt(det_rise, unit=' rad/s')} up), so there is no deterministic threshold at "
        "16 rad/s to reproduce. The printed parameters do not reproduce the paper's gamma "
        "curve; we keep them unchanged rather than tune them to the figure.",
        f"* Consequently P(gamma > 0.5) stays at or above {100 * p_lo:.0f} % over the grid: "
        "the speed where it drops to 5 % does not exist in 6-27 rad/s. The paper's 5 % at "
        "20.5 rad/s sits on a falling mean curve that our law does not produce.",
        f"* The fluctuation is small: the printed PSD gives std(eta) = "
        f"{100 * model.psd.std():.2f} %, {scale:.1f} times below the text's 'plus or minus "
        "20 %' read as two standard deviations. Even with std(eta) scaled to "
        f"{100 * TEXT_ETA_STD:.0f} % the probability at 20.5 rad/s is "
        f"{100 * loud_row['p_exceed']:.0f} %: the noise level does not explain the gap, the "
        "deterministic law does.",
        f"* The noise raises the mean severity above the deterministic one at {raised} of "
        f"{len(grid)} speeds (largest rise {rise.max():+.3f} at "
        f"{grid[int(np.argmax(rise))]:g} rad/s), in line with the paper's Fig. 13 where the "
        "deterministic curve runs near the lower edge of the band.",
        f"* Steady-state window: t >= {config.window_start:g} s of each {duration:g}-s run (the "
        "second half; the paper shows 1200-1300 s of 2000-s runs as steady state).",
    ]
    table = ["| Omega [rad/s] | n | mean gamma | q05 | q95 | P(gamma > 0.5) | deterministic |",
             "|---|---|---|---|---|---|---|"]
    for _, row in summary.iterrows():
        table.append(
            f"| {row['omega']:g} | {int(row['n'])} | {row['gamma_mean']:.3f} | "
            f"{row['gamma_q05']:.3f} | {row['gamma_q95']:.3f} | {100 * row['p_exceed']:.1f} % "
            f"| {row['gamma_deterministic']:.3f} |")
    lines = [
        "## Stochastic stability (issue 3)",
        "",
        f"{label}; root seed {config.root_seed}, computed in {wall:.0f} s on "
        f"{available_cores()} cores by `drillid.reports.stochastic_validation`.",
        "",
        *rows,
        "",
        *reasons,
        "",
        "Per speed:",
        "",
        *table,
        "",
    ]
    return "\n".join(lines)
