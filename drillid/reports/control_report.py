"""``docs/control.md``: what the top drive's controller does to the paper's case (issue 14).

For the paper's field string, each drive (``constant``, ``pi``, ``softtorque``, ``ztorque``, at
the defaults derived from the string) with the printed law and with the reconstructed one
(``calibration/paper_reconstructed.toml``): the reflection of a wave at the top, the
deterministic severity against top speed, and P(gamma > 0.5) against top speed. Every number
is computed in the call; the stochastic sweeps are kept in the cache keyed by their identity,
so an interrupted run resumes (:func:`sweep_folder`).
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drillid.model.drives import get_top_drive
from drillid.model.drives.system import string_properties
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.plots.control import control_figures
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, PAPER_RECONSTRUCTED, resource_path
from drillid.simulate.convergence import choose_step
from drillid.simulate.runner import Simulator
from drillid.sweep.executors import Executor, available_cores
from drillid.sweep.plan import SweepConfig
from drillid.sweep.run import run_sweep
from drillid.sweep.stats import crossing_speed
from drillid.toolchain import kernel_cache_dir

logger = logging.getLogger(__name__)

LAWS = {"printed": PAPER_PARAMETERS, "reconstructed": PAPER_RECONSTRUCTED}
DRIVES = ("constant", "pi", "softtorque", "ztorque")
THRESHOLD = 0.5
FIELD_OMEGA = 12.6


def sweep_folder(config: SweepConfig, label: str) -> Path:
    """The resumable results folder of one of the page's sweeps."""
    return kernel_cache_dir().parent / "control" / f"{label}-{config.config_hash()}" / "sweep"


def _slope(parameters: ModelParameters, omega: float) -> float:
    """d(torque on bit)/d(bit speed) of the law at ``omega`` (acceleration zero) [N m s/rad]."""
    step = 1e-3 * omega
    torques = parameters.law.evaluate([omega - step, omega + step], 0.0, parameters.values)
    return float((torques[1] - torques[0]) / (2 * step))


def _plan(quick: bool) -> dict[str, Any]:
    if quick:
        return {"duration": 600.0, "deterministic": {"printed": [1.0, 6.0, 12.6, 20.5, 27.0],
                                                     "reconstructed": [1.0, 6.0, 20.5]},
                "stochastic": {"printed": [6.0, 20.5], "reconstructed": [20.5]},
                "samples": {"printed": 4, "reconstructed": 2}}
    # Below the paper's range too (1-4 rad/s): where the reconstructed law's torque rises
    # steeply off zero speed, absorption at the top stops being enough.
    low = [1.0, 2.0, 3.0, 4.0]
    return {"duration": 2000.0,
            "deterministic": {"printed": low + [float(w) for w in range(6, 28)],
                              "reconstructed": low + [float(w) for w in range(6, 28, 3)]},
            "stochastic": {"printed": [2.0, 4.0, 6.0, 9.0, 12.0, 15.0, 18.0, 20.5, 24.0, 27.0],
                           "reconstructed": [2.0, 6.0, 12.0, 20.5, 27.0]},
            "samples": {"printed": 100, "reconstructed": 20}}


