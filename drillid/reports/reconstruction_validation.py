"""Section of ``docs/validation.md`` on the reconstructed parameter set (the field-cycles fit).

``calibration/paper_reconstructed.toml`` is the paper's law refitted by ``drillid calibrate
--level cycles`` to the field cycles the paper quotes (``calibration/paper_field_cycles.toml``,
each number cited by section). It is a separate, labelled file and never a default.
:func:`reconstruction_section` puts it beside the printed set on what the paper shows: the
response at 12.6 rad/s (Fig. 9), gamma against the top speed (Fig. 11), the stochastic
P(gamma > 0.5) against the top speed (section 4.2, 500 samples per speed) and the lowest safe
speed of ``robust-speed``. Every number is computed in the call.
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from drillid.data.cycles import CYCLE_STATISTICS, CycleTargets, trace_statistics
from drillid.design.robust_speed import RobustSpeed
from drillid.design.sampler import CommonRandomSampler
from drillid.errors import SimulationError
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import (
    FIELD_STRING,
    PAPER_FIELD_CYCLES,
    PAPER_PARAMETERS,
    PAPER_RECONSTRUCTED,
    resource_path,
)
from drillid.simulate.convergence import resolve_step
from drillid.simulate.runner import Simulator
from drillid.sweep.executors import LocalExecutor, available_cores
from drillid.sweep.plan import SweepConfig, omega_grid
from drillid.sweep.run import run_sweep
from drillid.sweep.stats import crossing_speed
from drillid.toolchain import kernel_cache_dir

logger = logging.getLogger(__name__)

__all__ = ["reconstruction_section"]

FIELD_OMEGA = 12.6
THRESHOLD = 0.5
#: The paper's stochastic answer: P(gamma > 0.5) about 5 % at 20.5 rad/s (section 4.2).
PAPER_OMEGA_5PCT = 20.5
#: The paper's deterministic threshold: gamma < 0.5 above 16 rad/s (Fig. 11).
PAPER_DETERMINISTIC_THRESHOLD = 16.0


def _cycles(parameters: ModelParameters, string: StringDescription, omega: float,
            duration: float, threshold: float) -> tuple[dict[str, float], Any]:
    simulator = Simulator(parameters.apply_to_string(string), parameters.law)
    result = simulator.run(omega, duration, parameters.values)
    keep = result.time >= 0.5 * duration
    stats = trace_statistics(result.time[keep], result.bit_speed[keep],
                             result.torque_on_bit[keep], omega, threshold)
    return stats, result


def _gamma(parameters: ModelParameters, string: StringDescription, omegas: list[float],
           duration: float) -> np.ndarray:
    simulator = Simulator(parameters.apply_to_string(string), parameters.law)
    gammas = []
    for w in omegas:
        try:
            gammas.append(simulator.run(w, duration, parameters.values).metrics().gamma)
        except SimulationError as error:  # NaN in the table, the reason in the log
            logger.warning("gamma at %g rad/s: %s", w, error)
            gammas.append(math.nan)
    return np.array(gammas)


def _plots(printed: Any, reconstructed: Any, omegas: list[float], gammas: dict[str, Any],
           summary: Any, figures: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(1, 3, figsize=(15, 4))
    for result, label in ((printed, "printed"), (reconstructed, "reconstructed")):
        inside = result.time >= result.time[-1] - 40.0
        axes[0].plot(result.time[inside] - result.time[inside][0], result.bit_speed[inside],
                     lw=0.9, label=label)
    axes[0].axhline(FIELD_OMEGA, color="k", ls="--", lw=0.7)
    axes[0].set(xlabel="time [s] (last 40 s)", ylabel="bit speed [rad/s]",
                title="response at 12.6 rad/s (paper Fig. 9)")
    axes[0].legend(fontsize=8)
    for label, values in gammas.items():
        axes[1].plot(omegas, values, "o-", ms=3, label=label)
    axes[1].axhline(THRESHOLD, color="tab:red", ls="--", lw=0.8)
    axes[1].axvline(PAPER_DETERMINISTIC_THRESHOLD, color="0.5", ls=":",
                    label="paper: < 0.5 above 16 rad/s")
    axes[1].set(xlabel="top speed [rad/s]", ylabel="gamma",
                title="deterministic severity (paper Fig. 11)")
    axes[1].legend(fontsize=8)
    if summary is None:
        axes[2].text(0.5, 0.5, "not computed:\nthe step check cannot run for this law",
                     ha="center", va="center", transform=axes[2].transAxes)
        figure.tight_layout()
        figure.savefig(figures / "validation_reconstructed.png", dpi=110)
        plt.close(figure)
        return
    grid = summary["omega"].to_numpy(float)
    axes[2].fill_between(grid, 100 * summary["p_exceed_low"], 100 * summary["p_exceed_high"],
                         alpha=0.3, label="95 % interval")
    axes[2].plot(grid, 100 * summary["p_exceed"], "o-", ms=3, label="reconstructed")
    axes[2].plot([PAPER_OMEGA_5PCT], [5.0], "k*", ms=10, label="paper: 5 % at 20.5 rad/s")
    axes[2].set(xlabel="top speed [rad/s]", ylabel="P(gamma > 0.5) [%]",
                title="stochastic stability (section 4.2)")
    axes[2].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(figures / "validation_reconstructed.png", dpi=110)
    plt.close(figure)


def _why(fitted: dict[str, float], durations_first: dict[str, float] | None,
         targets: CycleTargets) -> list[str]:
    """The reasons, with the numbers that show them."""
    lines = ["**Why not all of them.**", ""]
    if durations_first is None:
        lines.append("(The durations-first refit that shows the trade-off runs in the full "
                     "report only.)")
        return lines
    lines.append(
        "The same fit with gamma's uncertainty widened from "
        f"{targets.statistics['gamma'].spread:g} to 1 (so that only the durations and torques "
        "pull) reaches period "
        f"{durations_first['period_s']:.2f} s, stick {durations_first['stick_s']:.2f} s and slip "
        f"{durations_first['slip_s']:.2f} s (field 8.13, 2.82, 5.31), but gamma "
        f"{durations_first['gamma']:.2f} (field 0.99); the reconstruction, which holds gamma at "
        f"{fitted['gamma']:.2f}, sticks for {fitted['stick_s']:.2f} s. In the fits run here a "
        "long stick and a small speed swing do not come together. The likely mechanism: the "
        "stick lasts as long as the string needs to wind up from the torque at which the bit "
        "stops to the torque at which it breaks free, and the same twist, released, drives "
        "the bit to its peak speed, so a law that sticks longer also swings further. What "
        "could reconcile them (not tested here): dissipation during slip that this law "
        "family lacks (a velocity-dependent term at the bit, more damping of the first "
        "mode), or field cycles recorded at another top speed or on another string than the "
        "paper's Table 1.")
    return lines


def _durations_first(printed: ModelParameters, string: StringDescription,
                     targets: CycleTargets, free: list[str], starts: int) -> dict[str, float]:
    """The fit of the reconstruction again with gamma's uncertainty widened to 1 (so gamma no
    longer pulls): what the law family and the string give when the durations lead."""
    from dataclasses import replace

    from drillid.identify.cyclefit import CycleFit

    statistics = dict(targets.statistics)
    statistics["gamma"] = replace(statistics["gamma"], spread=1.0)
    loose = replace(targets, statistics=statistics)
    fit = CycleFit(printed.apply_to_string(string), printed.law, printed.values, free=free,
                   starts=starts).fit(loose)
    return dict(fit.cycles_model_)


def sweep_cache_folder(config: SweepConfig) -> Path:
    """The resumable results folder of the full section's sweep ``config``."""
    folder = f"reconstruction-{config.config_hash()}"
    return kernel_cache_dir().parent / "validate" / folder / "sweep"