def write_control_report(path: str | Path, executor: Executor, quick: bool = False,
                         progress: Callable[[str], None] | None = None) -> Path:
    """Run every drive on the paper's case and write the page (figures in figures/ beside it).

    ``quick``: a few short runs and samples (minutes; for tests, labelled). Full: deterministic
    2000-s runs on 6-27 rad/s, 100 samples per speed (printed law) and 20 (reconstructed, whose
    accurate step is 16 times finer); tens of minutes on 2 cores, resumable.
    """
    say = progress or (lambda message: None)
    path = Path(path)
    started = time.perf_counter()
    plan = _plan(quick)
    duration = plan["duration"]
    field = StringDescription.from_toml(resource_path(FIELD_STRING))
    properties = string_properties(field)
    strings = {name: field if name == "constant" else field.with_top_drive(name)
               for name in DRIVES}
    values = {name: strings[name].top_drive.values(properties) for name in DRIVES}
    first_mode = properties.first_frequency_rad_s
    frequency = first_mode * np.logspace(np.log10(0.05), np.log10(50.0), 200)
    reflection = {"frequency_rad_s": frequency, "first_mode_rad_s": first_mode,
                  "drives": {name: get_top_drive(name).reflection(
                      frequency, values[name], properties.impedance_N_m_s_rad)
                      for name in DRIVES}}
    at_first_mode = {name: float(get_top_drive(name).reflection(
        np.array([first_mode]), values[name], properties.impedance_N_m_s_rad)[0])
        for name in DRIVES}

    gammas: dict[str, Any] = {}
    risks: dict[str, Any] = {}
    limits: dict[str, Any] = {}
    steps: dict[str, Any] = {}
    slopes: dict[str, float] = {}
    runs = {"computed": 0, "stored": 0}
    folder = tempfile.TemporaryDirectory(prefix="drillid-control-") if quick else None
    try:
        for law_name, resource in LAWS.items():
            parameters = ModelParameters.read(resource_path(resource))
            slopes[law_name] = _slope(parameters, FIELD_OMEGA)
            clamped = parameters.apply_to_string(field)
            say(f"{law_name} law: the accuracy check of the step (clamped top)")
            choice = choose_step(clamped, parameters.law, parameters.values,
                                 [6.0, 16.5, 27.0])
            dt = choice.dt_s
            drives = {name: parameters.apply_to_string(strings[name]) for name in DRIVES}
            # The same step serves every drive; spot-checked on the stiff default pi drive.
            coarse = Simulator(drives["pi"], parameters.law, dt=dt).run(
                FIELD_OMEGA, duration, parameters.values).metrics().gamma
            fine = Simulator(drives["pi"], parameters.law, dt=dt / 4).run(
                FIELD_OMEGA, duration, parameters.values).metrics().gamma
            steps[law_name] = {"dt_s": dt, "pi_gamma": coarse,
                               "pi_gamma_error": abs(coarse - fine) / max(abs(fine), 1e-12)}
            omegas = plan["deterministic"][law_name]
            gammas[law_name] = {"omegas": omegas, "drives": {}}
            limits[law_name] = {}
            for name, string in drives.items():
                say(f"{law_name} law, {name} drive: deterministic runs at {len(omegas)} speeds")
                simulator = Simulator(string, parameters.law, dt=dt)
                series = []
                for omega in omegas:
                    result = simulator.run(omega, duration, parameters.values)
                    series.append(result.metrics().gamma)
                    if omega == FIELD_OMEGA or (FIELD_OMEGA not in omegas and omega == omegas[0]):
                        frame = result.frame()
                        steady = frame[frame["time_s"] >= duration / 2]
                        limits[law_name][name] = {
                            "omega": omega,
                            "motor_peak_Nm": float(steady["motor_torque_Nm"].max()),
                            "motor_mean_Nm": float(steady["motor_torque_Nm"].mean()),
                            "top_speed_range": (float(steady["top_speed_rad_s"].min()),
                                                float(steady["top_speed_rad_s"].max())),
                        }
                gammas[law_name]["drives"][name] = series
            risks[law_name] = {}
            for name, string in drives.items():
                config = SweepConfig.from_parameters(
                    parameters, string, plan["stochastic"][law_name],
                    plan["samples"][law_name], duration=duration, dt=dt)
                where = (Path(folder.name) / f"{law_name}-{name}" if folder is not None else
                         sweep_folder(config, f"{law_name}-{name}"))
                say(f"{law_name} law, {name} drive: {config.samples} samples at "
                    f"{len(config.omegas)} speeds ({where})")
                outcome = run_sweep(config, where, executor, progress=not quick,
                                    threshold=THRESHOLD)
                risks[law_name][name] = outcome.summary
                runs["computed"] += outcome.computed
                runs["stored"] += outcome.already_stored
    finally:
        if folder is not None:
            folder.cleanup()
    figure = control_figures(reflection, gammas, risks,
                             path.parent / "figures" / "control_drives.png")
    wall = time.perf_counter() - started
    text = _page(quick, plan, properties, values, at_first_mode, slopes, steps, gammas, risks,
                 limits, wall, figure.name, runs)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _speed_where_below(omegas: list[float], values: list[float], level: float) -> str:
    speed, note = crossing_speed(np.asarray(omegas), np.asarray(values), level)
    if speed is not None:
        return f"{speed:.3g} rad/s"
    if max(values) <= level:
        return f"every speed ({note})"
    return f"none ({note})"


def _failures(gammas: dict[str, Any]) -> list[str]:
    """The speeds where a drive that absorbs at the first mode still sticks and slips."""
    lines = []
    for law_name, entry in gammas.items():
        for name in ("softtorque", "ztorque"):
            severe = [w for w, g in zip(entry["omegas"], entry["drives"][name], strict=True)
                      if g > THRESHOLD]
            lines.append(
                f"- {law_name} law, {name}: deterministic gamma > {THRESHOLD:g} at "
                + (", ".join(f"{w:g}" for w in severe) + " rad/s" if severe else
                   "no speed of the grid")
                + (" (the clamped top: " + ", ".join(
                    f"{g:.2f}" for w, g in zip(entry["omegas"], entry["drives"]["constant"],
                                                strict=True) if w in severe) + ")"
                   if severe else "") + ".")
    return lines


def _page(quick, plan, properties, values, at_first_mode, slopes, steps, gammas, risks, limits,
          wall, figure_name, runs) -> str:
    impedance = properties.impedance_N_m_s_rad
    label = ("**Quick run** (indicative only: `drillid control-report` without `--quick` runs "
             "the full page)" if quick else
             f"{plan['duration']:g}-s runs; stochastic: {plan['samples']['printed']} samples per "
             f"speed (printed law), {plan['samples']['reconstructed']} (reconstructed)")
    lines = [
        "# What the top drive's controller does to the paper's case",
        "",
        "Generated by `drillid control-report` (`drillid.reports.control_report`); every number "
        f"is computed in the run. {label}; this call took {wall:.0f} s on {available_cores()} "
        f"cores and ran {runs['computed']} of the {runs['computed'] + runs['stored']} "
        "stochastic realizations (the others were read back from the resumable sweep folders "
        "of an earlier call). The string is the paper's field string "
        "(calibration/field_string.toml); each drive runs at the defaults derived from it "
        "(see docs/top_drive.md).",
        "",
        "## The mechanism",
        "",
        f"The drill pipe's characteristic impedance is Z = J sqrt(G rho) = {impedance:.0f} "
        f"N m s/rad. At 12.6 rad/s the printed law's torque falls with the bit speed at "
        f"{-slopes['printed']:.0f} N m s/rad (the reconstructed law's: "
        f"{-slopes['reconstructed']:.0f}): a negative damping at the bit that feeds the "
        "torsional waves. Each wave travels up the pipe and is reflected at the top with "
        "R = (Z - Z_d) / (Z + Z_d), Z_d the drive's impedance. A stiff drive (the paper's "
        "constant speed, a conventional PI) reflects it whole (|R| near 1) and sends it back "
        "down to grow again at the bit; a drive whose impedance matches the pipe's absorbs it "
        "(|R| near 0): the energy the bit feeds in leaves through the top instead of building "
        "up a limit cycle. |R| at the first mode "
        f"({properties.first_frequency_rad_s:.3f} rad/s):",
        "",
        "| drive | values (defaults derived from the string) | abs(R) at the first mode |",
        "|---|---|---|",
    ]
    for name, drive_values in values.items():
        shown = ", ".join(f"{key} = {value:.4g}" for key, value in drive_values.items())
        lines.append(f"| {name} | {shown or 'top clamped at the set speed'} | "
                     f"{at_first_mode[name]:.3f} |")
    lines += ["", f"![reflection, severity and risk for each drive](figures/{figure_name})", ""]
    for law_name in gammas:
        step = steps[law_name]
        omegas = gammas[law_name]["omegas"]
        lines += [
            f"## {law_name.capitalize()} law",
            "",
            f"Step {step['dt_s'] * 1e3:g} ms, the one the accuracy check chooses for the "
            "clamped top, for every drive; spot check on the default pi drive at 12.6 rad/s: "
            f"gamma {step['pi_gamma']:.4f}, {100 * step['pi_gamma_error']:.3g} % from a step "
            "four times finer.",
            "",
            "| drive | deterministic gamma at " + ", ".join(f"{w:g}" for w in omegas)
            + " rad/s | gamma < 0.5 above |",
            "|---|---|---|",
        ]
        for name, series in gammas[law_name]["drives"].items():
            lines.append(f"| {name} | {', '.join(f'{g:.3f}' for g in series)} | "
                         f"{_speed_where_below(omegas, series, THRESHOLD)} |")
        lines += ["", "| drive | Omega [rad/s] | n | P(gamma > 0.5) | 95 % interval | "
                      "mean gamma |", "|---|---|---|---|---|---|"]
        for name, summary in risks[law_name].items():
            for _, row in summary.iterrows():
                lines.append(f"| {name} | {row['omega']:g} | {int(row['n'])} | "
                             f"{100 * row['p_exceed']:.1f} % | {100 * row['p_exceed_low']:.1f}-"
                             f"{100 * row['p_exceed_high']:.1f} % | {row['gamma_mean']:.3f} |")
        lines += ["", "Where P(gamma > 0.5) stays at or below 5 %: " + "; ".join(
            f"{name} {_speed_where_below(list(summary['omega']), list(summary['p_exceed']), 0.05)}"
            for name, summary in risks[law_name].items()) + ".", ""]
        lines += ["Drive limits at the speed shown (steady state of the deterministic run): "
                  "peak and mean motor torque, top-speed range.", "",
                  "| drive | Omega [rad/s] | motor torque peak / mean [N m] | top speed "
                  "[rad/s] |", "|---|---|---|---|"]
        for name, limit in limits[law_name].items():
            low, high = limit["top_speed_range"]
            lines.append(f"| {name} | {limit['omega']:g} | {limit['motor_peak_Nm']:.0f} / "
                         f"{limit['motor_mean_Nm']:.0f} | {low:.2f}-{high:.2f} |")
        lines.append("")
    lines += [
        "## Where it fails",
        "",
        "Low speeds: near zero speed the law's torque rises steeply (the reconstructed law's "
        "w^b4 with b4 = 0.05 is a Coulomb-like step), and a bit that reaches zero speed sticks "
        "whatever the top does; where the drives that absorb at the first mode still stick "
        "and slip:",
        "",
        *_failures(gammas),
        "",
        "- The drives are linear: no motor torque or power limit, no speed-loop saturation. "
        "The tables above give the motor torque each drive asks for; a real drive whose limit "
        "is below it will not deliver the absorption.",
        "- The controller gains are the defaults derived from the string, not optimised "
        "here: `drillid robust-design --top-drive NAME --vars omega,GAIN,... --bounds "
        "GAIN=LOW:HIGH` optimises the speed and the gains under the risk constraint "
        "(docs/top_drive.md).",
        "- The softtorque drive feeds back the first element's torque (an approximation of "
        "order h omega / c of the torque at the top, 1 % at 10 rad/s on a 2.5-m mesh, see "
        "tests/model/test_drives.py).",
        "",
    ]
    return "\n".join(lines)