def reconstruction_section(quick: bool = False, figures: Path | None = None) -> str:
    """Markdown section "The reconstructed parameter set (issue 12)".

    ``quick=True``: 600-s deterministic runs every 3 rad/s, 8 speeds x 20 samples x 1000 s and
    a robust-speed search on a 3 rad/s grid capped at 60 samples (about two minutes on 2
    cores), labelled.
    ``quick=False``: 2000-s runs, the grid 6:27:1 plus 20.5 rad/s with 500 samples x 2000 s
    (the paper's), and robust-speed with its defaults. Hours on 2 cores: the accuracy check
    gives this law a 1.25-ms step (its period at 16.5 and 27 rad/s needs it), sixteen times the
    printed law's 20 ms. The sweep is resumable (:func:`sweep_cache_folder`).
    """
    started = time.perf_counter()
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    printed = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    reconstructed = ModelParameters.read(resource_path(PAPER_RECONSTRUCTED))
    targets = CycleTargets.from_toml(resource_path(PAPER_FIELD_CYCLES))
    if quick:
        duration, samples, run_duration, max_samples = 600.0, 20, 1000.0, 60
        deterministic_omegas = [float(w) for w in range(6, 28, 3)]
        omegas = [6.0, 9.0, 12.0, 15.0, 18.0, PAPER_OMEGA_5PCT, 24.0, 27.0]
    else:
        duration, samples, run_duration, max_samples = 2000.0, 500, 2000.0, 500
        deterministic_omegas = [float(w) for w in omega_grid(6, 27, 1)]
        omegas = sorted(set(omega_grid(6, 27, 1)) | {PAPER_OMEGA_5PCT})
    threshold = targets.threshold
    printed_cycles, printed_run = _cycles(printed, string, FIELD_OMEGA, duration, threshold)
    fitted_cycles, fitted_run = _cycles(reconstructed, string, FIELD_OMEGA, duration, threshold)
    gammas = {"printed": _gamma(printed, string, deterministic_omegas, duration),
              "reconstructed": _gamma(reconstructed, string, deterministic_omegas, duration)}
    # The stochastic parts run at the accuracy-chosen step; when the check cannot run for this
    # law (its fine-step reference runs fail), they are not computed and the text says why.
    try:
        resolve_step("auto", reconstructed.apply_to_string(string), reconstructed.law,
                     reconstructed.values, omegas)
        step_problem = None
    except SimulationError as error:
        step_problem = str(error)
    summary, search = None, None
    if step_problem is None:
        config = SweepConfig.from_parameters(reconstructed, reconstructed.apply_to_string(string),
                                             omegas, samples, duration=run_duration)
        if quick:
            with tempfile.TemporaryDirectory(prefix="drillid-reconstruction-") as folder:
                summary = run_sweep(config, Path(folder) / "sweep", LocalExecutor(),
                                    progress=False, threshold=THRESHOLD).summary
        else:
            # Hours of work: kept in the cache, keyed by the sweep's identity, so that an
            # interrupted `drillid validate` resumes it (and a finished one is read back).
            folder = sweep_cache_folder(config)
            logger.info("reconstruction sweep in %s (resumable)", folder)
            summary = run_sweep(config, folder, LocalExecutor(), progress=True,
                                threshold=THRESHOLD).summary
        sampler = CommonRandomSampler(reconstructed, reconstructed.apply_to_string(string),
                                      duration=run_duration, root_seed=0,
                                      executor=LocalExecutor())
        search = (RobustSpeed(threshold=THRESHOLD, max_samples=max_samples, grid_step=3.0,
                              batch=20) if quick else
                  RobustSpeed(threshold=THRESHOLD, max_samples=max_samples)).fit(sampler)
    free = list(reconstructed.metadata.get("cycle_free", []))
    durations_first = (_durations_first(printed, string, targets, free, 4)
                       if free and not quick and step_problem is None else None)
    if figures is not None:
        _plots(printed_run, fitted_run, deterministic_omegas, gammas, summary, figures)
    wall = time.perf_counter() - started

    rows = ["| statistic at 12.6 rad/s | field (paper) | uncertainty used | printed set | "
            "reconstructed | within uncertainty |", "|---|---|---|---|---|---|"]
    reproduced, missed = [], []
    for name, statistic in targets.statistics.items():
        model = fitted_cycles[name]
        inside = abs(model - statistic.value) <= statistic.spread
        (reproduced if inside else missed).append(name)
        rows.append(f"| {name} ({CYCLE_STATISTICS[name][1]}) | {statistic.value:.4g} | "
                    f"{statistic.spread:.3g} | {printed_cycles[name]:.4g} | {model:.4g} | "
                    f"{'yes' if inside else 'no'} |")
    det = gammas["reconstructed"]
    det_speed, det_note = crossing_speed(np.array(deterministic_omegas), det, THRESHOLD)
    trend = "falls" if det[-1] < det[0] else "rises"
    metadata = reconstructed.metadata
    fitted = ", ".join(f"{name} = {reconstructed.values[name]:.4g} (printed "
                       f"{printed.values[name]:.4g})" for name in metadata.get("cycle_free", []))
    label = ("**Quick run** (indicative only; `drillid validate` without `--quick` runs the "
             "paper's 500 samples)" if quick else
             f"{samples} samples x {run_duration:g} s per speed on {len(omegas)} speeds")
    per_speed = ["| Omega [rad/s] | deterministic gamma, printed | reconstructed |",
                 "|---|---|---|"]
    per_speed += [f"| {w:g} | {a:.3f} | {b:.3f} |" for w, a, b in
                  zip(deterministic_omegas, gammas["printed"], det, strict=True)]
    if summary is None:
        stochastic_text = [
            "Stochastic stability and robust speed: **not computed**. The accuracy check of the "
            "time step cannot run for this law (its fine-step reference runs fail: "
            f"{step_problem}), and the sweep's answers need a checked step. The law's "
            "exponents (b4, b5 near 0.1-0.2) make the torque rise almost vertically off zero "
            "speed, where the loop's Newton iteration meets its tolerance only to about 1e-9.",
        ]
        stochastic = []
    else:
        grid = summary["omega"].to_numpy(float)
        speed_5, note_5 = crossing_speed(grid, summary["p_exceed"].to_numpy(), 0.05)
        at = summary[np.isclose(grid, PAPER_OMEGA_5PCT)].iloc[0]
        stochastic_text = [
            f"Stochastic stability: P(gamma > 0.5) at 20.5 rad/s is "
            f"{100 * at['p_exceed']:.1f} % (95 % interval {100 * at['p_exceed_low']:.1f}-"
            f"{100 * at['p_exceed_high']:.1f} %; paper: about 5 %); the speed where it falls "
            f"to 5 %: {speed_5 if speed_5 is not None else 'none'} ({note_5}).",
            "",
            f"Robust speed (`drillid robust-speed --params calibration/paper_reconstructed.toml`,"
            f" risk 5 %, 95 % confidence, at most {max_samples} samples per speed): "
            f"{search.message()}",
        ]
        stochastic = ["| Omega [rad/s] | n | mean gamma | P(gamma > 0.5) | 95 % interval |",
                      "|---|---|---|---|---|"]
        stochastic += [f"| {row['omega']:g} | {int(row['n'])} | {row['gamma_mean']:.3f} | "
                       f"{100 * row['p_exceed']:.1f} % | {100 * row['p_exceed_low']:.1f}-"
                       f"{100 * row['p_exceed_high']:.1f} % |" for _, row in summary.iterrows()]
    lines = [
        "## The reconstructed parameter set (issue 12)",
        "",
        "`calibration/paper_reconstructed.toml` is the paper's law refitted to the field cycles "
        "the paper quotes (`calibration/paper_field_cycles.toml`: stick 2.82 s and slip 5.31 s "
        "from section 4.1, gamma 0.99 from section 4.2, torque ranges from section 3; the "
        "uncertainties are stated assumptions, the paper gives none) by `"
        f"{metadata.get('command', 'drillid calibrate --level cycles')}`. It is a separate, "
        "labelled file and never a default: every command still uses the printed set unless "
        f"told `--params`. Fitted: {fitted}; the other values are the printed ones. Fit: "
        f"objective {metadata.get('cycle_objective', float('nan')):.3g} (printed set "
        f"{metadata.get('cycle_start_objective', float('nan')):.3g}), "
        f"{metadata.get('cycle_simulations', '?')} simulations.",
        "",
        f"{label}; computed in {wall:.0f} s on {available_cores()} cores by "
        "`drillid.reports.reconstruction_validation`.",
        "",
        *rows,
        "",
        f"Reproduced within the stated uncertainty: {', '.join(reproduced) or 'none'}; not: "
        f"{', '.join(missed) or 'none'}.",
        "",
        f"Severity against top speed (Fig. 11): the reconstructed deterministic gamma {trend} "
        f"from {det[0]:.3f} at {deterministic_omegas[0]:g} rad/s to {det[-1]:.3f} at "
        f"{deterministic_omegas[-1]:g} rad/s; the speed above which it stays below 0.5: "
        f"{det_speed if det_speed is not None else 'none'} ({det_note}; paper: 16 rad/s).",
        "",
        *stochastic_text,
        "",
        *_why(fitted_cycles, durations_first, targets),
        "",
        "![reconstructed set: response, gamma, P](figures/validation_reconstructed.png)",
        "",
        *per_speed,
        "",
        *stochastic,
        "",
    ]
    return "\n".join(lines)
